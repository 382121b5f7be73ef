#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <random>
#include <thread>
#include <vector>

#include "check.hpp"
#include "hsr/depth_tables.hpp"
#include "hsr/homogenize.hpp"
#include "hsr/thread_pool.hpp"

using hsr::Homogenizer;
using hsr::kPi;
using hsr::PointsView;
using hsr::ScanSpec;

namespace {
const float kInf = std::numeric_limits<float>::infinity();
const double kNan = std::numeric_limits<double>::quiet_NaN();

template <typename T>
std::vector<float> run(const Homogenizer& h, const std::vector<T>& xyz) {
  PointsView<T> v;
  v.data = xyz.data();
  v.rows = 1;
  v.cols = static_cast<Eigen::Index>(xyz.size() / 3);
  std::vector<float> out(h.spec().n_beams());
  h.homogenize(v, out.data());
  return out;
}

std::vector<double> polar(double angle, double r, double z = 0.0) {
  return {r * std::cos(angle), r * std::sin(angle), z};
}

// The beam of direction phi from the spec's angle_min, angle_increment and n_beams alone
// (scan_spec.hpp): beam i covers [angle_min + (i - 1/2) inc, angle_min + (i + 1/2) inc),
// directions taken modulo 2 pi; a direction past the last beam's upper edge is in beam n - 1
// when the beams tile the circle (n inc = 2 pi up to rounding), else in no beam (-1). Closed
// form, independent of ScanSpec::beam_index. *near_edge is set when phi lies within kEdgeTol
// rad of an edge or of the wrap: there the rounding of this arithmetic and the library's may
// differ, so callers keep their points farther away (or check that none is that close).
constexpr double kEdgeTol = 1e-12;
int closed_form_beam(const ScanSpec& s, double phi, bool* near_edge = nullptr) {
  const double two_pi = 2.0 * kPi, inc = s.angle_increment();
  const int n = s.n_beams();
  const double lower = s.angle_min() - inc / 2;  // the first beam's lower edge
  // Shift by whole turns, only when phi lies below the lower edge (k = 0 keeps the difference
  // exact), so that fmod's argument is >= 0: t in [0, 2 pi).
  const double k = std::max(0.0, std::ceil((lower - phi) / two_pi));
  double t = std::fmod(phi - lower + two_pi * k, two_pi);
  if (t < 0.0) t += two_pi;  // phi a rounding below a whole turn under the edge
  const double j = std::round(t / inc);
  const double d_edge = std::abs(t - j * inc), d_wrap = std::min(t, two_pi - t);
  if (near_edge != nullptr) *near_edge = std::min(d_edge, d_wrap) < kEdgeTol;
  const double b = std::floor(t / inc);
  if (b < n) return static_cast<int>(b);
  const bool full = n * inc >= two_pi * (1.0 - 1e-9);
  return full ? n - 1 : -1;
}

// Reference for an identity extrinsic, per point, in the input's precision T as documented
// (homogenize.hpp): a point with a non-finite coordinate is dropped (the transform mixes all
// three); min_height <= z <= max_height and range_min <= r <= range_max with r = sqrt(x^2 +
// y^2) computed in T against the bounds cast to T; the beam of atan2(y, x) in double, closed
// form. Counts into *near_edge the kept points within kEdgeTol of an edge.
template <typename T>
std::vector<float> reference(const ScanSpec& s, const std::vector<T>& xyz, double zmin, double zmax,
                             int* near_edge = nullptr) {
  std::vector<float> out(s.n_beams(), kInf);
  const T zlo = static_cast<T>(zmin), zhi = static_cast<T>(zmax);
  const T rlo = static_cast<T>(s.range_min()), rhi = static_cast<T>(s.range_max());
  int near = 0;
  for (size_t i = 0; i + 2 < xyz.size(); i += 3) {
    const T x = xyz[i], y = xyz[i + 1], z = xyz[i + 2];
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) continue;
    if (z < zlo || z > zhi) continue;
    const T r = std::sqrt(x * x + y * y);
    if (r < rlo || r > rhi) continue;
    bool edge = false;
    const int b =
        closed_form_beam(s, std::atan2(static_cast<double>(y), static_cast<double>(x)), &edge);
    near += edge;
    if (b >= 0) out[b] = std::min(out[b], static_cast<float>(r));
  }
  if (near_edge != nullptr) *near_edge += near;
  return out;
}
}  // namespace

TEST_CASE(points_land_in_their_beams) {
  const ScanSpec s = ScanSpec::laser(24);
  const Homogenizer h(s);
  std::vector<double> pts;
  for (int i = 0; i < 24; ++i) {
    const auto p = polar(i * 2 * kPi / 24, 1.0 + 0.05 * i);
    pts.insert(pts.end(), p.begin(), p.end());
    const auto q = polar(i * 2 * kPi / 24 + 0.1, 3.0);  // farther, same beam: loses
    pts.insert(pts.end(), q.begin(), q.end());
  }
  const auto out = run(h, pts);
  for (int i = 0; i < 24; ++i) CHECK_NEAR(out[i], 1.0 + 0.05 * i, 1e-6);
}

TEST_CASE(plus_minus_pi_and_empty) {
  const Homogenizer h(ScanSpec::laser(24));
  const auto out = run(h, std::vector<double>{-1.0, 0.0, 0.0, -2.0, -0.0, 0.0});
  CHECK_NEAR(out[12], 1.0, 1e-7);
  for (int i = 0; i < 24; ++i)
    if (i != 12) CHECK(out[i] == kInf);
  const auto empty = run(h, std::vector<double>{});
  for (float v : empty) CHECK(v == kInf);
  const auto origin = run(h, std::vector<double>{0.0, 0.0, 0.0});  // r = 0 < range_min
  for (float v : origin) CHECK(v == kInf);
}

