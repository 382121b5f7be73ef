#pragma once
// Method "map": a rolling occupancy grid in the odometry frame, built from every measured beam
// (free along it, occupied at its end, in log-odds), forgotten by age and by distance from the
// robot; the slots not measured now are ray-cast in it (docs/method.md, "method=map").
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include "hsr/estimator.hpp"

namespace hsr {

struct MapConfig {
  // The grid's cell, m.
  double cell_size = 0.05;
  // Half-width of the square window, centred on the robot and aligned with the odometry
  // frame, that the grid holds; evidence that leaves it is forgotten (m). At most
  // kMaxHalfCells cells from the centre to an edge.
  double window = 4.0;
  // Evidence not updated for more than max_age steps is forgotten.
  int max_age = 300;
  // Log-odds added to a cell per beam ending in it (> 0) and per beam passing through it
  // (< 0); |log-odds| is clamped to `clamp` (> 0), so a cell can change its mind.
  double hit = 0.85;
  double miss = -0.4;
  double clamp = 3.5;
  // A cell is occupied when its log-odds is >= occupied, free when <= free (free < occupied);
  // in between, or never seen, it is unknown.
  double occupied = 0.5;
  double free = -0.2;
  // A cast ray may cross this much unknown ground (m) before a hit or range_max; beyond it the
  // map knows nothing on that slot and interpolation fills it.
  double max_unknown = 0.5;
  // A motion of more than jump_distance (m) or jump_angle (rad) in one step is an odometry
  // jump (a relocalisation, a reset of odometry): the map is cleared before the step.
  double jump_distance = 0.5;
  double jump_angle = 1.0;
  // Cells within robot_radius (m) of the robot are ignored by the ray casts (the robot is
  // there).
  double robot_radius = 0.105;
  // A beam marks free the cells it crosses up to this far in front of its end (m), so that a
  // surface seen at a grazing angle is not carved away by its own beams.
  double free_space_margin = 0.05;
  // The value of a slot when nothing at all is known (NaN: range_max), m.
  double prior = std::numeric_limits<double>::quiet_NaN();

  static constexpr int kMaxHalfCells = 512;
  // std::invalid_argument naming the field unless every field is in its range.
  void validate(const PlannerSpec& band) const;
};

class MapEstimator : public Estimator {
 public:
  explicit MapEstimator(const Layout& layout, const MapConfig& config = {});
  Method method() const override { return Method::Map; }
  void reset() override;
  const MapConfig& config() const { return config_; }

  // Beams of the current frame (robot frame, radians; ranges under the intake contract:
  // finite = a return, clamped into the band; +inf = none within range_max; -inf = too
  // close: range_min; NaN = unknown, skipped), for the next step: they update the map instead
  // of the step's measured slots. Calls before one step add up (several cameras). Angles
  // must be finite (std::invalid_argument otherwise; nothing is kept then).
  void observe(const double* angles, const float* ranges, int n);
  // Per slot, after a step: 1 for a measured slot; for a mapped one the probability the map
  // gives to what it reports (a hit: its cell's occupancy probability; range_max: the least
  // free probability along the ray); 0 for interpolated and prior slots. Before any step: 0.
  const std::vector<float>& confidence() const { return confidence_; }
  // The robot's pose in the map's frame (x, y m, theta rad): odometry integrated since the
  // last reset.
  double pose_x() const { return x_; }
  double pose_y() const { return y_; }
  double pose_theta() const { return theta_; }
  // The known cells within the window now: (x, y) of each cell's centre in the robot frame
  // and its occupancy probability (> 0.5 occupied, < 0.5 free), row-major by cell.
  struct CellView {
    double x, y;
    float probability;
  };
  std::vector<CellView> known_cells() const;

 private:
  struct Cell {
    std::int64_t stamp = 0;  // the step of its last update; 0: never
    float logodds = 0.0f;
    float hx = 0.0f, hy = 0.0f;  // mean hit point, relative to the cell's corner (m)
    std::int32_t hits = 0;
  };
  struct Beam {
    double angle;
    float range;
  };

  void estimate(const Motion& motion, float* out, std::uint8_t* source) override;
  void move(const Motion& m);
  // One beam from the robot along the map-frame unit direction (dx, dy): free up to its end,
  // occupied at it when it is a hit.
  void insert(double dx, double dy, double range, bool hit);
  bool valid(const Cell& c) const;
  bool inside(std::int64_t ix, std::int64_t iy) const;  // within the window now
  void clear_column(std::int64_t ix);
  void clear_row(std::int64_t iy);
  void forget();   // every cell so far is forgotten
  void restart();  // forget, and start the map frame again at the robot
  // Casts a ray from the robot along the map-frame unit direction (dx, dy): the range it
  // reports (NaN: the map does not know) and its confidence.
  std::pair<double, float> cast(double dx, double dy) const;

  MapConfig config_;
  std::int64_t half_ = 0, side_ = 0;  // cells from the centre to an edge; side = 2 half + 1
  std::vector<Cell> grid_;            // side x side, toroidal: (ix mod side, iy mod side)
  double x_ = 0, y_ = 0, theta_ = 0;  // pose in the map frame
  std::int64_t cx_ = 0, cy_ = 0;      // the window's centre cell
  std::int64_t step_ = 0;             // the map's clock: steps made
  std::int64_t epoch_ = 1;            // cells stamped before this step are forgotten
  std::vector<Beam> pending_;         // observed beams for the next step
  std::vector<float> confidence_;
  std::vector<double> slot_cos_, slot_sin_;  // the slots' directions in the robot frame
};

}  // namespace hsr
