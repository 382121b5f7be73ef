#include <algorithm>
#include <cmath>

#include "hsr/depth_pass.hpp"

namespace hsr::detail {

template <typename T>
void splat_pixel(const DepthPass<T>& p, Eigen::Index u, const Eigen::Vector3d& rowd, Compute<T> X,
                 Compute<T> Y, Compute<T> r, Compute<T> d, bool close, float* bins) {
  using C = Compute<T>;
  // The centre, exactly. Then, per side, every beam whose aperture the segment from the centre
  // to that edge of the pixel reaches takes the edge's range (the nearer side wins), except the
  // centre's own beam when the centre is in its aperture; an edge beyond range_max reaches
  // nothing (footprint=False has no point there either). A too-close pixel's edges mark the
  // beams they reach too close instead: the range band does not apply to it, and any valid
  // return in those beams still wins.
  const ScanSpec& spec = p.h.spec();
  const double phi_c = std::atan2(double(Y), double(X));
  const int bc = p.h.beam_index(phi_c);
  if (bc >= 0) Binner<C>::keep_min(bins, bc, r);
  const double fc = spec.offset(phi_c) / p.inc;  // in [0, turn)
  if (!std::isfinite(fc)) return;
  for (int side = 0; side < 2; ++side) {
    const Eigen::Vector3d pe = double(d) * (p.tab.edge.col(u + side) + rowd) + p.t;
    const double re =
        close ? double(kTooCloseValue) : std::max(std::hypot(pe.x(), pe.y()), spec.range_min());
    if (!close && !(re <= spec.range_max())) continue;  // also NaN
    // The edge's position is its point's (beam_index floors the same offset / inc): an edge
    // exactly on a bin edge reaches the beam its azimuth is in, not one that a rounding of
    // fc + dphi / inc happens to give.
    const double fe = spec.offset(std::atan2(pe.y(), pe.x())) / p.inc;  // [0, turn)
    if (!std::isfinite(fe)) continue;
    BeamRange ranges[2];
    const int m = side_beams(fc, fe, p.turn, p.a, p.n, ranges);
    for (int i = 0; i < m; ++i)
      for (int b = ranges[i].lo; b <= ranges[i].hi; ++b)
        if (b != bc) Binner<C>::keep_min(bins, b, re);  // bc holds the centre
  }
}

template <typename T>
void exact_pixels(const DepthPass<T>& p, Eigen::Index v, const T* src,
                  const std::vector<Eigen::Index>& cols, float* bins) {
  using C = Compute<T>;
  constexpr C kInfC = std::numeric_limits<C>::infinity();
  const DepthTablesT<C>& tab = p.tab;
  const C rx = tab.rowx[v], ry = tab.rowy[v], rz = tab.rowz[v];
  const Eigen::Vector3d rowd = p.row_ray(v);
  const bool too_close = p.too_close;
  const C md = p.md;
  run_dispatched([&](auto simd) {
    constexpr bool kSimd = decltype(simd)::value;
    alignas(64) C d[kChunk], X[kChunk], Y[kChunk], Z[kChunk], hw[kChunk], r[kChunk], tc[kChunk];
    alignas(64) std::int32_t idx[kChunk];
    for (std::size_t c0 = 0; c0 < cols.size(); c0 += kChunk) {
      const int m = static_cast<int>(std::min<std::size_t>(kChunk, cols.size() - c0));
      for (int j = 0; j < m; ++j) {
        const C dv = p.depth(src[cols[c0 + j]]);
        const bool close = too_close & (dv < md) & ((dv > C(0)) | (dv == -kInfC));
        tc[j] = close ? C(1) : C(0);
        const C de = (dv == -kInfC) ? md : dv;  // -inf: placed at min_depth on its ray
        d[j] = (close | (de > C(0))) ? de : std::numeric_limits<C>::quiet_NaN();
      }
      for (int j = 0; j < m; ++j) {
        const Eigen::Index u = cols[c0 + j];
        X[j] = d[j] * (tab.colx[u] + rx) + p.tx;
        Y[j] = d[j] * (tab.coly[u] + ry) + p.ty;
        Z[j] = d[j] * (tab.colz[u] + rz) + p.tz;
        hw[j] = d[j] * p.hw_unit;
      }
      if (!p.footprint) {
        if (too_close)
          p.bin.template classify<false, kSimd, true>(m, X, Y, Z, nullptr, tc, idx, r);
        else
          p.bin.template classify<false, kSimd, false>(m, X, Y, Z, nullptr, nullptr, idx, r);
        p.bin.scatter(m, idx, r, X, Y, bins);
        continue;
      }
      // Pixels whose footprint the fast angle puts safely inside one membership keep their
      // classification; the others (kSplat) are splatted exactly.
      if (too_close)
        p.bin.template classify<true, kSimd, true>(m, X, Y, Z, hw, tc, idx, r);
      else
        p.bin.template classify<true, kSimd, false>(m, X, Y, Z, hw, nullptr, idx, r);
      p.bin.scatter(m, idx, r, bins, [&](int j, float* o) {
        splat_pixel(p, cols[c0 + j], rowd, X[j], Y[j], r[j], d[j], too_close && tc[j] != C(0), o);
      });
    }
  });
}

#define HSR_DEPTH_EXACT(T)                                                                \
  template void exact_pixels<T>(const DepthPass<T>&, Eigen::Index, const T*,              \
                                const std::vector<Eigen::Index>&, float*);                \
  template void splat_pixel<T>(const DepthPass<T>&, Eigen::Index, const Eigen::Vector3d&, \
                               Compute<T>, Compute<T>, Compute<T>, Compute<T>, bool, float*);
HSR_DEPTH_EXACT(std::uint16_t)
HSR_DEPTH_EXACT(float)
HSR_DEPTH_EXACT(double)
#undef HSR_DEPTH_EXACT

}  // namespace hsr::detail
