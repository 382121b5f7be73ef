#include "hsr/estimator.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#include "hsr/estimator_map.hpp"
#include "hsr/estimator_memoryless.hpp"
#include "hsr/estimator_paper.hpp"
#include "hsr/estimator_reproject.hpp"

namespace hsr {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr int kLutBins = 4096;

double ccw_distance(double from, double to) {
  double d = std::fmod(to - from, kTwoPi);
  if (d < 0) d += kTwoPi;
  return d;
}

void require_finite_motion(double v, const char* name) {
  if (!std::isfinite(v)) {
    std::ostringstream os;
    os << name << " must be finite, got " << v;
    throw std::invalid_argument(os.str());
  }
}

}  // namespace

Eigen::Vector3d motion_from_velocity(double v, double w, double dt) {
  require_finite_motion(v, "v");
  require_finite_motion(w, "w");
  require_finite_motion(dt, "dt");
  if (dt < 0) throw std::invalid_argument("dt must be >= 0");
  const double th = w * dt;
  if (!std::isfinite(th) || !std::isfinite(v * dt))
    throw std::invalid_argument("v * dt and w * dt must be finite (they overflow)");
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

// ---------------------------------------------------------------------------------------
// Estimator: the shared intake and finish

void check_prior(double prior, const PlannerSpec& band) {
  if (!std::isnan(prior) && (prior < band.range_min || prior > band.range_max))
    throw std::invalid_argument("prior must be NaN or lie in [range_min, range_max]");
}

Estimator::Estimator(const Layout& layout, double prior) : layout_(layout) {
  const PlannerSpec& band = layout_.planner();
  check_prior(prior, band);
  prior_ = static_cast<float>(std::isnan(prior) ? band.range_max : prior);
}

float Estimator::to_band(double v) const {
  if (std::isnan(v)) return kNaN;
  return static_cast<float>(
      std::clamp(v, layout_.planner().range_min, layout_.planner().range_max));
}

void Estimator::intake(const float* y, float* out, std::uint8_t* source) const {
  const PlannerSpec& band = layout_.planner();
  for (int s = 0; s < layout_.n_total(); ++s) {
    out[s] = kNaN;
    source[s] = kPrior;
    if (!layout_.is_known(s)) continue;
    const float v = y[s];
    if (std::isnan(v)) continue;  // unknown even where the layout expects a beam
    out[s] = v == kInf    ? static_cast<float>(band.range_max)
             : v == -kInf ? static_cast<float>(band.range_min)
                          : v;
    source[s] = kMeasured;
  }
}

void Estimator::finish(float* out, std::uint8_t* source) const {
  const int n = layout_.n_total();
  const float lo = static_cast<float>(layout_.planner().range_min);
  const float hi = static_cast<float>(layout_.planner().range_max);
  for (int s = 0; s < n; ++s)
    if (!std::isnan(out[s])) out[s] = std::clamp(out[s], lo, hi);
  interpolate_circular(layout_.slot_angles(), out, source, prior_);
  for (int s = 0; s < n; ++s) out[s] = std::clamp(out[s], lo, hi);
}

void Estimator::step(const float* y, double dx, double dy, double dtheta, float* out,
                     std::uint8_t* source) {
  require_finite_motion(dx, "dx");
  require_finite_motion(dy, "dy");
  require_finite_motion(dtheta, "dtheta");
  intake(y, out, source);
  estimate(Motion{dx, dy, dtheta}, out, source);
  finish(out, source);
  remember(out);
}

// ---------------------------------------------------------------------------------------
// SlotLookup

SlotLookup::SlotLookup(const Layout& layout) {
  // The nearest unknown slot is piecewise constant in angle, with breaks half-way between
  // neighbouring unknown slots; a bin narrower than half their spacing (n_total <= 1024)
  // holds at most one break, so the nearest slots at its two ends are the only candidates.
  auto nearest_to = [&](double angle) {
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (int s : layout.unknown_slots()) {
      const double d = std::abs(wrap_angle(layout.slot_angles()[s] - angle));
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
}

int SlotLookup::nearest_unknown(const Layout& layout, double bearing) const {
  if (!std::isfinite(bearing)) return -1;
  const double w = wrap_angle(bearing);  // (-pi, pi]: the bin index below is in [0, kLutBins)
  const int b = std::clamp(static_cast<int>((w + kPi) * (kLutBins / kTwoPi)), 0, kLutBins - 1);
  const auto [lo, hi] = nearest_[b];
  if (lo == hi) return lo;
  const Eigen::VectorXd& a = layout.slot_angles();
  return std::abs(wrap_angle(a[lo] - w)) <= std::abs(wrap_angle(a[hi] - w)) ? lo : hi;
}

int SlotLookup::slot_for(const Layout& layout, double bearing, const std::uint8_t* source) const {
  if (!std::isfinite(bearing)) return -1;
  const int beam = layout.scan_spec().beam_index(bearing);
  if (beam >= 0) {
    const int k = layout.slot_of_beam()[beam];
    return source[k] == kMeasured ? -1 : k;
  }
  return nearest_unknown(layout, bearing);
}

std::unique_ptr<Estimator> make_estimator(const Layout& layout, Estimator::Method method) {
  switch (method) {
    case Estimator::Method::Paper:
      return std::make_unique<PaperEstimator>(layout);
    case Estimator::Method::Reproject:
      return std::make_unique<ReprojectEstimator>(layout);
    case Estimator::Method::None:
      return std::make_unique<NoneEstimator>(layout);
    case Estimator::Method::Interpolate:
      return std::make_unique<InterpolateEstimator>(layout);
    case Estimator::Method::Map:
      return std::make_unique<MapEstimator>(layout);
  }
  throw std::invalid_argument("unknown estimator method");
}

}  // namespace hsr
