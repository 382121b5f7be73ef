#include <algorithm>
#include <cmath>
#include <tuple>

#include "hsr/binner.hpp"
#include "hsr/depth_tables.hpp"

namespace hsr::detail {
namespace {

// Beyond this many beams the footprint's per-column tables (over every aperture boundary) are
// not built: the exact kernel takes the pixels whose footprint crosses a boundary.
constexpr int kMaxFootprintBeams = 4096;
// The angular margin (radians, relative to a point's distance) of the footprint's edge points.
constexpr double kEdgeMargin = 1e-10;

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

// A part of a column in depth, [dl, dh]: every pixel there is safely inside one membership
// (code: a beam or kDrop) and, with the footprint, its sides reach the same other beams
// (reach, per side, sorted; see footprint_segments).
struct DepthSegment {
  double dl, dh;
  std::int32_t code;
  std::vector<int> reach[2];
  bool splat() const { return !reach[0].empty() || !reach[1].empty(); }
  bool operator<(const DepthSegment& o) const {
    return std::tie(dl, dh, code) < std::tie(o.dl, o.dh, o.code);
  }
};

// Whether every pixel of segment `next` (farther in the column) gives no beam a nearer range
// than the nearest pixel of `prev` does: the same centre beam and, per side, no beam that
// prev's side does not reach. Ranges and edge ranges grow with the depth along a column.
bool dominated(const DepthSegment& prev, const DepthSegment& next) {
  return next.code == prev.code &&
         std::includes(prev.reach[0].begin(), prev.reach[0].end(), next.reach[0].begin(),
                       next.reach[0].end()) &&
         std::includes(prev.reach[1].begin(), prev.reach[1].end(), next.reach[1].begin(),
                       next.reach[1].end());
}

// The per-call constants of building a sweep: the fast pass's expressions for a raw value, the
// memberships and the footprint's pieces as wedges.
template <typename T, typename C>
struct SweepBuild {
  const Homogenizer& h;
  const DepthTablesT<C>& B;
  C scale, tx, ty, r2lo, r2hi, md;
  bool too_close, footprint;
  std::vector<std::pair<Wedge, std::int32_t>> pieces;  // membership_pieces
  std::vector<Wedge> fine;                             // footprint_pieces
  Eigen::Vector2d t;                                   // the camera's horizontal offset
  double delta, turn, a;                               // wedge_margin; turn and a as DepthPass
  int n;
  // The image's y axis has no horizontal part (a level camera, exactly): every row of a column
  // has the same horizontal rays in double precision, as the exact kernel computes them.
  bool flat_rows;

