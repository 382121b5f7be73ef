#pragma once
// The stages of Homogenizer::from_depth (docs/method.md, "Depth images"): the per-call constants
// (DepthPass), the exact per-pixel kernel with the footprint splat, the column sweep of a level
// camera and the per-pixel fast pass of any other camera. Each pass bins the rows [v0, v1) of
// one task into its own bins. Internal to the core (namespace hsr::detail).
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "hsr/binner.hpp"
#include "hsr/depth_tables.hpp"
#include "hsr/homogenize.hpp"

namespace hsr::detail {

// The constants of one from_depth call, in the compute precision C, and its tables.
template <typename T>
struct DepthPass {
  using C = Compute<T>;
  const Homogenizer& h;
  const DepthView<T>& D;
  const PinholeIntrinsics& K;
  bool footprint;
  const DepthTablesT<C>& tab;
  const SweepTablesT<T, C>& sw;
  Binner<C> bin;
  Eigen::Vector3d t;  // the camera's offset
  // The footprint's half-length bound in beams per metre of depth (see the exact kernel).
  C hw_unit;
  C scale, md, r2lo, r2hi, tx, ty, tz;
  bool too_close;
  double inc, turn, a;  // a: the aperture's half-width in beams, 1/2 for the whole bin
  int n;

  DepthPass(const Homogenizer& hom, const DepthView<T>& view, const PinholeIntrinsics& k, bool fp,
            const DepthGeometry<T, C>& g)
      : h(hom), D(view), K(k), footprint(fp), tab(*g.tables), sw(*g.sweep), bin(hom) {
    const Eigen::Matrix4d& E = hom.extrinsic();
    t = E.topRightCorner<3, 1>();
    // The footprint's half-length in the robot's xy plane per metre of depth; seen from the
    // origin at range r it spans at most asin(h/r) <= 1.05 h/r rad while h/r <= 1/2.
    const double h_unit = 0.5 * E.block<2, 1>(0, 0).norm() / k.fx;
    inc = hom.spec().angle_increment();
    hw_unit = static_cast<C>(1.05 * h_unit / inc);
    scale = static_cast<C>(view.scale);
    too_close = hom.options().min_depth.has_value();
    md = too_close ? static_cast<C>(*hom.options().min_depth) : C(0);
    r2lo = squared_threshold(bin.rmin, true), r2hi = squared_threshold(bin.rmax, false);
    tx = static_cast<C>(t.x()), ty = static_cast<C>(t.y()), tz = static_cast<C>(t.z());
    turn = kTwoPi / inc;  // a full turn, in beams (inf for a subnormal increment)
    a = std::min(aperture_in_beams(hom), 0.5);
    n = hom.spec().n_beams();
  }

  C depth(T x) const { return static_cast<C>(x) * scale; }  // as DepthView defines it
  // The row part of the ray through row v, in the robot frame (double, as the splat takes it).
  Eigen::Vector3d row_ray(Eigen::Index v) const {
    return h.extrinsic().template block<3, 1>(0, 1) * ((static_cast<double>(v) - K.cy) / K.fy);
  }
};

// The rows of a depth view with unit column stride: a strided row is gathered first (depth
// scale 1 then keeps the values bit for bit).
template <typename T>
class RowSource {
 public:
  explicit RowSource(const DepthView<T>& D) : D_(D), buf_(D.col_stride != 1 ? D.cols : 0) {}
  const T* operator()(Eigen::Index v) {
    const T* row = D_.data + v * D_.row_stride;
    if (D_.col_stride == 1) return row;
    for (Eigen::Index u = 0; u < D_.cols; ++u) buf_[u] = row[u * D_.col_stride];
    return buf_.data();
  }

 private:
  const DepthView<T>& D_;
  std::vector<T> buf_;
};

// The exact per-point kernel on the pixels `cols` of row v (src: the row's values): each pixel's
// point through Binner's classification, the footprint (footprint on) through splat_pixel.
template <typename T>
void exact_pixels(const DepthPass<T>& p, Eigen::Index v, const T* src,
                  const std::vector<Eigen::Index>& cols, float* bins);

// One pixel's footprint, exactly: its centre (X, Y; range r, kTooCloseValue when close) into its
// beam, and per side every other beam whose aperture the segment from the centre to that edge
// (u -+ 1/2 at depth d, row part rowd) reaches, the edge's range (close: kTooCloseValue).
template <typename T>
void splat_pixel(const DepthPass<T>& p, Eigen::Index u, const Eigen::Vector3d& rowd, Compute<T> X,
                 Compute<T> Y, Compute<T> r, Compute<T> d, bool close, float* bins);

// The column sweep of a level camera (SweepTablesT ok) over rows [v0, v1).
template <typename T>
void sweep_rows(const DepthPass<T>& p, Eigen::Index v0, Eigen::Index v1, float* bins);

// The per-pixel fast pass over rows [v0, v1): any camera.
template <typename T>
void scan_rows(const DepthPass<T>& p, Eigen::Index v0, Eigen::Index v1, float* bins);

}  // namespace hsr::detail
