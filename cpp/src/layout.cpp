#include "hsr/layout.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace hsr {

double wrap_angle(double a) {
  double w = std::remainder(a, kTwoPi);  // [-pi, pi]
  if (w <= -kPi) w += kTwoPi;
  return w;
}

namespace {

void check_args(double fov_deg, const PlannerSpec& planner) {
  if (!std::isfinite(fov_deg) || fov_deg <= 0.0 || fov_deg > 360.0) {
    std::ostringstream os;
    os << "fov_deg must be finite and in (0, 360], got " << fov_deg;
    throw std::invalid_argument(os.str());
  }
  planner.validate();
}

}  // namespace

Layout Layout::paper(double fov_deg, const PlannerSpec& planner) {
  check_args(fov_deg, planner);
  const int n_total = planner.n_total;
  const double rmin = planner.range_min, rmax = planner.range_max;
  // 360 degrees: eqs. (5)-(7) with N = n_total (24 in the paper) beams from -pi.
  const ScanSpec spec = fov_deg == 360.0 ? ScanSpec(-kPi, -kPi + (n_total - 1) * (kTwoPi / n_total),
                                                    kTwoPi / n_total, rmin, rmax)
                                         : ScanSpec::from_fov(fov_deg, rmin, rmax);
  const int n = spec.n_beams();
  if (n > n_total) {
    std::ostringstream os;
    os << "a " << fov_deg << " degree camera gives " << n
       << " beams (eq. 4), more than n_total = " << n_total;
    throw std::invalid_argument(os.str());
  }
  Layout L(Kind::Paper, fov_deg, planner, spec);
  // Eq. (8) as Table 1 reads it: the N/2 beams left of the front (X[N/2] .. X[N-1], counter-
  // clockwise) fill slots 0 .. N/2-1, and the N/2 right of it (X[0] .. X[N/2-1]) end at the
  // last slot. For an odd N the left half takes the extra beam.
  const int n_right = n / 2, n_left = n - n_right;
  L.slot_of_beam_.resize(n);
  for (int k = 0; k < n_left; ++k) L.slot_of_beam_[n_right + k] = k;
  for (int k = 0; k < n_right; ++k) L.slot_of_beam_[k] = n_total - n_right + k;
  L.slot_angles_ = Eigen::VectorXd::Constant(n_total, std::numeric_limits<double>::quiet_NaN());
  const Eigen::VectorXd a = spec.angles();
  for (int i = 0; i < n; ++i) L.slot_angles_[L.slot_of_beam_[i]] = wrap_angle(a[i]);
  const int n_u = n_total - n;
  if (n_u > 0) {
    // Eq. (14): Gamma, the angle from the last left beam round the back to the last right one.
    const double left_last = a[n - 1], right_last = a[0];
    L.gamma_ = kTwoPi - (left_last - right_last);
    // Eq. (10) prints xi = Gamma / N_u, which puts the last unknown slot on the last known
    // one; N_u slots strictly inside Gamma need N_u + 1 gaps (docs/method.md).
    L.xi_ = L.gamma_ / (n_u + 1);
    for (int j = 0; j < n_u; ++j)
      L.slot_angles_[n_left + j] = wrap_angle(left_last + (j + 1) * L.xi_);  // eq. (15)
  }
  L.finish();
  return L;
}

Layout Layout::aligned(double fov_deg, const PlannerSpec& planner) {
  check_args(fov_deg, planner);
  const int n_total = planner.n_total;
  const double rmin = planner.range_min, rmax = planner.range_max;
  const double inc = kTwoPi / n_total;
  if (fov_deg == 360.0) {
    Layout L(Kind::Aligned, fov_deg, planner, ScanSpec::laser(n_total, rmin, rmax));
    L.slot_angles_ = L.spec_.angles().unaryExpr([](double v) { return wrap_angle(v); });
    L.slot_of_beam_.resize(n_total);
    for (int i = 0; i < n_total; ++i) L.slot_of_beam_[i] = i;
    L.finish();
    return L;
  }
  // The laser beams whose centre lies inside the field of view (the edges included).
  const double half = 0.5 * fov_deg * kPi / 180.0;
  // At most n_total beams (an FOV a hair under 360 degrees must not wrap onto itself).
  const int m = std::min(static_cast<int>(std::floor(half / inc + 1e-9)), (n_total - 1) / 2);
  Layout L(Kind::Aligned, fov_deg, planner, ScanSpec(-m * inc, m * inc, inc, rmin, rmax));
  L.slot_angles_.resize(n_total);
  for (int k = 0; k < n_total; ++k) L.slot_angles_[k] = wrap_angle(k * inc);
  L.slot_of_beam_.resize(2 * m + 1);
  for (int i = 0; i <= 2 * m; ++i) L.slot_of_beam_[i] = ((i - m) % n_total + n_total) % n_total;
  L.gamma_ = kTwoPi - 2 * m * inc;
  L.xi_ = inc;
  L.finish();
  return L;
}

void Layout::finish() {
  const int n = n_total();
  known_mask_.assign(n, false);
  for (int s : slot_of_beam_) known_mask_[s] = true;
  known_.clear();
  unknown_.clear();
  for (int s = 0; s < n; ++s) (known_mask_[s] ? known_ : unknown_).push_back(s);
}

void Layout::sort(const float* x, float* y) const {
  for (int s = 0; s < n_total(); ++s) y[s] = std::numeric_limits<float>::quiet_NaN();
  for (size_t i = 0; i < slot_of_beam_.size(); ++i) y[slot_of_beam_[i]] = x[i];
}

}  // namespace hsr
