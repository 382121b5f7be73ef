#pragma once
// Estimation of the slots a camera cannot see (paper Section IV): geometric estimates from the
// robot's motion, back values (Alg. 3), then linear interpolation over angle.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "hsr/layout.hpp"

namespace hsr {

// Where each output range came from.
enum Source : std::uint8_t {
  kMeasured = 0,      // the camera saw this slot now
  kGeometric = 1,     // reprojected from memory (Alg. 1-2, or exact SE(2) reprojection)
  kBackValue = 2,     // Alg. 3 back-value estimate
  kInterpolated = 3,  // linear interpolation over angle between filled slots
  kPrior = 4,         // nothing known yet
};

struct EstimatorConfig {
  // The range band is the layout's (layout.planner()): outputs are clamped into it.
  // method "paper": Alg. 3's initial back value, a collision-free distance below range_max.
  double back_init = 3.0;
  // The value of a slot when nothing at all is known (NaN: range_max).
  double prior = std::numeric_limits<double>::quiet_NaN();
  // method "reproject": remembered measured points older than max_age steps are forgotten,
  // at most max_points are kept (the newest), and points closer than robot_radius to the
  // robot's centre (now inside the robot) are dropped.
  int max_age = 50;
  int max_points = 4096;
  double robot_radius = 0.105;
  // method "reproject": a remembered point in view is forgotten when the camera measures more
  // than this beyond it on its beam (m; a few times the sensor noise).
  double free_space_margin = 0.05;
};

class Estimator {
 public:
  enum class Method { Paper, Reproject };

  Estimator(const Layout& layout, Method method, const EstimatorConfig& config = {});

  // y: n_total sorted ranges (layout.sort): NaN = unknown, +inf = no return. (dx, dy, dtheta):
  // the robot's motion since the previous step, in the previous step's frame (m, rad). Writes
  // n_total finite ranges in [range_min, range_max] and a Source per slot.
  void step(const float* y, double dx, double dy, double dtheta, float* out,
            std::uint8_t* source);
  void reset();

  const Layout& layout() const { return layout_; }
  Method method() const { return method_; }
  const EstimatorConfig& config() const { return config_; }
  // The slots Alg. 3 estimates: the (up to) four unknown slots nearest the back. For the
  // paper's 24-slot layouts these are slots 10-13.
  const std::vector<int>& back_slots() const { return back_slots_; }
  // method "reproject": the remembered measured points, robot frame (x, y), and their ages.
  const std::vector<Eigen::Vector2d>& memory() const { return memory_; }

 private:
  void step_paper(const float* y, double dx, double dy, double dtheta, float* out,
                  std::uint8_t* source);
  void step_reproject(const float* y, double dx, double dy, double dtheta, float* out,
                      std::uint8_t* source);
  void finish(float* out, std::uint8_t* source) const;
  // The unknown slot whose angle is nearest to a bearing, or -1 if the camera sees it.
  int unknown_slot_for(double bearing) const;

  Layout layout_;
  Method method_;
  EstimatorConfig config_;
  std::vector<int> back_slots_;
  // nearest_[b]: the unknown slots nearest to the two ends of angle bin b (kLutBins over the
  // circle); the answer for an angle is one of them.
  std::vector<std::pair<int, int>> nearest_;
  std::vector<bool> is_back_;
  bool has_memory_ = false;
  std::vector<float> previous_;  // paper: Y', the previous full vector
  std::vector<Eigen::Vector2d> memory_;
  std::vector<int> age_;
};

// Unicycle motion integrated exactly over dt: (v, w) held constant on the arc.
Eigen::Vector3d motion_from_velocity(double v, double w, double dt);

// Fills the NaN entries of values (by slot, counter-clockwise, angles in radians) by linear
// interpolation over angle between the nearest filled slots on either side, round the circle;
// a single filled slot fills all; none: prior everywhere. Filled entries get `filled_source`.
void interpolate_circular(const Eigen::VectorXd& angles, float* values, std::uint8_t* source,
                          float prior);

}  // namespace hsr
