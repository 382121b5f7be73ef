#include "hsr/estimator_paper.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hsr {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// Below these, a displacement or a turn is zero: the formulas of Alg. 1-2 divide by them.
constexpr double kTinyDistance = 1e-9;  // m
constexpr double kTinyAngle = 1e-9;     // rad

// sgn with sgn(0) = +1: a point straight ahead stays on the heading line (Alg. 1, eq. 16).
double sign_of(double v) { return v < 0 ? -1.0 : 1.0; }

double clamp_cos(double c) { return std::clamp(c, -1.0, 1.0); }

}  // namespace

std::vector<int> back_slots(const Layout& layout) {
  std::vector<int> unknown = layout.unknown_slots();
  // Ties (an aligned layout's slots 10 and 14) go to the lower slot, as the paper's 10-13.
  std::stable_sort(unknown.begin(), unknown.end(), [&](int a, int b) {
    return std::abs(wrap_angle(layout.slot_angles()[a] - kPi)) <
           std::abs(wrap_angle(layout.slot_angles()[b] - kPi)) - 1e-9;
  });
  unknown.resize(std::min<size_t>(4, unknown.size()));
  std::sort(unknown.begin(), unknown.end());
  return unknown;
}

void PaperConfig::validate(const PlannerSpec& band) const {
  if (!std::isfinite(back_init) || back_init < band.range_min || back_init > band.range_max)
    throw std::invalid_argument("back_init must lie in [range_min, range_max]");
  check_prior(prior, band);
}

PaperEstimator::PaperEstimator(const Layout& layout, const PaperConfig& config)
    : Estimator(layout, config.prior), config_(config), lookup_(layout) {
  config.validate(layout.planner());
  back_slots_ = hsr::back_slots(layout);
  is_back_.assign(layout.n_total(), false);
  for (int s : back_slots_) is_back_[s] = true;
  reset();
}

void PaperEstimator::reset() {
  has_memory_ = false;
  previous_.assign(layout().n_total(), kNaN);
}

void PaperEstimator::remember(const float* out) {
  previous_.assign(out, out + layout().n_total());
  has_memory_ = true;
}

void PaperEstimator::estimate(const Motion& m, float* out, std::uint8_t* source) {
  const Layout& L = layout();
  const int n = L.n_total();
  const Eigen::VectorXd& phi = L.slot_angles();
  if (!has_memory_) {
    // Alg. 3, step 0: the back values start collision-free, below range_max.
    for (int b : back_slots_) {
      if (source[b] == kMeasured) continue;
      out[b] = static_cast<float>(config_.back_init);
      source[b] = kBackValue;
    }
    return;
  }
  const double dx = m.dx, dy = m.dy, dtheta = m.dtheta;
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
      // Here and below: a point where the robot now is, or one so far that its range
      // overflows (a huge motion: d * d is inf), gives no estimate.
      if (x < kTinyDistance || !std::isfinite(x)) continue;
      const double rho = std::acos(clamp_cos((d * d + x * x - p * p) / (2 * d * x)));  // (19)
      eta = wrap_angle((kPi - rho) * sign_of(f) + mu);                                 // (16)
    } else {
      // Alg. 2, angular motion (eqs. 20-28), with d the chord of the arc.
      const double lambda = (kPi - turn) / 2;                                     // (22)
      const double beta = kPi / 2 - lambda;                                       // (23)
      const double alpha = std::abs(phi[s]) + beta;                               // (24)
      x = std::sqrt(std::max(0.0, p * p + d * d - 2 * p * d * std::cos(alpha)));  // (25)
      if (x < kTinyDistance || !std::isfinite(x)) continue;
      const double zeta = std::acos(clamp_cos((d * d + x * x - p * p) / (2 * d * x)));  // (26)
      const double rho = zeta - beta;                                                   // (27)
      eta = wrap_angle((kPi - rho) * sign_of(phi[s]));                                  // (28)
    }
    // "if eta < theta: pass; else compatible beam" (a NaN eta from an inf/inf gives -1).
    const int k = lookup_.slot_for(L, eta, source);
    if (k < 0) continue;
    // Several points may land in one slot: the nearest wins (the paper's loop order is
    // unspecified; the minimum is order-free and errs towards caution).
    const float r = to_band(x);
    if (std::isnan(est[k]) || r < est[k]) est[k] = r;
  }
  for (int s = 0; s < n; ++s) {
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
    out[b] = to_band(previous_[b] + z);                  // (29)
    source[b] = kBackValue;
  }
}

}  // namespace hsr
