#include "hsr/estimator_reproject.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hsr {

void ReprojectConfig::validate(const PlannerSpec& band) const {
  if (max_age < 0) throw std::invalid_argument("max_age must be >= 0");
  if (max_points < 0) throw std::invalid_argument("max_points must be >= 0");
  if (!std::isfinite(robot_radius) || robot_radius < 0)
    throw std::invalid_argument("robot_radius must be finite and >= 0");
  if (!std::isfinite(free_space_margin) || free_space_margin < 0)
    throw std::invalid_argument("free_space_margin must be finite and >= 0");
  check_prior(prior, band);
}

ReprojectEstimator::ReprojectEstimator(const Layout& layout, const ReprojectConfig& config)
    : Estimator(layout, config.prior), config_(config), lookup_(layout) {
  config.validate(layout.planner());
}

void ReprojectEstimator::reset() {
  memory_.clear();
  age_.clear();
}

void ReprojectEstimator::estimate(const Motion& m, float* out, std::uint8_t* source) {
  const Layout& L = layout();
  const int n = L.n_total();
  const double c = std::cos(m.dtheta), s = std::sin(m.dtheta);
  const double r2_min = config_.robot_radius * config_.robot_radius;
  // Move the remembered points into the current frame: p' = R(-dtheta) (p - t). Forget the
  // old ones, those now inside the robot, those a huge motion pushed beyond any float, and
  // those in view where the camera now measures beyond them (free space seen through them:
  // they are gone). Points in view that the camera measures at or in front of are kept,
  // unused, until they leave the view again; a beam that re-measures a kept point adds no
  // duplicate of it (duplicates would bias the nearest-wins binning low).
  const ScanSpec& spec = L.scan_spec();
  const std::vector<int>& slot_of_beam = L.slot_of_beam();
  std::vector<bool> remembered(n, false);
  size_t keep = 0;
  for (size_t i = 0; i < memory_.size(); ++i) {
    const Eigen::Vector2d q = memory_[i] - Eigen::Vector2d(m.dx, m.dy);
    const Eigen::Vector2d p(c * q.x() + s * q.y(), -s * q.x() + c * q.y());
    const int age = age_[i] + 1;
    if (age > config_.max_age || !p.allFinite() || p.squaredNorm() < r2_min) continue;
    const int beam = spec.beam_index(std::atan2(p.y(), p.x()));
    if (beam >= 0) {
      const int k = slot_of_beam[beam];
      if (source[k] == kMeasured) {
        if (out[k] > p.norm() + config_.free_space_margin) continue;
        if (out[k] >= p.norm() - config_.free_space_margin) remembered[k] = true;
      }
    }
    memory_[keep] = p;
    age_[keep] = age;
    ++keep;
  }
  memory_.resize(keep);
  age_.resize(keep);
  // Bin them into the slots not measured now by angle; the nearest point wins (it occludes
  // the rest).
  for (const Eigen::Vector2d& p : memory_) {
    const int k = lookup_.slot_for(L, std::atan2(p.y(), p.x()), source);
    if (k < 0) continue;  // in view and measured: the measurement stands
    const float r = to_band(p.norm());
    if (source[k] != kGeometric || r < out[k]) {
      out[k] = r;
      source[k] = kGeometric;
    }
  }
  // Remember this step's measured points (never the estimates), at their beams' angles and
  // at their ranges clamped into the band (as the output reads them); no return is no point.
  const Eigen::VectorXd& phi = L.slot_angles();
  const PlannerSpec& band = L.planner();
  for (int k : L.known_slots()) {
    if (source[k] != kMeasured || !(out[k] < band.range_max) || remembered[k]) continue;
    const double r = std::max<double>(out[k], band.range_min);
    memory_.emplace_back(r * std::cos(phi[k]), r * std::sin(phi[k]));
    age_.push_back(0);
  }
  if (static_cast<int>(memory_.size()) > config_.max_points) {
    const size_t drop = memory_.size() - config_.max_points;  // the oldest come first
    memory_.erase(memory_.begin(), memory_.begin() + drop);
    age_.erase(age_.begin(), age_.begin() + drop);
  }
}

}  // namespace hsr