TEST_CASE(non_finite_dropped) {
  const Homogenizer h(ScanSpec::laser(24));
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> pts = {kNan, 0, 0,   1, kNan, 0,    1,    0,    kNan, inf,   0,     0,
                             1,    0, inf, 1, 0,    -inf, -inf, -inf, -inf, 1e300, 1e300, 0};
  const auto out = run(h, pts);
  for (float v : out) CHECK(v == kInf);
  const std::vector<float> pf = {std::nanf(""), 0, 0, 1, 0, kInf, 1e30f, 0, 0, 1.5f, 0, 0};
  const auto of = run(h, pf);
  CHECK_NEAR(of[0], 1.5, 1e-7);
}

TEST_CASE(height_and_range_filters_inclusive) {
  const ScanSpec s(-0.5, 0.5, 0.25, 0.2, 2.0);
  const Homogenizer h(s, Eigen::Matrix4d::Identity(), 0.1, 0.3);
  // Doubles so that the boundaries are exact.
  std::vector<double> pts = {
      1.0,  0, 0.1,   // on min_height: kept, beam 2
      0.5,  0, 0.05,  // below: dropped
      0.4,  0, 0.31,  // above: dropped
      0.2,  0, 0.2,   // exactly range_min: kept
      0.19, 0, 0.2,   // below range_min
  };
  auto out = run(h, pts);
  CHECK_NEAR(out[2], 0.2, 1e-7);
  pts = {2.0, 0, 0.3, 2.0001, 0, 0.2};  // range_max kept, beyond dropped
  out = run(h, pts);
  CHECK_NEAR(out[2], 2.0, 1e-7);
  pts = {2.0001, 0, 0.2};
  out = run(h, pts);
  CHECK(out[2] == kInf);
}

TEST_CASE(bin_edges_exact) {
  // Directions within 1e-9 rad of every edge of a 90-degree spec: the fast angle cannot tell
  // them apart, the exact fallback must.
  const ScanSpec s = ScanSpec::from_fov(90, 0.0, 10.0);
  const Homogenizer h(s);
  std::vector<double> pts;
  const double inc = s.angle_increment();
  for (int e = 0; e <= s.n_beams(); ++e) {
    const double edge = s.angle_min() + (e - 0.5) * inc;
    for (double d : {-1e-9, 1e-9, -3e-6, 3e-6, -2e-5, 2e-5}) {
      const auto p = polar(edge + d, 1.0 + e * 0.01 + (d > 0 ? 0.5 : 0.0));
      pts.insert(pts.end(), p.begin(), p.end());
    }
  }
  const auto got = run(h, pts);
  int near = 0;
  const auto want = reference(s, pts, -1e9, 1e9, &near);
  CHECK(near == 0);  // 1e-9 rad from an edge is far from the reference's own rounding
  for (int i = 0; i < s.n_beams(); ++i) CHECK(got[i] == want[i]);
  // Below the first edge and above the last one nothing lands.
  const auto out_lo = run(h, polar(s.angle_min() - inc / 2 - 1e-9, 1.0));
  const auto out_hi = run(h, polar(s.angle_max() + inc / 2 + 1e-9, 1.0));
  for (int i = 0; i < s.n_beams(); ++i) CHECK(out_lo[i] == kInf && out_hi[i] == kInf);
  const auto in_hi = run(h, polar(s.angle_max() + inc / 2 - 1e-9, 1.0));
  CHECK_NEAR(in_hi[s.n_beams() - 1], 1.0, 1e-7);
}

// Every bin edge, the wrap of a full circle and the ends of a partial one, against the
// spec's layout alone: a direction 1e-9 or 1e-6 rad above edge e (at angle_min + (e - 1/2)
// inc) is in beam e, below it in beam e - 1; above the last edge and below the first one a
// full circle wraps (beam 0, beam n - 1), a partial one drops. Double and float points.
TEST_CASE(edges_and_wrap_match_the_layout) {
  const double two_pi = 2 * kPi;
  for (const ScanSpec& s :
       {ScanSpec::laser(8), ScanSpec::laser(7), ScanSpec::laser(360), ScanSpec::from_fov(360),
        ScanSpec::from_fov(90), ScanSpec(3.0, 4.0, 0.2, 0.0, 10.0),
        ScanSpec(-kPi, kPi - two_pi / 10, two_pi / 10)}) {
    const Homogenizer h(s);
    const int n = s.n_beams();
    const bool full = n * s.angle_increment() >= two_pi * (1.0 - 1e-9);
    CHECK(full == s.full_circle());
    for (int e = 0; e <= n; ++e) {
      const double edge = s.angle_min() + (e - 0.5) * s.angle_increment();
      for (double d : {-1e-6, -1e-9, 1e-9, 1e-6}) {
        const int want =
            d > 0 ? (e < n ? e : (full ? 0 : -1)) : (e > 0 ? e - 1 : (full ? n - 1 : -1));
        const std::vector<double> p = polar(edge + d, 1.0);
        const std::vector<float> pf(p.begin(), p.end());
        bool near = false;
        CHECK(closed_form_beam(s, std::atan2(p[1], p[0]), &near) == want && !near);
        // A float point's direction is the double one to 6e-8 rad: 1e-6 from the edge it
        // keeps its side; 1e-9 from it, its own direction decides.
        bool near_f = false;
        const int want_f =
            std::abs(d) >= 1e-6
                ? want
                : closed_form_beam(s, std::atan2(double(pf[1]), double(pf[0])), &near_f);
        CHECK(!near_f);
        for (const auto& [out, w] : {std::pair{run(h, p), want}, std::pair{run(h, pf), want_f}}) {
          int got = -1, finite = 0;
          for (int i = 0; i < n; ++i)
            if (std::isfinite(out[i])) got = i, ++finite;
          CHECK(got == w && finite == (w >= 0));
        }
      }
    }
  }
  // Directions exactly on an edge (atan2 returns the edge itself; the edges are dyadic, so the
  // arithmetic is exact): the beams are half-open, [lower, upper), so the upper beam has them.
  const ScanSpec s(0.5, 1.25, 0.25, 0.0, 10.0);
  CHECK(s.n_beams() == 4);
  const Homogenizer h(s);
  for (int e = 0; e <= 4; ++e) {
    const double edge = 0.375 + 0.25 * e;
    double x = std::cos(edge), y = std::sin(edge);
    for (int i = 0; i < 64 && std::atan2(y, x) != edge; ++i)
      y = std::nextafter(y, std::atan2(y, x) < edge ? 2.0 : -2.0);
    CHECK(std::atan2(y, x) == edge);
    const int want = e < 4 ? e : -1;
    CHECK(closed_form_beam(s, std::atan2(y, x)) == want);
    const auto out = run(h, std::vector<double>{x, y, 0.0});
    for (int i = 0; i < 4; ++i) CHECK(std::isfinite(out[i]) == (i == want));
  }
}

