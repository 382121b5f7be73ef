#pragma once
// Homogenization (paper Section III-A): a point cloud or depth image -> a LaserScan-like array.
#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>

#include "hsr/scan_spec.hpp"

namespace hsr {

// A read-only strided view of 3-D points: point (row, col) has coordinate k at
// data[row * row_stride + col * col_stride + k * coord_stride] (strides in elements, may be
// negative). An unorganized (P, 3) cloud is rows = 1, cols = P.
template <typename T>
struct PointsView {
  const T* data = nullptr;
  Eigen::Index rows = 0, cols = 0;
  Eigen::Index row_stride = 0, col_stride = 3, coord_stride = 1;
};

// A read-only strided depth image; metres = value * scale, value <= 0 or non-finite = no return.
template <typename T>
struct DepthView {
  const T* data = nullptr;
  Eigen::Index rows = 0, cols = 0;
  Eigen::Index row_stride = 0, col_stride = 1;
  double scale = 1.0;
};

// Pinhole intrinsics in pixels; pixel (row v, column u) has its centre at (u, v).
struct PinholeIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
};

// Options beside the paper's reading (docs/method.md, "Beyond the paper"); the defaults are
// the paper's.
struct HomogenizerOptions {
  // Ray-like beams: a beam keeps only returns within +-aperture (radians) of its centre angle
  // (closed interval, inside its bin); +inf, or anything >= angle_increment / 2, is the whole
  // bin. Must be > 0.
  double aperture = std::numeric_limits<double>::infinity();
  // Too close (REP-117): when set (metres, >= 0), a return nearer than min_depth (depth
  // images: the pixel's depth; clouds: the point's sensor-frame z, i.e. an optical-frame
  // cloud), and a depth pixel of -inf (placed at min_depth on its ray), is "too close": a beam
  // with no valid return but such a point in its height band reads -inf. Unset: they are no
  // return, as before.
  std::optional<double> min_depth;
  // Beams the sensor cannot see: a beam whose aperture lies mostly (more than half) outside
  // the view reads NaN, "not a measurement", whatever it holds. The view is the azimuth span
  // of the image border's rays (depth images) or of the cloud's finite points, measured
  // counter-clockwise from the spec's first bin edge. Off: such beams read +inf or a return.
  bool mark_unseen = false;
};

// A too-close beam while binning: a value above every valid range (range_max is finite) and
// below +inf, so that one min merges valid returns, too-close points and empty beams; it is
// turned into -inf at the end.
inline constexpr float kTooCloseValue = std::numeric_limits<float>::max();

struct DepthCache;

// Bins points into the beams of a ScanSpec, keeping the nearest range per beam.
//
// Per point: p' = extrinsic * p (sensor frame -> robot base frame); drop a non-finite p';
// keep min_height <= z' <= max_height; r = hypot(x', y') and keep range_min <= r <= range_max;
// the beam is spec.beam_index(atan2(y', x')); a beam with no point reads +inf (REP-117).
// Arithmetic runs in the input's precision with an exact double-precision fallback for points
// near a bin edge, so bin membership is always spec.beam_index of the transformed point.
// HomogenizerOptions adds ray-like beams, the too-close state and unseen beams.
class Homogenizer {
 public:
  // extrinsic must be rigid (orthonormal rotation, det +1, last row 0 0 0 1), heights not NaN
  // and min_height <= max_height; n_threads 0 means one per hardware thread, at most
  // kMaxThreads.
  explicit Homogenizer(const ScanSpec& spec,
                       const Eigen::Matrix4d& extrinsic = Eigen::Matrix4d::Identity(),
                       double min_height = -std::numeric_limits<double>::infinity(),
                       double max_height = std::numeric_limits<double>::infinity(),
                       int n_threads = 1, const HomogenizerOptions& options = {});

  static constexpr int kMaxThreads = 256;

  const ScanSpec& spec() const { return spec_; }
  const Eigen::Matrix4d& extrinsic() const { return extrinsic_; }
  double min_height() const { return min_height_; }
  double max_height() const { return max_height_; }
  int n_threads() const { return n_threads_; }
  const HomogenizerOptions& options() const { return options_; }

  // The reference definition of a direction's beam: spec().beam_index(angle), or -1 where the
  // direction lies outside that beam's aperture (|remainder(angle - centre, 2 pi)| > aperture).
  int beam_index(double angle) const;

  // out must hold spec().n_beams() floats. Thread-safe: the object is not modified.
  template <typename T>
  void homogenize(const PointsView<T>& points, float* out) const;
  Eigen::VectorXf homogenize(
      const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>& points)
      const;

  // Back-projects a depth image in the camera's optical frame (z forward, x right, y down) and
  // bins it. With footprint, each pixel also covers its horizontal extent (u - 1/2, u + 1/2)
  // at its depth, so a beam narrower than the pixel spacing is not left empty. Per-column
  // tables (which beam a column reaches beyond which depth) are computed on the first call
  // for an image size and intrinsics and reused while they stay the same.
  template <typename T>
  void from_depth(const DepthView<T>& depth, const PinholeIntrinsics& K, bool footprint,
                  float* out) const;

 private:
  ScanSpec spec_;
  Eigen::Matrix4d extrinsic_;
  double min_height_, max_height_;
  int n_threads_;
  HomogenizerOptions options_;
  // The depth tables of the last (size, intrinsics) seen, per compute precision; shared by
  // copies, guarded by its own mutex (from_depth stays const and thread-safe).
  std::shared_ptr<DepthCache> depth_cache_;
};

// One-shot convenience: Homogenizer(spec, extrinsic, min_height, max_height).homogenize(points).
Eigen::VectorXf homogenize(
    const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>& points,
    const ScanSpec& spec, const Eigen::Matrix4d& extrinsic = Eigen::Matrix4d::Identity(),
    double min_height = -std::numeric_limits<double>::infinity(),
    double max_height = std::numeric_limits<double>::infinity());

// Validates intrinsics and a depth scale: fx, fy and depth_scale finite, > 0 and normal
// float32 values (in [FLT_MIN, FLT_MAX]); cx, cy finite with |v| <= FLT_MAX. Throws
// std::invalid_argument naming the offending argument.
void check_intrinsics(const PinholeIntrinsics& K, double depth_scale);

// Validates a 4x4 rigid transform (finite, last row 0 0 0 1, rotation orthonormal with det +1,
// translation within float32 range); throws std::invalid_argument naming `name` otherwise.
void check_rigid(const Eigen::Matrix4d& m, const char* name);

extern template void Homogenizer::homogenize<float>(const PointsView<float>&, float*) const;
extern template void Homogenizer::homogenize<double>(const PointsView<double>&, float*) const;
extern template void Homogenizer::from_depth<float>(const DepthView<float>&,
                                                    const PinholeIntrinsics&, bool, float*) const;
extern template void Homogenizer::from_depth<double>(const DepthView<double>&,
                                                     const PinholeIntrinsics&, bool, float*) const;
extern template void Homogenizer::from_depth<std::uint16_t>(const DepthView<std::uint16_t>&,
                                                            const PinholeIntrinsics&, bool,
                                                            float*) const;

}  // namespace hsr
