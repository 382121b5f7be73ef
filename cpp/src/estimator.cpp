#include "hsr/estimator.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace hsr {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// Below these, a displacement or a turn is zero: the formulas of Alg. 1-2 divide by them.
constexpr double kTinyDistance = 1e-9;  // m
constexpr double kTinyAngle = 1e-9;     // rad

double ccw_distance(double from, double to) {
  double d = std::fmod(to - from, kTwoPi);
  if (d < 0) d += kTwoPi;
  return d;
}

constexpr int kLutBins = 4096;

// sgn with sgn(0) = +1: a point straight ahead stays on the heading line (Alg. 1, eq. 16).
double sign_of(double v) { return v < 0 ? -1.0 : 1.0; }

double clamp_cos(double c) { return std::clamp(c, -1.0, 1.0); }

}  // namespace

Eigen::Vector3d motion_from_velocity(double v, double w, double dt) {
  if (!std::isfinite(v) || !std::isfinite(w) || !std::isfinite(dt))
    throw std::invalid_argument("v, w and dt must be finite");
  if (dt < 0) throw std::invalid_argument("dt must be >= 0");
  const double th = w * dt;
  if (std::abs(th) < 1e-9) {
    // Second-order series of the arc: exact to rounding as w -> 0.
    return {v * dt * (1.0 - th * th / 6.0), v * dt * th / 2.0, th};
  }
  const double r = v / w;
  const double h = std::sin(th / 2);
  return {r * std::sin(th), 2.0 * r * h * h, th};  // 1 - cos = 2 sin^2(th/2): no cancellation
}

void interpolate_circular(const Eigen::VectorXd& angles, float* values, std::uint8_t* source,
                          float prior) {
  const int n = static_cast<int>(angles.size());
  std::vector<int> filled;
  for (int s = 0; s < n; ++s)
    if (!std::isnan(values[s])) filled.push_back(s);
  if (filled.empty()) {
    for (int s = 0; s < n; ++s) {
      values[s] = prior;
      source[s] = kPrior;
    }
    return;
  }
  // Walk the circle: between consecutive filled slots p < q (cyclically), fill linearly in
  // angle.
  const int m = static_cast<int>(filled.size());
  for (int f = 0; f < m; ++f) {
    const int p = filled[f], q = filled[(f + 1) % m];
    const double span = (m == 1) ? 0.0 : ccw_distance(angles[p], angles[q]);
    for (int s = (p + 1) % n; s != q; s = (s + 1) % n) {
      const double t = span > 0 ? ccw_distance(angles[p], angles[s]) / span : 0.0;
      values[s] = static_cast<float>(values[p] + (values[q] - values[p]) * t);
      source[s] = kInterpolated;
    }
    if (m == 1) break;
  }
}

Estimator::Estimator(const Layout& layout, Method method, const EstimatorConfig& config)
    : layout_(layout), method_(method), config_(config) {
  const EstimatorConfig& c = config_;
  const PlannerSpec& band = layout_.planner();
  if (!std::isfinite(c.back_init) || c.back_init < band.range_min || c.back_init > band.range_max)
    throw std::invalid_argument("back_init must lie in [range_min, range_max]");
  if (!std::isnan(c.prior) && (c.prior < band.range_min || c.prior > band.range_max))
    throw std::invalid_argument("prior must be NaN or lie in [range_min, range_max]");
  if (c.max_age < 0) throw std::invalid_argument("max_age must be >= 0");
  if (c.max_points < 0) throw std::invalid_argument("max_points must be >= 0");
  if (!std::isfinite(c.robot_radius) || c.robot_radius < 0)
    throw std::invalid_argument("robot_radius must be finite and >= 0");
  if (!std::isfinite(c.free_space_margin) || c.free_space_margin < 0)
    throw std::invalid_argument("free_space_margin must be finite and >= 0");
  if (std::isnan(config_.prior)) config_.prior = band.range_max;

  // Alg. 3's back slots: the unknown slots nearest the back (slots 10-13 of the paper).
  std::vector<int> unknown = layout_.unknown_slots();
  // Ties (an aligned layout's slots 10 and 14) go to the lower slot, as the paper's 10-13.
  std::stable_sort(unknown.begin(), unknown.end(), [&](int a, int b) {
    return std::abs(wrap_angle(layout_.slot_angles()[a] - kPi)) <
           std::abs(wrap_angle(layout_.slot_angles()[b] - kPi)) - 1e-9;
  });
  unknown.resize(std::min<size_t>(4, unknown.size()));
  std::sort(unknown.begin(), unknown.end());
  back_slots_ = unknown;
  // The nearest unknown slot is piecewise constant in angle, with breaks half-way between
  // neighbouring unknown slots; a bin narrower than half their spacing holds at most one
  // break, so the nearest slots at its two ends are the only candidates inside it.
  auto nearest_to = [&](double angle) {
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (int s : layout_.unknown_slots()) {
      const double d = std::abs(wrap_angle(layout_.slot_angles()[s] - angle));
      if (d < best_d) {
        best_d = d;
        best = s;
      }
    }
    return best;
  };
  nearest_.resize(kLutBins);
  for (int b = 0; b < kLutBins; ++b)
    nearest_[b] = {nearest_to(-kPi + b * (kTwoPi / kLutBins)),
                   nearest_to(-kPi + (b + 1) * (kTwoPi / kLutBins))};
  is_back_.assign(layout_.n_total(), false);
  for (int s : back_slots_) is_back_[s] = true;
  reset();
}