TEST_CASE(first_edge_at_any_start_angle) {
  // The first beam's lower edge is also where the angle offset wraps: a point just inside it
  // must not be taken for one just below 2*pi. Sweep start angles around the circle.
  for (int i = 0; i < 720; ++i) {
    const double amin = -kPi + i * (2 * kPi / 720) + 0.001;
    const ScanSpec s(amin, amin + 0.5, 0.1, 0.0, 10.0);
    const Homogenizer h(s);
    const double edge = amin - 0.05;
    for (double d : {1e-9, 1e-7, 5e-7, 3e-6}) {
      const auto in_d = run(h, polar(edge + d, 2.0));
      const auto out_d = run(h, polar(edge - d, 2.0));
      std::vector<float> in_f(3), out_f(3);
      for (int k = 0; k < 3; ++k) {
        in_f[k] = static_cast<float>(polar(edge + d, 2.0)[k]);
        out_f[k] = static_cast<float>(polar(edge - d, 2.0)[k]);
      }
      int near = 0;
      const auto want_in = reference(s, polar(edge + d, 2.0), -1e9, 1e9, &near);
      const auto want_out = reference(s, polar(edge - d, 2.0), -1e9, 1e9, &near);
      CHECK(in_d == want_in);
      CHECK(out_d == want_out);
      // float input: the float reference (range in float, beam of the float point in double).
      CHECK(run(h, in_f) == reference(s, in_f, -1e9, 1e9, &near));
      CHECK(run(h, out_f) == reference(s, out_f, -1e9, 1e9, &near));
      CHECK(near == 0);
      if (d >= 1e-7) CHECK(in_d[0] == 2.0f);
    }
  }
}

TEST_CASE(random_clouds_match_reference) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-4.0, 4.0);
  for (const ScanSpec& s : {ScanSpec::laser(24), ScanSpec::laser(360), ScanSpec::from_fov(90),
                            ScanSpec::from_fov(180), ScanSpec(3.0, 3.0 + 5 * 0.2, 0.2)}) {
    std::vector<double> pts(3 * 20000);
    for (auto& v : pts) v = U(rng);
    for (size_t i = 0; i < pts.size(); i += 97) pts[i] = kNan;
    const Homogenizer h(s, Eigen::Matrix4d::Identity(), -1.0, 2.0);
    const auto got = run(h, pts);
    int near = 0;
    const auto want = reference(s, pts, -1.0, 2.0, &near);
    CHECK(near == 0);
    for (int i = 0; i < s.n_beams(); ++i) CHECK(got[i] == want[i]);
  }
}

// float32 clouds through the vector loops (chunks of 256 points, in the AVX2 build and, as
// test_homogenize_baseline, in the baseline one): sizes that leave remainders of a chunk and
// of 8 lanes, points scattered round the circle and points sorted by azimuth over a narrow
// sector, inside the height and range bands (long runs in one beam: the eight-wide min tree
// and the span scatter), NaNs, and scattered points beyond both range bounds and both
// heights; equal to the float reference exactly.
TEST_CASE(random_float_clouds_match_reference) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> U(-4.0f, 4.0f), Z(-1.5f, 2.5f), Zin(-0.9f, 1.9f);
  std::uniform_real_distribution<double> A(-kPi, kPi), W(0.2, 0.8), R(0.15, 3.4);
  int compared = 0;
  for (const ScanSpec& s : {ScanSpec::laser(24), ScanSpec::laser(360), ScanSpec::from_fov(90),
                            ScanSpec::from_fov(360), ScanSpec(3.0, 3.0 + 5 * 0.2, 0.2)}) {
    const Homogenizer h(s, Eigen::Matrix4d::Identity(), -1.0, 2.0);
    for (int n : {9, 203, 613, 5003}) {
      for (bool sorted : {false, true}) {
        const double a0 = A(rng), w = W(rng);
        std::vector<double> az(n);
        for (double& a : az) a = a0 + w * (A(rng) + kPi) / (2 * kPi);
        std::sort(az.begin(), az.end());
        std::vector<float> pts(3 * n);
        for (int i = 0; i < n; ++i) {
          float* p = &pts[3 * i];
          bool near = true;
          while (near) {   // keep every point clear of the edges (see closed_form_beam)
            if (sorted) {  // inside both bands: runs of kept points in one beam
              const double r = R(rng);
              p[0] = static_cast<float>(r * std::cos(az[i]));
              p[1] = static_cast<float>(r * std::sin(az[i]));
              p[2] = Zin(rng);
            } else {
              p[0] = U(rng), p[1] = U(rng), p[2] = Z(rng);
            }
            closed_form_beam(s, std::atan2(double(p[1]), double(p[0])), &near);
            if (sorted) az[i] = std::nextafter(az[i], 10.0);
          }
        }
        for (int i = 5; i < 3 * n; i += sorted ? 1001 : 101) pts[i] = std::nanf("");
        const auto got = run(h, pts);
        int near = 0;
        const auto want = reference(s, pts, -1.0, 2.0, &near);
        CHECK(near == 0);
        for (int i = 0; i < s.n_beams(); ++i) {
          CHECK(got[i] == want[i]);
          compared += std::isfinite(want[i]);
        }
      }
    }
  }
  CHECK(compared > 800);  // 960 beams hold a return: the scans compared are not empty
}