  C depth(T x) const { return static_cast<C>(x) * scale; }  // as DepthView defines it
};

// The depths d at which a level camera's column u is safely inside one membership: per piece of
// membership_pieces, the interval [dlo, dhi] of d > 0 where every point P = d a + t of the
// column (a: the rays of rows 0 and H - 1 through the pixel's centre, or through its two
// horizontal edges with the footprint) is at least delta (wedge_margin) inside both edges of
// the piece's wedge (wedge_depths), so that such a pixel's beam needs no angle. Sorted by
// depth; the pieces' interiors are disjoint, so are the intervals.
template <typename T, typename C>
std::vector<DepthSegment> safe_depths(const SweepBuild<T, C>& b, Eigen::Index u, bool footprint) {
  const Eigen::Matrix3d R = b.h.extrinsic().template topLeftCorner<3, 3>();
  const PinholeIntrinsics& K = b.B.K;
  std::vector<Eigen::Vector2d> rays;
  for (double du : footprint ? std::vector<double>{-0.5, 0.5} : std::vector<double>{0.0})
    for (double v : {0.0, double(b.B.H - 1)})
      rays.push_back(
          (R.col(0) * ((u + du - K.cx) / K.fx) + R.col(1) * ((v - K.cy) / K.fy) + R.col(2))
              .head<2>());
  std::vector<DepthSegment> out;
  for (const auto& [w, code] : b.pieces) {
    const DepthInterval d =
        wedge_depths(w, rays.data(), static_cast<int>(rays.size()), b.t, b.delta);
    if (d.lo <= d.hi) out.push_back({d.lo, d.hi, code, {}});
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The circle cut wherever a footprint's beams (splat_pixel, side_beams) or a centre's beam
// change: at the aperture boundaries b + 1/2 -+ a (the bin edges for the whole bin), at 0 (the
// first bin edge, also a turn) and n (past it a segment's start reaches no beam), each piece
// narrower than a quarter turn (the half-plane test). No pieces (the exact kernel takes what
// the plain segments leave): a turn is not a finite number of beams, or a spec of so many
// beams that tables over them per column would cost more than the pixels they save.
std::vector<Wedge> footprint_pieces(const Homogenizer& h) {
  const ScanSpec& s = h.spec();
  const int n = s.n_beams();
  const double turn = kTwoPi / s.angle_increment(), a = std::min(aperture_in_beams(h), 0.5);
  const double wide = 0.5 * kPi / s.angle_increment();
  if (!std::isfinite(turn) || !(wide > 0) || n > kMaxFootprintBeams) return {};
  std::vector<double> cut = {0.0, double(n), turn};
  for (int k = 0; k < n; ++k) {
    if (a < 0.5) {
      cut.push_back(k + 0.5 - a), cut.push_back(k + 0.5 + a);
    } else if (k > 0) {
      cut.push_back(k);
    }
  }
  for (double& c : cut) c = std::min(c, turn);
  std::sort(cut.begin(), cut.end());
  cut.erase(std::unique(cut.begin(), cut.end()), cut.end());
  std::vector<Wedge> out;
  for (std::size_t i = 0; i + 1 < cut.size(); ++i) {
    const double lo = cut[i], hi = cut[i + 1];
    const int m = static_cast<int>(std::ceil((hi - lo) / wide));  // at most 4: hi - lo <= turn
    for (int j = 0; j < m; ++j)
      out.emplace_back(s, lo + (hi - lo) * j / m, j + 1 == m ? hi : lo + (hi - lo) * (j + 1) / m);
  }
  return out;
}

// The parts of a ray's depths safely inside the pieces (wedge_depths with margins delta and
// rel): (dl, dh, piece), sorted by depth. The points d a + t, d > 0, lie on the arc of
// directions from t's to a's (less than half a turn: a line seen from a point off it), so only
// the pieces that meet that arc are tried (all of them when a points nearly back at t).
std::vector<std::tuple<double, double, std::size_t>> ray_pieces(const ScanSpec& spec,
                                                                const std::vector<Wedge>& fine,
                                                                const Eigen::Vector2d& ray,
                                                                const Eigen::Vector2d& t,
                                                                double delta, double rel) {
  const double inc = spec.angle_increment(), turn = kTwoPi / inc, eps = 1e-6 * turn;
  const double fa = spec.offset(std::atan2(ray.y(), ray.x())) / inc;
  double lo = fa, hi = fa;  // the arc's positions, hi - lo < turn / 2 (may pass turn)
  if (t.norm() > 0) {
    const double ft = spec.offset(std::atan2(t.y(), t.x())) / inc;
    double span = std::remainder(fa - ft, turn);  // from t's position to a's, signed
    if (!(std::abs(span) < 0.5 * turn - eps)) lo = 0.0, hi = 2.0 * turn, span = 0.0;
    lo = std::min(lo, fa - span), hi = std::max(hi, fa - span);
  }
  lo -= eps, hi += eps;
  std::vector<std::tuple<double, double, std::size_t>> out;
  for (std::size_t i = 0; i < fine.size(); ++i) {
    const Wedge& w = fine[i];
    // the arc against the piece, and against it a turn up or down
    bool meets = false;
    for (double shift : {-turn, 0.0, turn}) meets |= w.lo + shift <= hi && w.hi + shift >= lo;
    if (!meets) continue;
    const DepthInterval d = wedge_depths(w, &ray, 1, t, delta, rel);
    if (d.lo <= d.hi) out.emplace_back(d.lo, d.hi, i);
  }
  std::sort(out.begin(), out.end());
  return out;
}

// Whether "more than half a turn" (side_beams) can come out either way for a centre in piece
// c and an edge in piece e (different pieces, so one lies after the other).
bool half_turn_tie(const Wedge& c, const Wedge& e, double turn) {
  const double near = std::max(e.lo - c.hi, c.lo - e.hi), far = std::max(e.hi - c.lo, c.hi - e.lo);
  const double half = 0.5 * turn, tol = 1e-9 * turn;
  return !(far < half - tol || near > half + tol);
}

// The segments of a level camera's column u with the footprint. Where each of the three rays
// (the pixel's centre and its edges u -+ 1/2) lies safely inside one piece of footprint_pieces,
// every pixel's centre beam and the beams each side reaches (side_beams) are those of the
// pieces, the same for every pixel there. A segment whose sides reach no beam but the centre's
// is plain (its pixels go to code, as without the footprint); one that reaches others is a
// splat segment: its pixels' ranges and edge ranges grow with the depth (the offset points
// with the rays: checked), so its nearest pixel's splat (the exact one) holds every beam's
// minimum. Below dfloor, where the offset dominates the edge points, the ordering of double
// roundings is not argued and the exact kernel takes the pixels. False (safe_depths instead):
// a float64 image (neighbouring depths a double ulp apart), a camera whose rows differ in
// double precision, an offset against an edge ray, or no pieces.
template <typename T, typename C>
bool footprint_segments(const SweepBuild<T, C>& b, Eigen::Index u, std::vector<DepthSegment>& out) {
  if (!std::is_same<C, float>::value || !b.flat_rows || b.fine.empty()) return false;
  const Eigen::Matrix3d R = b.h.extrinsic().template topLeftCorner<3, 3>();
  const PinholeIntrinsics& K = b.B.K;
  const Eigen::Vector2d rays[3] = {(R.col(0) * ((u - K.cx) / K.fx) + R.col(2)).head<2>(),
                                   b.B.edge.col(u).template head<2>(),
                                   b.B.edge.col(u + 1).template head<2>()};
  for (int i = 1; i < 3; ++i)
    for (int k = 0; k < 2; ++k)
      if (!((rays[i][k] >= 0 && b.t[k] >= 0) || (rays[i][k] <= 0 && b.t[k] <= 0))) return false;
  const double dfloor = 1e-3 * b.t.norm() / std::min(rays[1].norm(), rays[2].norm());
  if (!std::isfinite(dfloor)) return false;
  std::vector<std::tuple<double, double, std::size_t>> parts[3];
  // The centre's point is computed in float (as the fast pass's): the margin of the plain
  // segments. The edges' are computed in double from the same rays: a relative margin of
  // kEdgeMargin, far above the double rounding of their points and positions (~1e-15).
  parts[0] = ray_pieces(b.h.spec(), b.fine, rays[0], b.t, b.delta, 0.0);
  for (int i = 1; i < 3; ++i)
    parts[i] = ray_pieces(b.h.spec(), b.fine, rays[i], b.t, 0.0, kEdgeMargin);
  std::size_t at[3] = {0, 0, 0};
  while (at[0] < parts[0].size() && at[1] < parts[1].size() && at[2] < parts[2].size()) {
    double dl = dfloor, dh = std::numeric_limits<double>::infinity();
    int first = 0;  // the part that ends first: the next to advance
    for (int i = 0; i < 3; ++i) {
      dl = std::max(dl, std::get<0>(parts[i][at[i]]));
      if (std::get<1>(parts[i][at[i]]) < dh) dh = std::get<1>(parts[i][at[i]]), first = i;
    }
    if (dl <= dh) {
      const Wedge& c = b.fine[std::get<2>(parts[0][at[0]])];
      const double fc = 0.5 * (c.lo + c.hi);
      double lo, hi;
      std::int32_t code;
      membership_interval(b.h, fc, lo, hi, code);
      DepthSegment g{dl, dh, code, {}};
      bool tie = false;
      for (int side = 0; side < 2; ++side) {
        const Wedge& e = b.fine[std::get<2>(parts[side + 1][at[side + 1]])];
        tie |= &e != &c && half_turn_tie(c, e, b.turn);
        BeamRange r[2];
        const int m = side_beams(fc, 0.5 * (e.lo + e.hi), b.turn, b.a, b.n, r);
        for (int i = 0; i < m; ++i)
          for (int k = r[i].lo; k <= r[i].hi; ++k)
            if (k != code) g.reach[side].push_back(k);
        std::sort(g.reach[side].begin(), g.reach[side].end());
      }
      if (!tie) out.push_back(std::move(g));
    }
    ++at[first];
  }
  return true;
}

// Column u's part of the sweep tables (rlo, tck, colhi, its segments, collo and tail); false if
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
  std::vector<DepthSegment> segments;
  if (!b.footprint || !footprint_segments(b, u, segments))
    segments = safe_depths(b, u, b.footprint);
  const DepthSegment* prev = nullptr;
  for (const DepthSegment& g : segments) {
    const std::int64_t a = first_key<T>([&](T x) { return double(b.depth(x)) >= g.dl; });
    const std::int64_t e = first_key<T>([&](T x) { return double(b.depth(x)) > g.dh; }) - 1;
    if (a > e) continue;
    // Joined: right after the previous segment and dominated by it, so that the nearest pixel
    // of the two holds the minimum of every beam their pixels reach.
    const bool joined =
        S.seg_klo.size() > S.seg_off[u] && a == S.seg_khi.back() + 1 && dominated(*prev, g);
    S.seg_klo.push_back(a), S.seg_khi.push_back(e), S.seg_code.push_back(g.code);
    S.seg_splat.push_back(g.splat());
    S.seg_joined.push_back(joined);
    prev = &g;
  }
  S.seg_off.push_back(S.seg_klo.size());
  S.collo[u] = S.colhi[u] + 1;  // no last segment: every pixel in the band is decided alone
  const std::size_t first = S.seg_off[u], end = S.seg_off[u + 1];
  if (end > first && S.seg_khi[end - 1] >= S.colhi[u]) {
    std::size_t i = end - 1;  // the tail: the last segment's group
    while (S.seg_joined[i]) --i;
    S.collo[u] = std::max({S.rlo[u], S.tck[u], S.seg_klo[i]});
    S.tail[u] = static_cast<std::ptrdiff_t>(i);
    S.code[u] = (i + 1 == end && !S.seg_splat[i]) ? S.seg_code[i] : kSplat;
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
// (safe_depths, as raw keys; with the footprint, footprint_segments) inside their rows' height
// windows the one with the smallest raw value is the nearest, and with the footprint its splat
// holds the segment's minimum of every beam. The per-pixel work is then a window compare and a
// lane-wise minimum per column; afterwards a column whose minimum lies below collo (nearer
// than range_min, min_depth or the start of its tail) is decided from its segments, and only
// the pixels between segments take the exact kernel. Raw bounds come from bisection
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
  const Eigen::Matrix3d R = E.topLeftCorner<3, 3>();
  SweepBuild<T, C> b{h,
                     B,
                     static_cast<C>(scale_d),
                     static_cast<C>(E(0, 3)),
                     static_cast<C>(E(1, 3)),
                     squared_threshold(static_cast<C>(h.spec().range_min()), true),
                     squared_threshold(static_cast<C>(h.spec().range_max()), false),
                     too_close ? static_cast<C>(*h.options().min_depth) : C(0),
                     too_close,
                     footprint,
                     {},
                     footprint ? footprint_pieces(h) : std::vector<Wedge>{},
                     E.topRightCorner<2, 1>(),
                     wedge_margin(h),
                     kTwoPi / h.spec().angle_increment(),
                     std::min(aperture_in_beams(h), 0.5),
                     h.spec().n_beams(),
                     R(0, 1) == 0.0 && R(1, 1) == 0.0};
  for (const auto& [lo, hi, code] : membership_pieces(h))
    b.pieces.emplace_back(Wedge(h.spec(), lo, hi), code);
  S.collo.assign(W, 0);
  S.rlo.assign(W, 0);
  S.tck.assign(W, 0);
  S.colhi.assign(W, -1);
  S.tail.assign(W, -1);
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
