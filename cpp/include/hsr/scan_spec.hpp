#pragma once
// ScanSpec: the angular and range layout of a LaserScan-like array (ROS sensor_msgs/LaserScan).
#include <Eigen/Core>

namespace hsr {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kTwoPi = 2.0 * kPi;

// Beam i is centred at angle_min + i * angle_increment (radians, counter-clockwise, 0 = front)
// and covers [a_i - inc/2, a_i + inc/2). Immutable once built: every constructor validates.
class ScanSpec {
 public:
  // Throws std::invalid_argument on non-finite values, increment <= 0, angle_max < angle_min,
  // a span over 2*pi, range_min < 0 or range_min >= range_max.
  ScanSpec(double angle_min, double angle_max, double angle_increment, double range_min = 0.12,
           double range_max = 3.5);

  // The paper's equations (2)-(7) for a camera of horizontal field of view fov_deg (degrees).
  static ScanSpec from_fov(double fov_deg, double range_min = 0.12, double range_max = 3.5);
  // A full-circle laser: beam 0 at angle 0, counter-clockwise, increment 2*pi / n_beams.
  static ScanSpec laser(int n_beams = 24, double range_min = 0.12, double range_max = 3.5);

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