TEST_CASE(extrinsic_transform) {
  // A camera 0.1 m ahead of the base, yawed +90 degrees: a point 1 m along the camera's x axis
  // is at (0.1, 1.0) in the base frame.
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translate(Eigen::Vector3d(0.1, 0.0, 0.2));
  T.rotate(Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()));
  const ScanSpec s = ScanSpec::laser(360, 0.0, 10.0);
  const Homogenizer h(s, T.matrix(), 0.15, 0.25);
  const auto out = run(h, std::vector<double>{1.0, 0.0, 0.0, 2.0, 0.0, 0.5});
  const double ang = std::atan2(1.0, 0.1);
  CHECK_NEAR(out[closed_form_beam(s, ang)], std::hypot(0.1, 1.0), 1e-6);
  int finite = 0;
  for (float v : out) finite += std::isfinite(v);
  CHECK(finite == 1);  // the second point is at z = 0.7: filtered
}

TEST_CASE(threads_identical) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> U(-3.0f, 3.0f);
  std::vector<float> pts(3 * 400000);
  for (auto& v : pts) v = U(rng);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.rotate(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.1, 0.2, 1.0).normalized()));
  T.translate(Eigen::Vector3d(0.05, -0.02, 0.1));
  const ScanSpec s = ScanSpec::laser(360);
  const auto one = run(Homogenizer(s, T.matrix(), -0.5, 1.0, 1), pts);
  const auto four = run(Homogenizer(s, T.matrix(), -0.5, 1.0, 4), pts);
  for (int i = 0; i < s.n_beams(); ++i) CHECK(one[i] == four[i]);
}

TEST_CASE(rejects_bad_configuration) {
  const ScanSpec s = ScanSpec::laser(24);
  Eigen::Matrix4d scaled = Eigen::Matrix4d::Identity() * 2.0;
  scaled(3, 3) = 1.0;
  Eigen::Matrix4d mirror = Eigen::Matrix4d::Identity();
  mirror(1, 1) = -1.0;
  Eigen::Matrix4d last = Eigen::Matrix4d::Identity();
  last(3, 0) = 0.5;
  Eigen::Matrix4d nan = Eigen::Matrix4d::Identity();
  nan(0, 3) = kNan;
  CHECK_THROWS(Homogenizer(s, scaled));
  CHECK_THROWS(Homogenizer(s, mirror));
  CHECK_THROWS(Homogenizer(s, last));
  CHECK_THROWS(Homogenizer(s, nan));
  CHECK_THROWS(Homogenizer(s, Eigen::Matrix4d::Identity(), 1.0, 0.5));
  CHECK_THROWS(Homogenizer(s, Eigen::Matrix4d::Identity(), kNan, 0.5));
  CHECK_THROWS(Homogenizer(s, Eigen::Matrix4d::Identity(), 0.0, 1.0, -1));
  CHECK(Homogenizer(s, Eigen::Matrix4d::Identity(), 0.0, 1.0, 0).n_threads() >= 1);
}

// A dense row-major H x W image (uint16 images: millimetres at the default scale).
template <typename T>
hsr::DepthView<T> dense_depth(const std::vector<T>& depth, int H, int W, double scale = 1.0) {
  hsr::DepthView<T> dv;
  dv.data = depth.data();
  dv.rows = H;
  dv.cols = W;
  dv.row_stride = W;
  dv.scale = scale;
  return dv;
}

// A forward-looking camera (optical z -> base x, optical x -> base -y, optical y -> base -z).
Eigen::Matrix4d camera_extrinsic(double height) {
  Eigen::Matrix4d E = Eigen::Matrix4d::Identity();
  E.topLeftCorner<3, 3>() << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  E(2, 3) = height;
  return E;
}

TEST_CASE(depth_path_matches_point_path) {
  const int W = 64, H = 48;
  const hsr::PinholeIntrinsics K{32.0, 32.0, 31.5, 23.5};
  std::vector<float> depth(W * H), cloud(3 * W * H);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> U(0.3f, 3.0f);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      float d = U(rng);
      if ((u * 7 + v * 3) % 29 == 0) d = 0.0f;  // no return
      depth[v * W + u] = d;
      const float x = static_cast<float>((u - K.cx) / K.fx) * d;
      const float y = static_cast<float>((v - K.cy) / K.fy) * d;
      float* p = &cloud[3 * (v * W + u)];
      p[0] = d > 0 ? x : std::nanf("");
      p[1] = y;
      p[2] = d;
    }
  const ScanSpec s = ScanSpec::from_fov(90);
  const Homogenizer h(s, camera_extrinsic(0.2), 0.05, 0.4);
  const hsr::DepthView<float> dv = dense_depth(depth, H, W);
  std::vector<float> from_depth(s.n_beams()), from_points(s.n_beams());
  h.from_depth(dv, K, false, from_depth.data());
  PointsView<float> pv;
  pv.data = cloud.data();
  pv.rows = H;
  pv.cols = W;
  pv.row_stride = 3 * W;
  h.homogenize(pv, from_points.data());
  for (int i = 0; i < s.n_beams(); ++i) {
    if (std::isinf(from_points[i])) {
      CHECK(std::isinf(from_depth[i]));
    } else {
      CHECK_NEAR(from_depth[i], from_points[i], 1e-5);
    }
  }
}

