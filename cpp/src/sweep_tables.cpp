#include <algorithm>
#include <cmath>
#include <tuple>

#include "hsr/binner.hpp"
#include "hsr/depth_tables.hpp"

namespace hsr::detail {
namespace {

// The first key in [0, raw_top] where the monotone (false..true) pred of the raw value holds;
// raw_top + 1: none.
template <typename T, typename Pred>
std::int64_t first_key(const Pred& pred) {
  std::int64_t l = 0, r = raw_top<T>() + 1;
  while (l < r) {
    const std::int64_t m = l + (r - l) / 2;
    if (pred(raw_val<T>(m)))
      r = m;
    else
      l = m + 1;
  }
  return l;
}

// The memberships around the circle as pieces [lo, hi] of positions in beams from the first bin
// edge (as membership_interval gives them), each narrower than pi so that two half-planes
// bound it (see safe_depths). Neighbours of one code (the gaps on both sides of a bin edge
// under an aperture, the gap across the wrap) are one piece: a ray crossing between them needs
// no exact test.
std::vector<std::tuple<double, double, std::int32_t>> membership_pieces(const Homogenizer& h) {
  const ScanSpec& s = h.spec();
  const int n = s.n_beams();
  const double turn = kTwoPi / s.angle_increment(), a = aperture_in_beams(h);
  std::vector<std::tuple<double, double, std::int32_t>> p;
  auto add = [&](double lo, double hi, std::int32_t code) {
    if (!(hi > lo)) return;
    if (!p.empty() && std::get<2>(p.back()) == code && std::get<1>(p.back()) == lo) {
      std::get<1>(p.back()) = hi;
      return;
    }
    p.emplace_back(lo, hi, code);
  };
  for (int k = 0; k < n; ++k) {
    const double hk = (k == n - 1 && s.full_circle()) ? turn : k + 1.0;
    if (a < 0.5) {
      add(k, k + 0.5 - a, kDrop);
      add(k + 0.5 - a, k + 0.5 + a, k);
      add(k + 0.5 + a, hk, kDrop);
    } else {
      add(k, hk, k);
    }
  }
  if (!s.full_circle()) add(n, turn, kDrop);
  if (p.size() > 1 && std::get<2>(p.front()) == std::get<2>(p.back()) &&
      std::get<0>(p.front()) == 0) {
    std::get<1>(p.back()) = turn + std::get<1>(p.front());  // across the wrap
    p.erase(p.begin());
  }
  std::vector<std::tuple<double, double, std::int32_t>> out;
  const double wide = 0.5 * kPi / s.angle_increment();  // at most a quarter turn per piece
  // An increment too small for a turn to be a finite number of beams leaves no pieces: every
  // pixel then takes the exact kernel (fuzz_homogenize: a NaN piece count cast to int).
  if (!std::isfinite(turn) || !std::isfinite(wide) || !(wide > 0)) return out;
  for (const auto& [lo, hi, code] : p) {
    const double q = std::ceil((hi - lo) / wide);  // a piece spans at most two turns: q <= 8
    if (!(q >= 1 && q <= 8)) return {};
    const int m = static_cast<int>(q);
    for (int i = 0; i < m; ++i)
      out.emplace_back(lo + (hi - lo) * i / m, i + 1 == m ? hi : lo + (hi - lo) * (i + 1) / m,
                       code);
  }
  return out;
}

// The depths d at which a level camera's column u is safely inside one membership: per piece of
// membership_pieces, the interval [dlo, dhi] of d > 0 where every point P = d a + t of the
// column (a: the rays of rows 0 and H - 1 through the pixel's centre, or through its two
// horizontal edges with the footprint) is at least delta (wedge_margin) inside both edges of
// the piece's wedge (wedge_depths), so that such a pixel's beam needs no angle. Sorted by
// depth; the pieces' interiors are disjoint, so are the intervals.
std::vector<std::tuple<double, double, std::int32_t>> safe_depths(
    const Homogenizer& h, const PinholeIntrinsics& K, Eigen::Index u, Eigen::Index H,
    bool footprint, const std::vector<std::tuple<double, double, std::int32_t>>& pieces) {
  const Eigen::Matrix3d R = h.extrinsic().topLeftCorner<3, 3>();
  const double delta = wedge_margin(h);
  std::vector<Eigen::Vector2d> rays;
  for (double du : footprint ? std::vector<double>{-0.5, 0.5} : std::vector<double>{0.0})
    for (double v : {0.0, double(H - 1)})
      rays.push_back(
          (R.col(0) * ((u + du - K.cx) / K.fx) + R.col(1) * ((v - K.cy) / K.fy) + R.col(2))
              .head<2>());
  std::vector<std::tuple<double, double, std::int32_t>> out;
  for (const auto& [lo, hi, code] : pieces) {
    const DepthInterval d =
        wedge_depths(h, lo, hi, rays.data(), static_cast<int>(rays.size()), delta);
    if (d.lo <= d.hi) out.emplace_back(d.lo, d.hi, code);
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The per-call constants of building a sweep: the fast pass's expressions for a raw value.
template <typename T, typename C>
struct SweepBuild {
  const Homogenizer& h;
  const DepthTablesT<C>& B;
  C scale, tx, ty, r2lo, r2hi, md;
  bool too_close, footprint;
  std::vector<std::tuple<double, double, std::int32_t>> pieces;

  C depth(T x) const { return static_cast<C>(x) * scale; }  // as DepthView defines it
};

// Column u's part of the sweep tables (rlo, tck, colhi, its segments, collo and code); false if
// the column is not level or its range is not monotone in the depth (see build_sweep).
template <typename T, typename C>
bool sweep_column(const SweepBuild<T, C>& b, Eigen::Index u, SweepTablesT<T, C>& S) {
  const DepthTablesT<C>& B = b.B;
  const C ax = B.colx[u] + B.rowx[0], ay = B.coly[u] + B.rowy[0];
  bool level = true;
  for (Eigen::Index v = 1; level && v < B.H; ++v)
    level = (B.colx[u] + B.rowx[v] == ax) && (B.coly[u] + B.rowy[v] == ay);
  const C tx = b.tx, ty = b.ty;
  const bool mono = ((ax >= C(0) && tx >= C(0)) || (ax <= C(0) && tx <= C(0))) &&
                    ((ay >= C(0) && ty >= C(0)) || (ay <= C(0) && ty <= C(0)));
  // A column whose range is not monotone in the depth would need the exact kernel for all
  // its pixels, slower than the per-pixel fast pass: then the fast pass takes the image.
  if (!level || !mono) return false;
  auto r2 = [&](T x) {  // the fast pass's expressions (fast_row), in the same order
    const C dv = b.depth(x);
    const C Xv = dv * ax + tx, Yv = dv * ay + ty;
    return Xv * Xv + Yv * Yv;
  };
  S.rlo[u] = first_key<T>([&](T x) { return r2(x) >= b.r2lo; });
  if (b.too_close) S.tck[u] = first_key<T>([&](T x) { return b.depth(x) >= b.md; });
  S.colhi[u] = first_key<T>([&](T x) { return r2(x) > b.r2hi; }) - 1;
  for (const auto& [dl_, dh_, code] : safe_depths(b.h, B.K, u, B.H, b.footprint, b.pieces)) {
    // Copies: C++17 lets no lambda capture a structured binding (gcc allows it, clang not).
    const auto dl = dl_, dh = dh_;
    const std::int64_t a = first_key<T>([&](T x) { return double(b.depth(x)) >= dl; });
    const std::int64_t e = first_key<T>([&](T x) { return double(b.depth(x)) > dh; }) - 1;
    if (a > e) continue;
    S.seg_klo.push_back(a), S.seg_khi.push_back(e), S.seg_code.push_back(code);
  }
  S.seg_off.push_back(S.seg_klo.size());
  S.collo[u] = S.colhi[u] + 1;  // no last segment: every pixel in the band is decided alone
  const std::size_t last = S.seg_klo.size() - 1;
  if (S.seg_off[u + 1] > S.seg_off[u] && S.seg_khi[last] >= S.colhi[u]) {
    S.collo[u] = std::max({S.rlo[u], S.tck[u], S.seg_klo[last]});
    S.code[u] = S.seg_code[last];
  }
  return true;
}

// The row windows as raw values, clipped to the largest colhi (hicap): a pixel beyond it is
// beyond range_max in every column, and an integer image's top value stays free for "no pixel".
template <typename T, typename C>
void sweep_windows(const SweepBuild<T, C>& b, std::int64_t hicap, SweepTablesT<T, C>& S) {
  const Eigen::Index H = b.B.H;
  S.lo.resize(H);
  S.hi.resize(H);
  for (Eigen::Index v = 0; v < H; ++v) {
    const C dlo = b.B.dlo[v], dhi = b.B.dhi[v];
    const std::int64_t a = first_key<T>([&](T x) { return b.depth(x) >= dlo; });
    const std::int64_t e = std::min(first_key<T>([&](T x) { return b.depth(x) > dhi; }) - 1,
                                    std::max<std::int64_t>(hicap, 0));
    const bool empty = !(dlo <= dhi) || a > e;
    S.lo[v] = raw_val<T>(empty ? raw_top<T>() : a);
    S.hi[v] = raw_val<T>(empty ? 0 : e);
  }
}

}  // namespace

// The column sweep's tables. A level camera (no roll: DepthTablesT::windows; no tilt: every
// column's horizontal ray part colx + rowx, coly + rowy the same in every row) sees each column
// as one vertical ray fan: a pixel's x, y and so its range depend on the column and the depth
// only. Where |X| and |Y| cannot decrease as the depth grows (the camera's offset does not
// point against the column's ray: checked per column), rounding is monotone and the range is a
// non-decreasing function of the raw value, so over the pixels of one segment of a column
// (safe_depths, as raw keys) inside their rows' height windows the one with the smallest raw
// value is the nearest. The per-pixel work is then a window compare and a lane-wise minimum
// per column; afterwards a column whose minimum lies below collo (nearer than range_min,
// min_depth or the start of its last segment) is decided pixel by pixel from its segments,
// and only the pixels between segments take the exact kernel. Raw bounds come from bisection
// over the raw values through the same float expressions the fast pass evaluates, so
// membership is the exact kernel's, bit for bit.
// Not ok (the per-pixel fast pass runs): a rolled camera, a float image with min_depth (its
// -inf pixels are too close but in no window), or an integer image whose range band admits
// its largest value (the "no pixel" marker), or a column not level or not monotone (the
// camera's offset points against its ray: a camera behind the robot's origin looking forward,
// or beside it).
template <typename T, typename C>
std::shared_ptr<const SweepTablesT<T, C>> build_sweep(const Homogenizer& h,
                                                      std::shared_ptr<const DepthTablesT<C>> base,
                                                      double scale_d, bool footprint) {
  auto sw = std::make_shared<SweepTablesT<T, C>>();
  SweepTablesT<T, C>& S = *sw;
  S.base = base;
  S.scale = scale_d;
  S.footprint = footprint;
  const DepthTablesT<C>& B = *base;
  const Eigen::Index W = B.W, H = B.H;
  const bool too_close = h.options().min_depth.has_value();
  if (!B.windows || W == 0 || H == 0 || (too_close && !std::is_integral<T>::value)) return sw;
  const Eigen::Matrix4d& E = h.extrinsic();
  const SweepBuild<T, C> b{h,
                           B,
                           static_cast<C>(scale_d),
                           static_cast<C>(E(0, 3)),
                           static_cast<C>(E(1, 3)),
                           squared_threshold(static_cast<C>(h.spec().range_min()), true),
                           squared_threshold(static_cast<C>(h.spec().range_max()), false),
                           too_close ? static_cast<C>(*h.options().min_depth) : C(0),
                           too_close,
                           footprint,
                           membership_pieces(h)};
  S.collo.assign(W, 0);
  S.rlo.assign(W, 0);
  S.tck.assign(W, 0);
  S.colhi.assign(W, -1);
  S.code.assign(W, kDrop);
  S.seg_off.assign(1, 0);
  std::int64_t hicap = -1;
  for (Eigen::Index u = 0; u < W; ++u) {
    if (!sweep_column(b, u, S)) return sw;
    hicap = std::max(hicap, S.colhi[u]);
  }
  if (std::is_integral<T>::value && hicap >= raw_top<T>()) return sw;
  S.cap.resize(W);
  for (Eigen::Index u = 0; u < W; ++u) S.cap[u] = raw_val<T>(std::max<std::int64_t>(S.colhi[u], 0));
  sweep_windows(b, hicap, S);
  S.ok = true;
  return sw;
}

template std::shared_ptr<const SweepTablesT<std::uint16_t, float>> build_sweep(
    const Homogenizer&, std::shared_ptr<const DepthTablesT<float>>, double, bool);
template std::shared_ptr<const SweepTablesT<float, float>> build_sweep(
    const Homogenizer&, std::shared_ptr<const DepthTablesT<float>>, double, bool);
template std::shared_ptr<const SweepTablesT<double, double>> build_sweep(
    const Homogenizer&, std::shared_ptr<const DepthTablesT<double>>, double, bool);

}  // namespace hsr::detail