void Estimator::reset() {
  has_memory_ = false;
  previous_.assign(layout_.n_total(), kNaN);
  memory_.clear();
  age_.clear();
}

int Estimator::unknown_slot_for(double bearing) const {
  if (layout_.scan_spec().beam_index(bearing) >= 0) return -1;  // the camera covers it
  const double w = wrap_angle(bearing);
  const int b = std::min(kLutBins - 1, static_cast<int>((w + kPi) * (kLutBins / kTwoPi)));
  const auto [lo, hi] = nearest_[b];
  if (lo == hi) return lo;
  const Eigen::VectorXd& a = layout_.slot_angles();
  return std::abs(wrap_angle(a[lo] - w)) <= std::abs(wrap_angle(a[hi] - w)) ? lo : hi;
}

void Estimator::step(const float* y, double dx, double dy, double dtheta, float* out,
                     std::uint8_t* source) {
  if (!std::isfinite(dx) || !std::isfinite(dy) || !std::isfinite(dtheta))
    throw std::invalid_argument("dx, dy and dtheta must be finite");
  const int n = layout_.n_total();
  // The measured slots: +inf (no return) reads range_max; NaN or -inf is no measurement.
  for (int s = 0; s < n; ++s) {
    out[s] = kNaN;
    source[s] = kPrior;
    if (!layout_.is_known(s)) continue;
    const float v = y[s];
    if (std::isnan(v) || v == -std::numeric_limits<float>::infinity()) continue;
    out[s] = std::isinf(v) ? static_cast<float>(layout_.planner().range_max) : v;
    source[s] = kMeasured;
  }
  if (method_ == Method::Paper) {
    step_paper(y, dx, dy, dtheta, out, source);
  } else {
    step_reproject(y, dx, dy, dtheta, out, source);
  }
  finish(out, source);
  previous_.assign(out, out + n);
  has_memory_ = true;
}

void Estimator::step_paper(const float*, double dx, double dy, double dtheta, float* out,
                           std::uint8_t* source) {
  const int n = layout_.n_total();
  const Eigen::VectorXd& phi = layout_.slot_angles();
  if (!has_memory_) {
    // Alg. 3, step 0: the back values start collision-free, below range_max.
    for (int b : back_slots_) {
      if (source[b] == kMeasured) continue;
      out[b] = static_cast<float>(config_.back_init);
      source[b] = kBackValue;
    }
    return;
  }
  const double d = std::hypot(dx, dy);  // eq. (17)
  const double turn = std::abs(dtheta);
  std::vector<float> est(n, kNaN);
  for (int s = 0; s < n; ++s) {
    const double p = previous_[s];  // a value of Y'
    double x, eta;
    if (d < kTinyDistance) {
      // Rotation in place (v = 0): r = v/w = 0 and Alg. 2's triangle collapses; the point
      // keeps its range and turns by -dtheta.
      x = p;
      eta = wrap_angle(phi[s] - dtheta);
    } else if (turn < kTinyAngle) {
      // Alg. 1, linear motion (eqs. 16-19), along the displacement's direction mu (the
      // paper's robot moves along its heading: mu = 0).
      const double mu = std::atan2(dy, dx);
      const double f = wrap_angle(phi[s] - mu);
      x = std::sqrt(std::max(0.0, p * p + d * d - 2 * p * d * std::cos(std::abs(f))));  // (18)
      if (x < kTinyDistance) continue;  // the point is where the robot now is
      const double rho = std::acos(clamp_cos((d * d + x * x - p * p) / (2 * d * x)));  // (19)
      eta = wrap_angle((kPi - rho) * sign_of(f) + mu);  // (16)
    } else {
      // Alg. 2, angular motion (eqs. 20-28), with d the chord of the arc.
      const double lambda = (kPi - turn) / 2;  // (22)
      const double beta = kPi / 2 - lambda;    // (23)
      const double alpha = std::abs(phi[s]) + beta;  // (24)
      x = std::sqrt(std::max(0.0, p * p + d * d - 2 * p * d * std::cos(alpha)));  // (25)
      if (x < kTinyDistance) continue;
      const double zeta = std::acos(clamp_cos((d * d + x * x - p * p) / (2 * d * x)));  // (26)
      const double rho = zeta - beta;                       // (27)
      eta = wrap_angle((kPi - rho) * sign_of(phi[s]));      // (28)
    }
    const int k = unknown_slot_for(eta);  // "if eta < theta: pass; else compatible beam"
    if (k < 0) continue;
    // Several points may land in one slot: the nearest wins (the paper's loop order is
    // unspecified; the minimum is order-free and errs towards caution).
    if (std::isnan(est[k]) || x < est[k]) est[k] = static_cast<float>(x);
  }
  for (int s : layout_.unknown_slots()) {
    if (source[s] == kMeasured || is_back_[s] || std::isnan(est[s])) continue;
    out[s] = est[s];
    source[s] = kGeometric;
  }
  // Alg. 3 (eqs. 29-31): the back values move by z = d / cos(mu) along the motion, mu the
  // beam's angle from the robot's back; forward motion (dx > 0) moves them away.
  for (int b : back_slots_) {
    if (source[b] == kMeasured) continue;
    const double mu = kPi - std::abs(phi[b]);  // (30)
    const double c = std::cos(mu);
    const double z = std::abs(c) > 1e-3 ? dx / c : 0.0;  // (31), signed by the direction
    out[b] = static_cast<float>(previous_[b] + z);  // (29)
    source[b] = kBackValue;
  }
}