TEST_CASE(depth_footprint_fills_narrow_beams) {
  // Four columns across a 90-degree view of a wall 1 m ahead: 8 beams, only 4 pixel centres.
  const int W = 4, H = 3;
  const double fx = (W / 2.0) / std::tan(kPi / 4);
  const hsr::PinholeIntrinsics K{fx, fx, (W - 1) / 2.0, (H - 1) / 2.0};
  std::vector<float> depth(W * H, 1.0f);
  // Centre the spec on the camera axis so that the field of view covers beams 0..n-1 fully.
  const ScanSpec s(-kPi / 4 + kPi / 32, kPi / 4 - kPi / 32, kPi / 16, 0.1, 5.0);
  CHECK(s.n_beams() == 8);
  const Homogenizer h(s, camera_extrinsic(0.0));
  const hsr::DepthView<float> dv = dense_depth(depth, H, W);
  std::vector<float> plain(s.n_beams()), splat(s.n_beams());
  h.from_depth(dv, K, false, plain.data());
  h.from_depth(dv, K, true, splat.data());
  int empty_plain = 0;
  for (int i = 0; i < s.n_beams(); ++i) {
    empty_plain += std::isinf(plain[i]);
    CHECK(std::isfinite(splat[i]));
    CHECK(splat[i] <= plain[i]);
    // A wall at x = 1: the range at the beam's angle lies between the nearest and farthest
    // points of the beam's sector, 1 and 1/cos(45 deg).
    CHECK(splat[i] >= 1.0f - 1e-6f && splat[i] <= std::sqrt(2.0f) + 1e-6f);
  }
  CHECK(empty_plain == 4);
}

TEST_CASE(depth_too_close_wall_reads_minus_inf) {
  // Closed form: a wall 0.1 m ahead of the lens, min_depth 0.2: every beam the camera sees
  // in full is too close (-inf); without min_depth they read +inf (nearer than range_min).
  const int W = 32, H = 4;
  const hsr::PinholeIntrinsics K{16.0, 16.0, 15.5, 1.5};
  std::vector<float> depth(W * H, 0.1f);
  const ScanSpec s = ScanSpec::from_fov(90, 0.12, 10.0);
  hsr::HomogenizerOptions o;
  o.min_depth = 0.2;
  const Homogenizer h(s, camera_extrinsic(0.0), -1.0, 1.0, 1, o);
  const Homogenizer plain(s, camera_extrinsic(0.0), -1.0, 1.0);
  const hsr::DepthView<float> dv = dense_depth(depth, H, W);
  for (bool fp : {false, true}) {
    std::vector<float> out(s.n_beams()), ref(s.n_beams());
    h.from_depth(dv, K, fp, out.data());
    plain.from_depth(dv, K, fp, ref.data());
    for (int i = 0; i < 7; ++i) CHECK(std::isinf(out[i]) && out[i] < 0);
    // Beam 7 (50.7 degrees, its bin from 44.3) holds no pixel centre (the view ends at 45):
    // +inf without the footprint; with it, column 0's left edge at 45 degrees reaches the bin
    // and marks it too close, as it gives a valid wall's pixel's edge range there.
    CHECK(std::isinf(out[7]) && (fp ? out[7] < 0 : out[7] > 0));
    for (int i = 1; i < 6; ++i) CHECK(ref[i] == kInf);
  }
  // One valid return wins over the too-close pixels of its beam.
  depth[2 * W + 16] = 1.0f;
  std::vector<float> out(s.n_beams());
  h.from_depth(dense_depth(depth, H, W), K, false, out.data());
  const int b = closed_form_beam(s, -std::atan((16 - K.cx) / K.fx));
  CHECK_NEAR(out[b], std::hypot(1.0, (16 - K.cx) / K.fx), 1e-6);
}

TEST_CASE(depth_footprint_marks_too_close_narrow_beams) {
  // The 8-beam, 4-column view of depth_footprint_fills_narrow_beams, too close: a wall 0.1 m
  // ahead (float and 100 mm in uint16, the column sweep) and REP-117's -inf, min_depth 0.2.
  // The columns' extents cover all 8 beams, so with the footprint every beam reads -inf;
  // without it, the 4 beams holding no pixel centre read +inf.
  const int W = 4, H = 3;
  const double fx = (W / 2.0) / std::tan(kPi / 4);
  const hsr::PinholeIntrinsics K{fx, fx, (W - 1) / 2.0, (H - 1) / 2.0};
  const ScanSpec s(-kPi / 4 + kPi / 32, kPi / 4 - kPi / 32, kPi / 16, 0.1, 5.0);
  hsr::HomogenizerOptions o;
  o.min_depth = 0.2;
  const Homogenizer h(s, camera_extrinsic(0.0), -1.0, 1.0, 1, o);
  const std::vector<float> near(W * H, 0.1f), marks(W * H, -kInf);
  const std::vector<std::uint16_t> mm(W * H, 100);
  const hsr::DepthView<std::uint16_t> dmm = dense_depth(mm, H, W, 0.001);
  for (bool fp : {false, true}) {
    std::vector<std::vector<float>> outs(3, std::vector<float>(s.n_beams()));
    h.from_depth(dense_depth(near, H, W), K, fp, outs[0].data());
    h.from_depth(dense_depth(marks, H, W), K, fp, outs[1].data());
    h.from_depth(dmm, K, fp, outs[2].data());
    for (const auto& out : outs) {
      int minus = 0, plus = 0;
      for (float x : out) minus += x == -kInf, plus += x == kInf;
      CHECK(minus == (fp ? 8 : 4));
      CHECK(plus == (fp ? 0 : 4));
    }
  }
}

