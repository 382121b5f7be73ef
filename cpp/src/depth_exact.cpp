#include <algorithm>
#include <cmath>

#include "hsr/depth_pass.hpp"

namespace hsr::detail {

int side_beams(double fc, double fe, double turn, double a, int n, BeamRange out[2]) {
  // The segment from fc to fe the shorter way round (positions in beams from the first edge):
  // [lo, hi], or, when that is more than half a turn, the rest of the circle, [hi, turn] and
  // [0, lo], through the first edge and, for a partial circle, the gap (which way a half-turn
  // segment goes is a tie). Decided on the positions, so a rounding of an angle never turns a
  // tiny footprint into most of the circle. The beams b whose aperture [b + 1/2 - a, b + 1/2 +
  // a] meets a piece (for the whole bin, a = 1/2, the bin is half-open as a point's is: b >=
  // floor(lo)) are an integer range per piece, clamped to the spec's beams. So a pixel costs
  // O(n_beams) however large its footprint; a loop stepping a double position from lo to hi
  // would never end once positions pass 2^53 (a tiny angle_increment: turn ~ 1e20 beams).
  const double lo = std::min(fc, fe), hi = std::max(fc, fe);
  double pieces[2][2] = {{lo, hi}, {1.0, 0.0}};  // the second: empty
  if (hi - lo > 0.5 * turn)
    pieces[0][0] = 0.0, pieces[0][1] = lo, pieces[1][0] = hi, pieces[1][1] = turn;
  int count = 0;
  for (const auto& pc : pieces) {
    if (!(pc[0] <= pc[1])) continue;  // an empty piece
    const double b_lo = std::max({0.0, std::ceil(pc[0] - 0.5 - a), std::floor(pc[0])});
    const double b_hi = std::min(n - 1.0, std::floor(pc[1] - 0.5 + a));
    if (!(b_lo <= b_hi)) continue;  // both in [0, n - 1] past this test
    out[count++] = {static_cast<int>(b_lo), static_cast<int>(b_hi)};
  }
  return count;
}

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
