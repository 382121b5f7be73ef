#include "hsr/depth_tables.hpp"

#include <algorithm>
#include <cmath>

#include "hsr/binner.hpp"

namespace hsr::detail {

double wedge_margin(const Homogenizer& h) {
  const Eigen::Vector2d t = h.extrinsic().topRightCorner<2, 1>();
  return 1e-5 * (h.spec().range_max() + 2.0 * t.norm());
}

Wedge::Wedge(const ScanSpec& spec, double from, double to) : lo(from), hi(to) {
  const double inc = spec.angle_increment(), first = spec.angle_min() - 0.5 * inc;
  const double th1 = first + lo * inc, th2 = first + hi * inc;
  n1 = Eigen::Vector2d(-std::sin(th1), std::cos(th1));
  n2 = Eigen::Vector2d(std::sin(th2), -std::cos(th2));
}

DepthInterval wedge_depths(const Wedge& w, const Eigen::Vector2d* rays, int n_rays,
                           const Eigen::Vector2d& t, double delta, double rel) {
  DepthInterval out{0.0, std::numeric_limits<double>::infinity(),
                    std::numeric_limits<double>::infinity()};
  for (const Eigen::Vector2d* nrm : {&w.n1, &w.n2}) {
    double m = std::numeric_limits<double>::infinity();
    for (int i = 0; i < n_rays; ++i) m = std::min(m, nrm->dot(rays[i]) - rel * rays[i].norm());
    const double c = nrm->dot(t) - rel * t.norm();
    if (m > 0)
      out.lo = std::max(out.lo, (delta - c) / m);
    else if (m < 0)
      out.hi = std::min(out.hi, (c - delta) / -m);
    else if (!(c >= delta))  // also NaN
      out.hi = -1.0;
    out.slope = (m < out.slope || m != m) ? m : out.slope;  // NaN sticks
  }
  return out;
}

void membership_interval(const Homogenizer& h, double f, double& lo, double& hi,
                         std::int32_t& code) {
  const ScanSpec& s = h.spec();
  const int n = s.n_beams();
  const double turn = kTwoPi / s.angle_increment();
  const double k = std::floor(f);
  const double a = aperture_in_beams(h);
  if (k >= n && !s.full_circle()) {
    lo = n, hi = turn, code = kDrop;
    return;
  }
  const double kb = std::min<double>(k, n - 1);
  lo = kb;
  hi = (kb == n - 1 && s.full_circle()) ? turn : kb + 1;
  code = static_cast<std::int32_t>(kb);
  if (a < 0.5) {
    const double c = kb + 0.5;
    if (f < c - a) {
      hi = c - a, code = kDrop;
    } else if (f > c + a) {
      lo = c + a, code = kDrop;
    } else {
      lo = c - a, hi = c + a;
    }
  }
}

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

namespace {

// The interval [dlo, dhi] of finite depths d > 0 with height_ok (see DepthTablesT::windows):
// Z is monotone in d, so each band edge is one crossing, found by bisection over the bit
// patterns of the positive finite floats (ordered as the values are).
template <typename C>
std::pair<C, C> height_window(C cz, C rz, C tz, C zlo, C zhi) {
  using Bits = std::conditional_t<std::is_same<C, float>::value, std::uint32_t, std::uint64_t>;
  constexpr C kInfC = std::numeric_limits<C>::infinity();
  auto val = [](Bits b) {
    C x;
    std::memcpy(&x, &b, sizeof x);
    return x;
  };
  Bits lo_b, hi_b;
  {
    const C one = std::numeric_limits<C>::denorm_min(), top = std::numeric_limits<C>::max();
    std::memcpy(&lo_b, &one, sizeof one);
    std::memcpy(&hi_b, &top, sizeof top);
  }
  // The first bit pattern in [a, b] where the monotone (false..true) pred holds; b + 1: none.
  auto first_true = [&](Bits a, Bits b, auto pred) {
    Bits l = a, r = b + 1;
    while (l < r) {
      const Bits m = l + (r - l) / 2;
      if (pred(val(m)))
        r = m;
      else
        l = m + 1;
    }
    return l;
  };
  const C k = cz + rz;
  auto above_lo = [&](C d) {
    const C Zv = d * k + tz;
    return Zv >= zlo;
  };
  auto below_hi = [&](C d) {
    const C Zv = d * k + tz;
    return (Zv <= zhi) & (std::abs(Zv) <= std::numeric_limits<C>::max());
  };
  Bits a, b;        // the window as bit patterns, [a, b - 1]
  if (k >= C(0)) {  // Z non-decreasing in d (k = 0: constant)
    a = first_true(lo_b, hi_b, above_lo);
    b = first_true(lo_b, hi_b, [&](C d) { return !below_hi(d); });
  } else {
    a = first_true(lo_b, hi_b, below_hi);
    b = first_true(lo_b, hi_b, [&](C d) { return !above_lo(d); });
  }
  if (a >= b) return {kInfC, C(0)};
  return {val(a), val(b - 1)};
}

// The robot-frame horizontal direction of the ray through image point (u, v).
Eigen::Vector2d ray_xy(const Eigen::Matrix3d& R, const PinholeIntrinsics& K, double u, double v) {
  return (R.col(0) * ((u - K.cx) / K.fx) + R.col(1) * ((v - K.cy) / K.fy) + R.col(2)).head<2>();
}

// The ray parts: per column (u - cx)/fx times the image x axis plus the optical axis, per row
// (v - cy)/fy times the image y axis, in the robot frame; and the column-edge rays u - 1/2.
template <typename C>
void ray_parts(const Eigen::Matrix3d& R, DepthTablesT<C>& T) {
  const Eigen::Index W = T.W, H = T.H;
  const PinholeIntrinsics& K = T.K;
  T.colx.resize(W), T.coly.resize(W), T.colz.resize(W);
  T.rowx.resize(H), T.rowy.resize(H), T.rowz.resize(H);
  T.edge.resize(3, W + 1);
  for (Eigen::Index u = 0; u <= W; ++u)
    T.edge.col(u) = R.col(0) * ((u - 0.5 - K.cx) / K.fx) + R.col(2);
  for (Eigen::Index u = 0; u < W; ++u) {
    const Eigen::Vector3d c = R.col(0) * ((u - K.cx) / K.fx) + R.col(2);
    T.colx[u] = static_cast<C>(c.x()), T.coly[u] = static_cast<C>(c.y());
    T.colz[u] = static_cast<C>(c.z());
  }
  for (Eigen::Index v = 0; v < H; ++v) {
    const Eigen::Vector3d rp = R.col(1) * ((v - K.cy) / K.fy);
    T.rowx[v] = static_cast<C>(rp.x()), T.rowy[v] = static_cast<C>(rp.y());
    T.rowz[v] = static_cast<C>(rp.z());
  }
}

// The rows' height windows (DepthTablesT::windows), for a camera without roll.
template <typename C>
void height_windows(const Homogenizer& h, DepthTablesT<C>& T) {
  T.windows =
      T.W > 0 && std::all_of(T.colz.begin(), T.colz.end(), [&](C z) { return z == T.colz[0]; });
  if (!T.windows) return;
  const C tz = static_cast<C>(h.extrinsic()(2, 3)), zlo = static_cast<C>(h.min_height()),
          zhi = static_cast<C>(h.max_height());
  T.dlo.resize(T.H), T.dhi.resize(T.H);
  for (Eigen::Index v = 0; v < T.H; ++v) {
    const auto w = height_window<C>(T.colz[0], T.rowz[v], tz, zlo, zhi);
    T.dlo[v] = w.first, T.dhi[v] = w.second;
  }
}

// Per column, the membership its directions reach and dsafe (see DepthTablesT), or kExact
// ("complex"); then the fast columns whose dsafe a valid pixel can undercut ("risky"): a valid
// pixel has r >= range_min, so d |a| + |t| >= range_min, d >= dmin below.
template <typename C>
void column_memberships(const Homogenizer& h, const Eigen::Matrix3d& R, DepthTablesT<C>& T) {
  const Eigen::Index W = T.W, H = T.H;
  const PinholeIntrinsics& K = T.K;
  const ScanSpec& spec = h.spec();
  const double inc = spec.angle_increment(), delta = wedge_margin(h);
  const double tn = h.extrinsic().topRightCorner<2, 1>().norm();
  T.dsafe.assign(W, -std::numeric_limits<C>::infinity());
  T.beam.assign(W, kExact);
  for (Eigen::Index u = 0; u < W; ++u) {
    const Eigen::Vector2d mid = ray_xy(R, K, double(u), 0.5 * (H - 1));
    if (H == 0 || !mid.allFinite() || mid.norm() < 1e-12) continue;
    const double f = spec.offset(std::atan2(mid.y(), mid.x())) / inc;
    double lo, hi;
    std::int32_t code;
    membership_interval(h, f, lo, hi, code);
    if (!((hi - lo) * inc < kPi - 1e-6)) continue;  // the half-plane test needs a wedge < pi
    const Eigen::Vector2d corners[4] = {ray_xy(R, K, u - 0.5, 0.0), ray_xy(R, K, u - 0.5, H - 1.0),
                                        ray_xy(R, K, u + 0.5, 0.0), ray_xy(R, K, u + 0.5, H - 1.0)};
    const DepthInterval safe =
        wedge_depths(Wedge(spec, lo, hi), corners, 4, h.extrinsic().topRightCorner<2, 1>(), delta);
    if (!(safe.slope > 1e-12) || !(safe.lo < 1e30)) continue;  // also NaN
    C dc = static_cast<C>(safe.lo);
    if (static_cast<double>(dc) < safe.lo)
      dc = std::nextafter(dc, std::numeric_limits<C>::infinity());
    T.dsafe[u] = dc;
    T.beam[u] = code;
  }
  for (Eigen::Index u = 0; u < W; ++u) {
    if (T.beam[u] == kExact) {
      T.complex_cols.push_back(u);
      continue;
    }
    double amax = 0.0;
    for (double du : {-0.5, 0.5})
      for (double v : {0.0, double(H - 1)}) amax = std::max(amax, ray_xy(R, K, u + du, v).norm());
    const double dmin = (spec.range_min() - tn) / amax;
    if (!(static_cast<double>(T.dsafe[u]) <= dmin)) T.risky_cols.push_back(u);
  }
}

// mark_unseen's view: the azimuths of the rays through the image border (pixel edges),
// relative to the central ray's, ignoring the camera's offset from the robot's origin.
template <typename C>
void view_unseen(const Homogenizer& h, const Eigen::Matrix3d& R, DepthTablesT<C>& T) {
  const Eigen::Index W = T.W, H = T.H;
  const ScanSpec& spec = h.spec();
  const Eigen::Vector2d c = ray_xy(R, T.K, 0.5 * (W - 1), 0.5 * (H - 1));
  double lo = 0.0, hi = 0.0;
  bool ok = W > 0 && H > 0 && c.norm() > 1e-12;
  const double c_az = std::atan2(c.y(), c.x());
  auto take = [&](double u, double v) {
    const Eigen::Vector2d a = ray_xy(R, T.K, u, v);
    if (!(a.norm() > 1e-12)) ok = false;  // a border ray straight up or down: all around
    const double d = std::remainder(std::atan2(a.y(), a.x()) - c_az, kTwoPi);
    lo = std::min(lo, d), hi = std::max(hi, d);
  };
  for (Eigen::Index u = 0; ok && u <= W; ++u) {
    take(u - 0.5, -0.5);
    take(u - 0.5, H - 0.5);
  }
  for (Eigen::Index v = 0; ok && v <= H; ++v) {
    take(-0.5, v - 0.5);
    take(W - 0.5, v - 0.5);
  }
  if (ok) {
    const double inc = spec.angle_increment(), off = spec.offset(c_az) / inc;
    T.unseen = unseen_beams(h, off + lo / inc, off + hi / inc);
  } else {
    T.unseen.assign(spec.n_beams(), W == 0 || H == 0);
  }
}

}  // namespace

template <typename C>
std::shared_ptr<const DepthTablesT<C>> build_tables(const Homogenizer& h, Eigen::Index W,
                                                    Eigen::Index H, const PinholeIntrinsics& K) {
  auto tab = std::make_shared<DepthTablesT<C>>();
  tab->W = W, tab->H = H, tab->K = K;
  const Eigen::Matrix3d R = h.extrinsic().topLeftCorner<3, 3>();
  ray_parts(R, *tab);
  height_windows(h, *tab);
  column_memberships(h, R, *tab);
  if (h.options().mark_unseen) view_unseen(h, R, *tab);
  return tab;
}

template std::shared_ptr<const DepthTablesT<float>> build_tables<float>(const Homogenizer&,
                                                                        Eigen::Index, Eigen::Index,
                                                                        const PinholeIntrinsics&);
template std::shared_ptr<const DepthTablesT<double>> build_tables<double>(const Homogenizer&,
                                                                          Eigen::Index,
                                                                          Eigen::Index,
                                                                          const PinholeIntrinsics&);

}  // namespace hsr::detail