TEST_CASE(aperture_closed_form) {
  // Points at each beam's centre +- (a - 1e-7) are kept, at +- (a + 1e-5) dropped.
  const ScanSpec s = ScanSpec::laser(24);
  hsr::HomogenizerOptions o;
  o.aperture = 0.02;
  const Homogenizer h(s, Eigen::Matrix4d::Identity(), -1.0, 1.0, 1, o);
  for (double side : {-1.0, 1.0}) {
    std::vector<double> in, out;
    for (int i = 0; i < 24; ++i) {
      const double c = i * 2 * kPi / 24;
      const auto p = polar(c + side * (0.02 - 1e-7), 1.0 + 0.01 * i);
      in.insert(in.end(), p.begin(), p.end());
      const auto q = polar(c + side * (0.02 + 1e-5), 0.5);
      out.insert(out.end(), q.begin(), q.end());
    }
    const auto kept = run(h, in);
    const auto dropped = run(h, out);
    for (int i = 0; i < 24; ++i) {
      CHECK_NEAR(kept[i], 1.0 + 0.01 * i, 1e-6);
      CHECK(dropped[i] == kInf);
      CHECK(h.beam_index(i * 2 * kPi / 24 + side * 0.021) == -1);
      CHECK(h.beam_index(i * 2 * kPi / 24 + side * 0.019) == i);
    }
  }
  hsr::HomogenizerOptions bad;
  bad.aperture = 0.0;
  CHECK_THROWS(Homogenizer(s, Eigen::Matrix4d::Identity(), -1.0, 1.0, 1, bad));
  bad.aperture = kNan;
  CHECK_THROWS(Homogenizer(s, Eigen::Matrix4d::Identity(), -1.0, 1.0, 1, bad));
  bad.aperture = 1.0;
  bad.min_depth = -1.0;
  CHECK_THROWS(Homogenizer(s, Eigen::Matrix4d::Identity(), -1.0, 1.0, 1, bad));
  CHECK_THROWS(Homogenizer(s, Eigen::Matrix4d::Identity(), 0.0, 1.0, Homogenizer::kMaxThreads + 1));
}

TEST_CASE(intrinsics_beyond_float32_are_refused) {
  // The depth kernels hold fx, fy, cx, cy, the depth scale and 1/fx as float32: beyond its
  // normal range they would be inf or 0 there.
  const Homogenizer h(ScanSpec::laser(24), camera_extrinsic(0.2));
  std::vector<float> depth(4, 1.0f), out(24);
  const hsr::PinholeIntrinsics bad[] = {{1e300, 1.0, 2.0, 1.0}, {1e-300, 1.0, 2.0, 1.0},
                                        {2.0, 1e-39, 2.0, 1.0}, {2.0, 3.5e38, 2.0, 1.0},
                                        {2.0, 2.0, 1e300, 1.0}, {2.0, 2.0, 0.0, -1e39},
                                        {5e-324, 1.0, 0.0, 0.0}};
  for (const auto& K : bad)
    CHECK_THROWS(h.from_depth(dense_depth(depth, 2, 2), K, true, out.data()));
  hsr::DepthView<float> dv = dense_depth(depth, 2, 2);
  for (double scale : {1e300, 1e-300}) {
    dv.scale = scale;
    CHECK_THROWS(h.from_depth(dv, hsr::PinholeIntrinsics{2.0, 2.0, 1.0, 1.0}, true, out.data()));
  }
  Eigen::Matrix4d far = camera_extrinsic(0.2);
  far(0, 3) = 1e39;
  CHECK_THROWS(Homogenizer(ScanSpec::laser(24), far));
}

TEST_CASE(footprint_across_a_partial_circles_gap) {
  // A slow input: one beam at 0 with a tiny increment (a turn is 2*pi/inc beams). A footprint
  // scatter that steps a double position never ends past 2^53, and one that stops n_beams
  // from the centre falls short of the beam across the gap. The 2 m pixel's centre ray
  // (cx = -1/4, fx = 1) is at -14 degrees, its left edge at +14: the beam at 0 reads that
  // edge's range, 2 hypot(1, 1/4) m.
  for (double inc : {1e-3, 1e-20, 1e-300}) {
    const Homogenizer h(ScanSpec(0.0, 0.0, inc, 0.0, 10.0), camera_extrinsic(0.0));
    std::vector<float> depth = {2.0f}, out(1);
    h.from_depth(dense_depth(depth, 1, 1), hsr::PinholeIntrinsics{1.0, 1.0, -0.25, 0.0}, true,
                 out.data());
    CHECK_NEAR(out[0], 2.0 * std::hypot(1.0, 0.25), 1e-6);
  }
}

TEST_CASE(extreme_intrinsics_and_depths_are_defined) {
  // Every float -> index cast must stay defined (the sanitizer build checks): focal lengths and
  // centres at the ends of float32's range (beyond: refused, above), huge and denormal
  // depths, with every option on.
  const int W = 5, H = 3;
  std::vector<float> depth = {1.0f, 3.4e38f, kInf, -kInf, 1e-38f, 1e-45f, std::nanf(""), 2.0f,
                              0.5f, 1e30f,   1.0f, 1.5f,  0.0f,   -1.0f,  3.0f};
  std::vector<std::uint16_t> mm = {65535, 0, 1, 1000, 2000, 3000, 1, 1, 1, 1, 400, 500, 600, 0, 9};
  const ScanSpec s = ScanSpec::laser(24, 0.12, 10.0);
  hsr::HomogenizerOptions o;
  o.aperture = 0.01;
  o.min_depth = 0.3;
  o.mark_unseen = true;
  constexpr double kTiny = std::numeric_limits<float>::min(),
                   kHuge = std::numeric_limits<float>::max();
  const hsr::PinholeIntrinsics Ks[] = {{kTiny, 1.0, 2.0, 1.0},
                                       {kHuge, kHuge, 2.0, 1.0},
                                       {2.0, kTiny, 2.0, 1.0},
                                       {2.0, 2.0, kHuge, -kHuge},
                                       {kTiny, kTiny, 0.0, 0.0}};
  for (const hsr::HomogenizerOptions& opt : {hsr::HomogenizerOptions{}, o}) {
    const Homogenizer h(s, camera_extrinsic(0.2), -1.0, 1.0, 2, opt);
    for (const auto& K : Ks)
      for (bool fp : {false, true}) {
        std::vector<float> out(s.n_beams());
        h.from_depth(dense_depth(depth, H, W), K, fp, out.data());
        h.from_depth(dense_depth(mm, H, W, 0.001), K, fp, out.data());
        for (float v : out) CHECK(std::isnan(v) || std::isinf(v) || (v >= 0.12f && v <= 10.0f));
      }
  }
}

