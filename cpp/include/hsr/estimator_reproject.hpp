#pragma once
// Method "reproject": exact SE(2) reprojection of remembered *measured* points into the
// current frame, binned into the slots not measured now (the nearest point wins).
#include <Eigen/Core>
#include <limits>
#include <vector>

#include "hsr/estimator.hpp"

namespace hsr {

struct ReprojectConfig {
  // Remembered measured points older than max_age steps are forgotten, at most max_points
  // are kept (the newest), and points closer than robot_radius (m) to the robot's centre
  // (now inside the robot) are dropped.
  int max_age = 50;
  int max_points = 4096;
  double robot_radius = 0.105;
  // A remembered point in view is forgotten when the camera measures more than this beyond
  // it on its beam (m; a few times the sensor noise).
  double free_space_margin = 0.05;
  // The value of a slot when nothing at all is known (NaN: range_max), m.
  double prior = std::numeric_limits<double>::quiet_NaN();
  // std::invalid_argument naming the field unless every field is in its range.
  void validate(const PlannerSpec& band) const;
};

class ReprojectEstimator : public Estimator {
 public:
  explicit ReprojectEstimator(const Layout& layout, const ReprojectConfig& config = {});
  Method method() const override { return Method::Reproject; }
  void reset() override;
  const ReprojectConfig& config() const { return config_; }
  // The remembered measured points, robot frame (x, y), oldest first.
  const std::vector<Eigen::Vector2d>& memory() const { return memory_; }

 private:
  void estimate(const Motion& motion, float* out, std::uint8_t* source) override;

  ReprojectConfig config_;
  SlotLookup lookup_;
  std::vector<Eigen::Vector2d> memory_;
  std::vector<int> age_;
};

}  // namespace hsr
