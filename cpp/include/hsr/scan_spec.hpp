#pragma once
// ScanSpec: the angular and range layout of a LaserScan-like array (ROS sensor_msgs/LaserScan).
#include <Eigen/Core>

namespace hsr {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kTwoPi = 2.0 * kPi;

// The scan the planner expects: its slot count and range band. The defaults are the paper's
// planner (a TurtleBot3 LDS-01: 24 slots of 15 degrees, 0.12-3.5 m); they are defined here
// only, and Python reads them from the core. A Layout holds one, builds its ScanSpec with its
// band and hands it to the Estimator.
struct PlannerSpec {
  int n_total = 24;         // slots round the circle
  double range_min = 0.12;  // m; nearer readings read range_min
  double range_max = 3.5;   // m; no return reads range_max
  // The widest band accepted, m: the outputs are float32, and a band near float's limit
  // overflows to inf (interpolating inf with inf gave NaN slots; found by fuzz_estimator).
  static constexpr double kMaxRange = 1e6;
  // Throws std::invalid_argument unless 2 <= n_total <= 1024 and
  // 0 <= range_min < range_max <= kMaxRange.
  void validate() const;
  bool operator==(const PlannerSpec& o) const {
    return n_total == o.n_total && range_min == o.range_min && range_max == o.range_max;
  }
  bool operator!=(const PlannerSpec& o) const { return !(*this == o); }
};

// Beam i is centred at angle_min + i * angle_increment (radians, counter-clockwise, 0 = front)
// and covers [a_i - inc/2, a_i + inc/2). Immutable once built: every constructor validates.
class ScanSpec {
 public:
  // Throws std::invalid_argument on non-finite values, increment <= 0, angle_max < angle_min,
  // a span over 2*pi, range_min < 0 or range_min >= range_max.
  ScanSpec(double angle_min, double angle_max, double angle_increment,
           double range_min = PlannerSpec{}.range_min, double range_max = PlannerSpec{}.range_max);

  // The paper's equations (2)-(7) for a camera of horizontal field of view fov_deg (degrees).
  static ScanSpec from_fov(double fov_deg, double range_min = PlannerSpec{}.range_min,
                           double range_max = PlannerSpec{}.range_max);
  // A full-circle laser: beam 0 at angle 0, counter-clockwise, increment 2*pi / n_beams.
  static ScanSpec laser(int n_beams = PlannerSpec{}.n_total,
                        double range_min = PlannerSpec{}.range_min,
                        double range_max = PlannerSpec{}.range_max);

  double angle_min() const { return angle_min_; }
  double angle_max() const { return angle_max_; }
  double angle_increment() const { return angle_increment_; }
  double range_min() const { return range_min_; }
  double range_max() const { return range_max_; }
  int n_beams() const { return n_beams_; }
  // True when the beams tile the whole circle, so every direction falls in some beam.
  bool full_circle() const { return full_circle_; }

  Eigen::VectorXd angles() const;
  // Beam index of a direction (radians, any value), or -1 when it lies outside every beam.
  // The reference definition of binning: double precision, wrap-around modulo 2*pi.
  int beam_index(double angle) const;
  // How far a direction lies counter-clockwise of the first beam's lower edge, in [0, 2*pi).
  double offset(double angle) const;

  bool operator==(const ScanSpec& other) const;
  bool operator!=(const ScanSpec& other) const { return !(*this == other); }

 private:
  double angle_min_, angle_max_, angle_increment_, range_min_, range_max_;
  int n_beams_;
  bool full_circle_;
};

}  // namespace hsr