// A 90-degree camera yawed by each multiple of 15 degrees over the laser's 24 beams: both
// edges of its view fall exactly on beam centres, so those beams are half in view, which is
// not mostly inside: 5 beams measured, the rest NaN, whatever the rounding of the edges.
TEST_CASE(unseen_beam_half_in_view_is_unseen) {
  const int W = 64, H = 4;
  const hsr::PinholeIntrinsics K{W / 2.0, W / 2.0, (W - 1) / 2.0, (H - 1) / 2.0};  // 90 degrees
  const std::vector<float> depth(W * H, 2.0f);
  const ScanSpec s = ScanSpec::laser(24);
  hsr::HomogenizerOptions o;
  o.aperture = kPi / 180.0;
  o.mark_unseen = true;
  for (int k = 0; k < 24; ++k) {
    Eigen::Matrix4d E = camera_extrinsic(0.0);
    const double yaw = k * kPi / 12.0;
    E.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                              E.topLeftCorner<3, 3>();
    std::vector<float> out(s.n_beams());
    Homogenizer(s, E, -1.0, 1.0, 1, o).from_depth(dense_depth(depth, H, W), K, false, out.data());
    for (int i = 0; i < 24; ++i) {
      const int off = ((i - k) % 24 + 24 + 12) % 24 - 12;  // beams from the optical axis
      CHECK(std::isnan(out[i]) == (std::abs(off) >= 3));
    }
  }
}

TEST_CASE(pool_runs_every_task_once_from_concurrent_callers) {
  std::vector<std::thread> callers;
  std::atomic<int> bad{0};
  for (int c = 0; c < 4; ++c)
    callers.emplace_back([&, c] {
      for (int rep = 0; rep < 50; ++rep) {
        const int n = 1 + (c + rep) % 7;
        std::vector<int> hits(n, 0);
        hsr::parallel_for(n, [&](int i) {
          ++hits[i];
          if (i == 0 && rep % 10 == 0) hsr::parallel_for(3, [](int) {});  // nested call
        });
        for (int v : hits) bad += v != 1;
      }
    });
  for (auto& t : callers) t.join();
  CHECK(bad == 0);
}

TEST_CASE(depth_threads_identical_with_options) {
  const int W = 200, H = 400;
  const hsr::PinholeIntrinsics K{100.0, 100.0, 99.5, 199.5};
  std::vector<float> depth(W * H);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> U(0.05f, 4.0f);
  for (float& d : depth) d = U(rng);
  hsr::HomogenizerOptions o;
  o.aperture = 0.05;
  o.min_depth = 0.3;
  o.mark_unseen = true;
  Eigen::Matrix4d E = camera_extrinsic(0.2);
  E(0, 3) = 0.1;
  const ScanSpec s = ScanSpec::from_fov(90);
  std::vector<float> one(s.n_beams()), four(s.n_beams());
  for (bool fp : {false, true}) {
    Homogenizer(s, E, 0.0, 0.5, 1, o).from_depth(dense_depth(depth, H, W), K, fp, one.data());
    Homogenizer(s, E, 0.0, 0.5, 4, o).from_depth(dense_depth(depth, H, W), K, fp, four.data());
    for (int i = 0; i < s.n_beams(); ++i)
      CHECK((std::isnan(one[i]) && std::isnan(four[i])) || one[i] == four[i]);
  }
}

// An unrolled camera's fast pass tests the height band with a per-row depth window; at the
// band's edges and at range_min/range_max it must keep exactly the pixels whose float point
// (X = d (colx + rowx) + tx, likewise Y and Z, r = sqrt(X^2 + Y^2): the documented float
// arithmetic) passes. One-pixel images (pixel (0, 0), fx = fy = 1000): the ray is base
// (1, cx / fx, cy / fy), aimed at beam 4's centre so that the column is a fast one, not a
// straddling one; depths sweep 200 consecutive floats around each crossing.
TEST_CASE(depth_window_band_and_range_edges_exact) {
  const float tz = 0.2f, zlo = 0.05f, zhi = 0.4f;
  const ScanSpec s = ScanSpec::from_fov(90, 0.3, 3.5);
  const Homogenizer h(s, camera_extrinsic(0.2), zlo, zhi);
  const double f = 1000.0, tan_c = std::tan(s.angle_min() + 4 * s.angle_increment());
  const int b = s.beam_index(std::atan2(tan_c, 1.0));
  CHECK(b == 4);
  int kept = 0, dropped = 0;
  auto sweep = [&](double tan_v, double d0) {
    const hsr::PinholeIntrinsics K{f, f, f * tan_c, f * tan_v};
    float d = static_cast<float>(d0);
    for (int i = 0; i < 100; ++i) d = std::nextafter(d, 0.0f);
    for (int i = 0; i < 200; ++i, d = std::nextafter(d, 10.0f)) {
      std::vector<float> img{d};
      std::vector<float> out(s.n_beams());
      h.from_depth(dense_depth(img, 1, 1), K, false, out.data());
      // The reference, in float: the column's factors are (1, cx / fx, 0), the row's
      // (0, 0, cy / fy).
      const float X = d * (1.0f + 0.0f), Y = d * (static_cast<float>(K.cx / K.fx) + 0.0f);
      const float Z = d * (0.0f + static_cast<float>(K.cy / K.fy)) + tz;
      const float r = std::sqrt(X * X + Y * Y);
      const bool in = Z >= zlo && Z <= zhi && r >= 0.3f && r <= 3.5f;
      CHECK(in ? out[b] == r : std::isinf(out[b]));
      (in ? kept : dropped)++;
    }
  };
  sweep(-0.3, 0.15 / 0.3);                   // looking down: Z crosses min_height
  sweep(0.3, 0.2 / 0.3);                     // looking up: Z crosses max_height
  sweep(0.0, 0.3 / std::hypot(1.0, tan_c));  // level: r crosses range_min
  sweep(0.0, 3.5 / std::hypot(1.0, tan_c));  // level: r crosses range_max
  CHECK(kept > 300 && dropped > 300);        // every sweep straddles its edge
}