void Estimator::step_reproject(const float*, double dx, double dy, double dtheta, float* out,
                               std::uint8_t* source) {
  const int n = layout_.n_total();
  const double c = std::cos(dtheta), s = std::sin(dtheta);
  const double r2_min = config_.robot_radius * config_.robot_radius;
  // Move the remembered points into the current frame: p' = R(-dtheta) (p - t). Forget the
  // old ones, those now inside the robot, and those in view where the camera now measures
  // beyond them (free space seen through them: they are gone). Points in view that the
  // camera measures at or in front of are kept, unused, until they leave the view again; a
  // beam that re-measures a kept point adds no duplicate of it (duplicates would bias the
  // nearest-wins binning low).
  const ScanSpec& spec = layout_.scan_spec();
  const std::vector<int>& slot_of_beam = layout_.slot_of_beam();
  std::vector<bool> remembered(n, false);
  size_t keep = 0;
  for (size_t i = 0; i < memory_.size(); ++i) {
    const Eigen::Vector2d q = memory_[i] - Eigen::Vector2d(dx, dy);
    const Eigen::Vector2d p(c * q.x() + s * q.y(), -s * q.x() + c * q.y());
    const int age = age_[i] + 1;
    if (age > config_.max_age || p.squaredNorm() < r2_min) continue;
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
  // Bin them into the unknown slots by angle; the nearest point wins (it occludes the rest).
  for (const Eigen::Vector2d& p : memory_) {
    const int k = unknown_slot_for(std::atan2(p.y(), p.x()));
    if (k < 0) continue;  // in view: the measurement stands
    const float r = static_cast<float>(p.norm());
    if (source[k] != kGeometric || r < out[k]) {
      out[k] = r;
      source[k] = kGeometric;
    }
  }
  // Remember this step's measured points (never the estimates), at their beams' angles and
  // at their ranges clamped into the band (as the output reads them); no return is no point.
  const Eigen::VectorXd& phi = layout_.slot_angles();
  for (int k : layout_.known_slots()) {
    if (source[k] != kMeasured || !(out[k] < layout_.planner().range_max) || remembered[k]) continue;
    const double r = std::max<double>(out[k], layout_.planner().range_min);
    memory_.emplace_back(r * std::cos(phi[k]), r * std::sin(phi[k]));
    age_.push_back(0);
  }
  if (static_cast<int>(memory_.size()) > config_.max_points) {
    const size_t drop = memory_.size() - config_.max_points;  // the oldest come first
    memory_.erase(memory_.begin(), memory_.begin() + drop);
    age_.erase(age_.begin(), age_.begin() + drop);
  }
}

void Estimator::finish(float* out, std::uint8_t* source) const {
  const int n = layout_.n_total();
  const float lo = static_cast<float>(layout_.planner().range_min), hi = static_cast<float>(layout_.planner().range_max);
  for (int s = 0; s < n; ++s)
    if (!std::isnan(out[s])) out[s] = std::clamp(out[s], lo, hi);
  interpolate_circular(layout_.slot_angles(), out, source, static_cast<float>(config_.prior));
  for (int s = 0; s < n; ++s) out[s] = std::clamp(out[s], lo, hi);
}

}  // namespace hsr
