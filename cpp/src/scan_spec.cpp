#include "hsr/scan_spec.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hsr {
namespace {

// Slack for counting beams: (angle_max - angle_min) / inc is an integer in exact arithmetic
// for every spec we build, but rounds to k - 1e-15 in floating point.
constexpr double kCountSlack = 1e-9;

[[noreturn]] void fail(const std::string& what) { throw std::invalid_argument(what); }

void require_finite(double v, const char* name) {
  if (!std::isfinite(v)) {
    std::ostringstream os;
    os << name << " must be finite, got " << v;
    fail(os.str());
  }
}

}  // namespace

void PlannerSpec::validate() const {
  // Up to 1024 slots: the estimator's nearest-slot table assumes slots wider than 2 of its
  // 4096 bins.
  if (n_total < 2 || n_total > 1024)
    fail("n_total must be in [2, 1024], got " + std::to_string(n_total));
  require_finite(range_min, "range_min");
  require_finite(range_max, "range_max");
  if (range_min < 0.0) fail("range_min must be >= 0");
  if (!(range_min < range_max)) fail("range_min must be < range_max");
  if (range_max > kMaxRange) fail("range_max must be <= 1e6 m (the planner's ranges are float32)");
}

ScanSpec::ScanSpec(double angle_min, double angle_max, double angle_increment, double range_min,
                   double range_max)
    : angle_min_(angle_min),
      angle_max_(angle_max),
      angle_increment_(angle_increment),
      range_min_(range_min),
      range_max_(range_max) {
  require_finite(angle_min, "angle_min");
  require_finite(angle_max, "angle_max");
  require_finite(angle_increment, "angle_increment");
  require_finite(range_min, "range_min");
  require_finite(range_max, "range_max");
  if (!(angle_increment > 0.0)) fail("angle_increment must be > 0");
  if (angle_max < angle_min) fail("angle_max must be >= angle_min");
  const double span = angle_max - angle_min;
  if (span > kTwoPi * (1.0 + kCountSlack)) fail("angle_max - angle_min must be <= 2*pi");
  if (range_min < 0.0) fail("range_min must be >= 0");
  if (!(range_min < range_max)) fail("range_min must be < range_max");
  // Beams never overlap a full turn: a spec from -pi to pi has 2*pi/inc beams, not one more.
  const double by_span = std::floor(span / angle_increment + kCountSlack) + 1.0;
  const double by_turn = std::floor(kTwoPi / angle_increment + kCountSlack);
  const double n = std::max(1.0, std::min(by_span, by_turn));
  if (n > 1e7) fail("angle_increment is too small: more than 1e7 beams");
  n_beams_ = static_cast<int>(n);
  full_circle_ = n_beams_ * angle_increment >= kTwoPi * (1.0 - kCountSlack);
}

ScanSpec ScanSpec::from_fov(double fov_deg, double range_min, double range_max) {
  if (!std::isfinite(fov_deg) || fov_deg <= 0.0 || fov_deg > 360.0) {
    std::ostringstream os;
    os << "fov_deg must be finite and in (0, 360], got " << fov_deg;
    fail(os.str());
  }
  const double fov = fov_deg * kPi / 180.0;
  if (fov_deg == 360.0) {
    // Eqs. (5)-(7): N = 360/15 = 24 beams of 2*pi/24 from -pi (the sign of theta_min is
    // dropped in the printed eq. 5; see docs/method.md).
    const int n = 24;
    const double inc = kTwoPi / n;
    return ScanSpec(-kPi, -kPi + (n - 1) * inc, inc, range_min, range_max);
  }
  // Eq. (4): N = theta/15 + 2, rounded half up when theta/15 is not an integer.
  const int n = static_cast<int>(std::floor(fov_deg / 15.0 + 0.5)) + 2;
  const double inc = fov / (n - 1);          // eq. (3)
  const double amax = fov / 2.0 + 0.1;       // eq. (2)
  const double amin = amax - (n - 1) * inc;  // theta_min: N beams ending at theta_max
  return ScanSpec(amin, amax, inc, range_min, range_max);
}

ScanSpec ScanSpec::laser(int n_beams, double range_min, double range_max) {
  if (n_beams < 1 || n_beams > 10000000)
    fail("n_beams must be in [1, 10000000], got " + std::to_string(n_beams));
  const double inc = kTwoPi / n_beams;
  return ScanSpec(0.0, (n_beams - 1) * inc, inc, range_min, range_max);
}

Eigen::VectorXd ScanSpec::angles() const {
  Eigen::VectorXd a(n_beams_);
  for (int i = 0; i < n_beams_; ++i) a[i] = angle_min_ + i * angle_increment_;
  return a;
}

double ScanSpec::offset(double angle) const {
  const double start = angle_min_ - 0.5 * angle_increment_;
  double t = std::fmod(angle - start, kTwoPi);
  if (t < 0.0) t += kTwoPi;
  if (t >= kTwoPi) t -= kTwoPi;  // fmod of a tiny negative plus 2*pi can round up to 2*pi
  return t;
}

int ScanSpec::beam_index(double angle) const {
  if (!std::isfinite(angle)) return -1;
  const double k = std::floor(offset(angle) / angle_increment_);
  if (k < n_beams_) return static_cast<int>(k);
  return full_circle_ ? n_beams_ - 1 : -1;
}

bool ScanSpec::operator==(const ScanSpec& o) const {
  return angle_min_ == o.angle_min_ && angle_max_ == o.angle_max_ &&
         angle_increment_ == o.angle_increment_ && range_min_ == o.range_min_ &&
         range_max_ == o.range_max_;
}

}  // namespace hsr