// The column sweep with the footprint: a level camera's pixels whose footprint reaches beams
// other than their centre's are decided per depth segment of a column, from the segment's
// nearest pixel (footprint_segments), not pixel by pixel. Against the per-pixel pass, which
// splats every such pixel exactly: a uint16 image through the sweep and the same depths as a
// float32 image with min_depth set (the sweep leaves those to the per-pixel pass), bit for bit.
// Level cameras yawed and offset every way, coarse and fine specs, apertures, too-close pixels;
// random depths (every column crosses edges at some depth), walls with boxes (whole columns in
// one segment, the tail) and a few pixels alone (a beam that only an edge reaches). The tables are
// checked to hold splat segments, so the test reaches the path it is about.
TEST_CASE(depth_footprint_sweep_equals_per_pixel_pass) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const std::vector<ScanSpec> specs = {ScanSpec::from_fov(90), ScanSpec::laser(24),
                                       ScanSpec(-kPi / 3, kPi / 3, kPi / 180, 0.12, 3.5)};
  int swept = 0, splat_segments = 0, beams = 0, close_beams = 0;
  for (int trial = 0; trial < 96; ++trial) {
    const ScanSpec& s = specs[trial % specs.size()];
    const int W = trial % 2 ? 40 : 160, H = 24;
    const double fx = (W / 2.0) / std::tan(0.5 * (0.8 + 1.2 * U(rng)));
    const hsr::PinholeIntrinsics K{fx, fx, (W - 1) / 2.0, (H - 1) / 2.0};
    Eigen::Matrix4d E = camera_extrinsic(0.2);
    const double yaw = (U(rng) - 0.5) * (trial % 3 ? 0.6 : 6.0);
    E.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                              E.topLeftCorner<3, 3>();
    // Ahead of the origin (the camera's offset along its columns' rays: swept), or behind it
    // or beside it (against some rays: the per-pixel pass on both sides); yawed far: at it.
    const double ahead[] = {0.05, 0.0, 0.15, -0.05};
    E(0, 3) = trial % 3 ? ahead[trial % 4] : 0.0;
    E(1, 3) = trial % 7 == 3 ? 0.05 : 0.0;
    hsr::HomogenizerOptions o;
    if (trial % 5 == 1) o.aperture = 0.3 * s.angle_increment();
    // 0: a wall and a box; 1: independent depths; 2, 3: a few pixels (3: too close or near),
    // so that a beam only a footprint's edge reaches shows whether it got that edge
    const int kind = (trial / 3) % 4;
    if (trial % 3 == 2 || kind == 3) o.min_depth = 0.25;
    hsr::HomogenizerOptions per_pixel = o;
    if (!per_pixel.min_depth) per_pixel.min_depth = 0.0;  // nothing is too close at d > 0
    const Homogenizer sweep(s, E, -0.1, 0.5, 1, o), pixels(s, E, -0.1, 0.5, 1, per_pixel);
    std::vector<std::uint16_t> mm(W * H);
    const double wall = 0.5 + 3.0 * U(rng);
    for (int v = 0; v < H; ++v)
      for (int u = 0; u < W; ++u) {
        double d = wall * (1.0 + 0.01 * (U(rng) - 0.5));
        if (u > W / 3 && u < W / 2 && v > H / 2) d = 0.4 + 0.1 * U(rng);
        if (kind == 1 || kind == 2) d = 0.01 + 4.0 * U(rng);
        if (kind == 3) d = 0.01 + 0.6 * U(rng);
        if (U(rng) < (kind >= 2 ? 0.97 : 0.05)) d = 0.0;
        mm[v * W + u] = static_cast<std::uint16_t>(std::lround(d * 1000.0));
      }
    const std::vector<float> metres(mm.begin(), mm.end());  // the same values, scaled alike
    const hsr::DepthView<std::uint16_t> dmm = dense_depth(mm, H, W, 0.001);
    hsr::DepthView<float> df = dense_depth(metres, H, W);
    df.scale = 0.001;
    std::vector<float> got(s.n_beams()), want(s.n_beams());
    sweep.from_depth(dmm, K, true, got.data());
    pixels.from_depth(df, K, true, want.data());
    for (int i = 0; i < s.n_beams(); ++i) {
      CHECK((std::isnan(got[i]) && std::isnan(want[i])) || got[i] == want[i]);
      beams += std::isfinite(want[i]) || want[i] == -kInf;
      close_beams += want[i] == -kInf;
    }
    const auto tables = hsr::detail::build_tables<float>(sweep, W, H, K);
    const auto sw = hsr::detail::build_sweep<std::uint16_t, float>(sweep, tables, 0.001, true);
    swept += sw->ok;  // not ok: an offset against some column's ray (the per-pixel pass)
    for (unsigned char f : sw->seg_splat) splat_segments += f;
  }
  CHECK(swept >= 60);
  CHECK(splat_segments > 100);
  CHECK(beams > 1000);
  CHECK(close_beams > 50);
}

TEST_MAIN
