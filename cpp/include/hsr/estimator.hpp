#pragma once
// Estimation of the slots a camera cannot see (paper Section IV). Every strategy shares the
// intake of the measured slots (Estimator::step) and the final circular interpolation; what
// each does in between is its own class with its own config:
//   paper       Alg. 1-3 from the previous output and the motion (estimator_paper.hpp)
//   reproject   exact SE(2) reprojection of remembered measured points (estimator_reproject.hpp)
//   none        no estimate: unknown slots read range_max (estimator_memoryless.hpp)
//   interpolate memoryless circular interpolation between the measured slots (same header)
//   map         ray casts in a rolling occupancy grid of every measured beam (estimator_map.hpp)
#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "hsr/layout.hpp"

namespace hsr {

// Where each output range came from (bound to Python as hsr.Source).
enum Source : std::uint8_t {
  kMeasured = 0,      // the camera saw this slot now
  kGeometric = 1,     // reprojected from memory (Alg. 1-2, or exact SE(2) reprojection)
  kBackValue = 2,     // Alg. 3 back-value estimate
  kInterpolated = 3,  // linear interpolation over angle between filled slots
  kPrior = 4,         // nothing known: the prior (method "none": range_max, "nothing there")
  kMapped = 5,        // ray-cast in the occupancy grid of method "map"
};
// The number of Source codes (every code is below it).
inline constexpr int kSourceCount = 6;

// A config's prior: NaN (range_max) or a value in the band; std::invalid_argument otherwise.
void check_prior(double prior, const PlannerSpec& band);

// The robot's motion since the previous step, in the previous step's frame (m, rad).
struct Motion {
  double dx = 0.0, dy = 0.0, dtheta = 0.0;
};

class Estimator {
 public:
  enum class Method { Paper, Reproject, None, Interpolate, Map };
  virtual ~Estimator() = default;

  // y: n_total sorted ranges (layout.sort). The intake contract, per slot the layout calls
  // known: finite = measured (clamped into the band); +inf = no return: range_max, measured;
  // -inf = nearer than the sensor can measure: range_min, measured; NaN = unknown, handed to
  // the strategy like an unknown slot. Values in unknown slots are ignored. (dx, dy, dtheta):
  // the motion (finite; std::invalid_argument naming the argument otherwise). Writes n_total
  // finite ranges in [range_min, range_max] and a Source per slot.
  void step(const float* y, double dx, double dy, double dtheta, float* out, std::uint8_t* source);
  // Forget everything: the next step has no memory.
  virtual void reset() {}

  virtual Method method() const = 0;
  const Layout& layout() const { return layout_; }
  // The value of a slot when nothing at all is known (a config's NaN prior: range_max).
  float prior() const { return prior_; }

 protected:
  // prior: NaN (range_max) or a value in the layout's band; std::invalid_argument otherwise.
  Estimator(const Layout& layout, double prior);
  // Fills what it can of the slots not measured now (out NaN, source kPrior); the measured
  // ones hold their values (not yet clamped) and kMeasured. Unfilled slots are interpolated.
  virtual void estimate(const Motion& motion, float* out, std::uint8_t* source) = 0;
  // The final output of the step, for strategies that remember it.
  virtual void remember(const float* /*out*/) {}
  // A double estimate as an output float, clamped into the band in double (no float overflow);
  // NaN stays NaN.
  float to_band(double v) const;

 private:
  void intake(const float* y, float* out, std::uint8_t* source) const;
  void finish(float* out, std::uint8_t* source) const;

  Layout layout_;
  float prior_;
};

// Which slot a remembered point at a bearing fills, for a layout (the one it was built for).
class SlotLookup {
 public:
  explicit SlotLookup(const Layout& layout);
  // In view: its beam's slot if that slot is not measured now (NaN in y), else -1 (the
  // measurement stands); out of view: the nearest unknown slot. Non-finite bearing: -1.
  int slot_for(const Layout& layout, double bearing, const std::uint8_t* source) const;
  // The unknown slot nearest to a finite bearing (the layout must have unknown slots).
  int nearest_unknown(const Layout& layout, double bearing) const;

 private:
  // nearest_[b]: the unknown slots nearest to the two ends of angle bin b (kBins over the
  // circle); the answer for an angle is one of them.
  std::vector<std::pair<int, int>> nearest_;
};

// The strategy of a method with its default config (the façade of hsr.Estimator uses the
// classes and their configs directly).
std::unique_ptr<Estimator> make_estimator(const Layout& layout, Estimator::Method method);

// Unicycle motion integrated exactly over dt: (v, w) held constant on the arc.
Eigen::Vector3d motion_from_velocity(double v, double w, double dt);

// Fills the NaN entries of values (by slot, counter-clockwise, angles in radians) by linear
// interpolation over angle between the nearest filled slots on either side, round the circle;
// a single filled slot fills all; none: prior everywhere (source kPrior). Filled entries get
// kInterpolated.
void interpolate_circular(const Eigen::VectorXd& angles, float* values, std::uint8_t* source,
                          float prior);

}  // namespace hsr
