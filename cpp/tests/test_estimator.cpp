#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "check.hpp"
#include "estimator_helpers.hpp"
#include "hsr/estimator.hpp"
#include "hsr/estimator_map.hpp"
#include "hsr/estimator_memoryless.hpp"
#include "hsr/estimator_paper.hpp"
#include "hsr/estimator_reproject.hpp"

using hsr::Estimator;
using hsr::kPi;
using hsr::Layout;

using estimator_test::kInf;
using estimator_test::kNaN;
using estimator_test::Out;
using estimator_test::step;

namespace {
const Estimator::Method kMethods[] = {Estimator::Method::Paper, Estimator::Method::Reproject,
                                      Estimator::Method::None, Estimator::Method::Interpolate,
                                      Estimator::Method::Map};

// y with only the known slots set, to v (or to a callback of the slot).
template <typename F>
std::vector<float> known(const Layout& L, F f) {
  std::vector<float> y(L.n_total(), kNaN);
  for (int s : L.known_slots()) y[s] = f(s);
  return y;
}
double ccw(double from, double to) {
  double d = std::fmod(to - from, 2 * kPi);
  return d < 0 ? d + 2 * kPi : d;
}

// The unknown slot whose angle is nearest to a bearing; checks the answer is not a near tie
// (the reference would be ambiguous).
int nearest_unknown(const Layout& L, double bearing) {
  int best = -1;
  double bd = 1e9, second = 1e9;
  for (int u : L.unknown_slots()) {
    const double dd = std::abs(hsr::wrap_angle(L.slot_angles()[u] - bearing));
    if (dd < bd) {
      second = bd;
      bd = dd;
      best = u;
    } else if (dd < second) {
      second = dd;
    }
  }
  CHECK(second - bd > 1e-3);
  return best;
}

// The reference of Alg. 1-2 where they are exact: every slot s of Y' (prev) is the point
// prev[s] * (cos a_s, sin a_s); move(x, y) gives it in the new frame. A point now in view is
// skipped (every known slot is measured in these tests: the measurement stands); one out of
// view goes to the nearest unknown slot, the nearest point winning. +inf: no point lands.
template <typename Move>
std::vector<double> moved_reference(const Layout& L, const std::vector<float>& prev, Move move) {
  std::vector<double> want(L.n_total(), std::numeric_limits<double>::infinity());
  const auto& a = L.slot_angles();
  for (int s = 0; s < L.n_total(); ++s) {
    const auto [px, py] = move(prev[s] * std::cos(a[s]), prev[s] * std::sin(a[s]));
    const double bearing = std::atan2(py, px);
    if (L.scan_spec().beam_index(bearing) >= 0) continue;
    const int best = nearest_unknown(L, bearing);
    want[best] = std::min(want[best], std::hypot(px, py));
  }
  return want;
}

// Every unknown slot but the back ones: geometric with the reference's value where a point
// lands, interpolated where none does. Returns how many slots were geometric as they must be.
int check_against_reference(const Layout& L, const std::vector<int>& back, const Out& o,
                            const std::vector<double>& want) {
  int expected = 0, checked = 0;
  for (int s : L.unknown_slots()) {
    if (std::find(back.begin(), back.end(), s) != back.end()) continue;
    if (std::isfinite(want[s])) {
      ++expected;
      CHECK(o.src[s] == hsr::kGeometric);
      CHECK_NEAR(o.r[s], std::min(want[s], 3.5), 1e-5);
      if (o.src[s] == hsr::kGeometric && std::abs(o.r[s] - std::min(want[s], 3.5)) <= 1e-5)
        ++checked;
    } else {
      CHECK(o.src[s] == hsr::kInterpolated);
    }
  }
  CHECK(checked == expected);
  return expected;
}
}  // namespace

TEST_CASE(motion_from_velocity_closed_form) {
  const auto m = hsr::motion_from_velocity(0.15, 1.5, 0.2);
  const double th = 0.3, r = 0.1;
  CHECK_NEAR(m.x(), r * std::sin(th), 1e-15);
  CHECK_NEAR(m.y(), r * (1 - std::cos(th)), 1e-15);
  CHECK_NEAR(m.z(), th, 1e-15);
  const auto s = hsr::motion_from_velocity(0.15, 0.0, 0.2);
  CHECK_NEAR(s.x(), 0.03, 1e-15);
  CHECK_NEAR(s.y(), 0.0, 0);
  const auto tiny = hsr::motion_from_velocity(0.15, 1e-12, 0.2);  // continuous at w -> 0
  CHECK_NEAR(tiny.x(), 0.03, 1e-14);
  CHECK_THROWS(hsr::motion_from_velocity(std::nan(""), 0, 0.2));
  CHECK_THROWS(hsr::motion_from_velocity(0.1, 0, -1));
}

TEST_CASE(interpolation_exact_on_linear_profiles) {
  // Slots every 15 degrees; a profile linear in angle between filled slots 2 and 9, and
  // between 9 and 2 the other way round.
  Eigen::VectorXd a(24);
  for (int k = 0; k < 24; ++k) a[k] = hsr::wrap_angle(k * kPi / 12);
  std::vector<float> v(24, kNaN);
  std::vector<std::uint8_t> src(24, 0);
  v[2] = 1.0f;
  v[9] = 2.4f;
  hsr::interpolate_circular(a, v.data(), src.data(), 9.0f);
  for (int k = 3; k < 9; ++k) {
    CHECK_NEAR(v[k], 1.0 + 1.4 * (k - 2) / 7.0, 1e-6);
    CHECK(src[k] == hsr::kInterpolated);
  }
  for (int k = 10; k < 24 + 2; ++k) CHECK_NEAR(v[k % 24], 2.4 - 1.4 * (k - 9) / 17.0, 1e-6);
  CHECK(src[2] == 0 && src[9] == 0);
  std::vector<float> none(24, kNaN);
  hsr::interpolate_circular(a, none.data(), src.data(), 3.5f);
  for (int k = 0; k < 24; ++k) CHECK(none[k] == 3.5f && src[k] == hsr::kPrior);
  std::vector<float> one(24, kNaN);
  one[5] = 1.25f;
  hsr::interpolate_circular(a, one.data(), src.data(), 3.5f);
  for (int k = 0; k < 24; ++k) CHECK(one[k] == 1.25f);
}

TEST_CASE(measured_slots_pass_through) {
  const Layout L = Layout::paper(90);
  for (auto method : kMethods) {
    auto owned = hsr::make_estimator(L, method);
    Estimator& e = *owned;
    auto y = known(L, [](int s) { return 0.5f + 0.1f * s; });
    y[21] = kInf;   // no return: range_max
    y[22] = 0.01f;  // below range_min: clamped
    const Out o = step(e, y, 0, 0, 0);
    for (int s : L.known_slots()) CHECK(o.src[s] == hsr::kMeasured);
    CHECK(o.r[21] == 3.5f);
    CHECK(o.r[22] == 0.12f);
    CHECK(o.r[0] == 0.5f);
    for (float v : o.r) CHECK(std::isfinite(v) && v >= 0.12f && v <= 3.5f);
  }
}

TEST_CASE(reproject_rotation_and_translation_exact) {
  // One point measured at slot 3 (45 degrees, 1 m). Turning in place by -90 degrees puts it at
  // 135 degrees (slot 9), then 0.2 m forward: at 1 - ... exactly as SE(2) says.
  const Layout L = Layout::aligned(90);
  hsr::ReprojectEstimator e(L);
  auto y = known(L, [](int s) { return s == 3 ? 1.0f : kInf; });
  step(e, y, 0, 0, 0);
  const auto none = known(L, [](int) { return kInf; });
  Out o = step(e, none, 0, 0, -kPi / 2);
  CHECK(o.src[9] == hsr::kGeometric);
  CHECK_NEAR(o.r[9], 1.0, 1e-6);
  o = step(e, none, 0.2, 0.0, 0.0);
  const double px = std::cos(3 * kPi / 4) - 0.2, py = std::sin(3 * kPi / 4);
  const int slot = static_cast<int>(std::lround(std::atan2(py, px) / (kPi / 12)));
  CHECK(slot == 9);
  CHECK(o.src[9] == hsr::kGeometric);
  CHECK_NEAR(o.r[9], std::hypot(px, py), 1e-6);
  // Estimates never feed the memory: one remembered point only.
  CHECK(e.memory().size() == 1);
  // It ages out.
  for (int i = 0; i < 60; ++i) o = step(e, none, 0, 0, 0);
  CHECK(e.memory().empty());
  CHECK(o.src[9] == hsr::kInterpolated);
}

TEST_CASE(reproject_forgets_points_seen_through) {
  // A point 1 m ahead (slot 0). The camera then measures `now` there. free_space_margin =
  // 0.05 m (ReprojectConfig): more than 1.05 m is free space where the point was, so it is
  // forgotten and the new point alone is remembered; less than 0.95 m is something in front
  // of it: both kept; within [0.95, 1.05] the old point stands for the new one (no
  // duplicate).
  const Layout L = Layout::aligned(90);
  struct Case {
    float now;
    size_t size;
    double first_norm;  // memory()[0]: the old point (1 m) or the new one
  };
  for (const Case c : {Case{2.0f, 1, 2.0}, Case{0.5f, 2, 1.0}, Case{1.02f, 1, 1.0},
                       Case{0.97f, 1, 1.0}, Case{1.06f, 1, 1.06}, Case{0.94f, 2, 1.0}}) {
    hsr::ReprojectEstimator e(L);
    step(e, known(L, [](int s) { return s == 0 ? 1.0f : kInf; }), 0, 0, 0);
    step(e, known(L, [&](int s) { return s == 0 ? c.now : kInf; }), 0, 0, 0);
    CHECK(e.memory().size() == c.size);
    if (!e.memory().empty()) CHECK_NEAR(e.memory()[0].norm(), c.first_norm, 1e-6);
    if (c.size == 2) CHECK_NEAR(e.memory()[1].norm(), c.now, 1e-6);
    if (e.memory().size() != c.size) std::cerr << "  now = " << c.now << "\n";
  }
}

TEST_CASE(reproject_drops_points_inside_the_robot) {
  const Layout L = Layout::aligned(90);
  hsr::ReprojectEstimator e(L);
  step(e, known(L, [](int s) { return s == 0 ? 0.3f : kInf; }), 0, 0, 0);
  // Drive 0.25 m straight at it: 0.05 m away, inside the 0.105 m robot.
  step(e, known(L, [](int) { return kInf; }), 0.25, 0, 0);
  CHECK(e.memory().empty());
  // A range below range_min is remembered at range_min, on its beam (no phantom behind).
  hsr::ReprojectEstimator f(L);
  step(f, known(L, [](int s) { return s == 0 ? -0.5f : kInf; }), 0, 0, 0);
  CHECK(f.memory().size() == 1);
  CHECK_NEAR(f.memory()[0].x(), 0.12, 1e-12);
}

TEST_CASE(paper_algorithm1_matches_closed_form) {
  // Straight motion: Alg. 1's law of cosines is exact, so every estimated slot must equal
  // the nearest of the previous vector's points, moved by -(dx, dy) in closed form. Along the
  // heading (the paper's case) and sideways: docs/method.md measures phi from the
  // displacement's direction mu = atan2(dy, dx) and adds mu back to eta (eq. 16), which
  // makes Alg. 1 the exact translation for any straight displacement.
  const Layout L = Layout::aligned(90);
  const auto& a = L.slot_angles();
  for (const auto& motion :
       {std::pair{0.03, 0.0}, std::pair{0.02, 0.03}, std::pair{-0.01, -0.04}}) {
    const double dx = motion.first, dy = motion.second;
    hsr::PaperEstimator e(L);
    const auto y = known(L, [](int s) { return 1.0f + 0.2f * (s % 5); });
    const Out first = step(e, y, 0, 0, 0);
    const Out o = step(e, y, dx, dy, 0);
    const auto want = moved_reference(
        L, first.r, [&](double x, double yy) { return std::pair{x - dx, yy - dy}; });
    CHECK(check_against_reference(L, e.back_slots(), o, want) >= 8);
    // Alg. 3 (eqs. 29-31): back slots move by dx / cos(mu), mu = pi - |phi|.
    for (int b : e.back_slots()) {
      CHECK(o.src[b] == hsr::kBackValue);
      const double mu = kPi - std::abs(a[b]);
      CHECK_NEAR(o.r[b], first.r[b] + dx / std::cos(mu), 1e-5);
    }
  }
}

TEST_CASE(paper_rotation_in_place) {
  // d = 0: every point of Y' keeps its range and its bearing turns by -dtheta
  // (docs/method.md, singular cases); the back values do not move (dx = 0).
  const Layout L = Layout::aligned(90);
  for (double dth : {0.62, -0.62, 1.9}) {
    hsr::PaperEstimator e(L);
    std::vector<float> y(24, kNaN);
    const auto& ks = L.known_slots();
    for (size_t i = 0; i < ks.size(); ++i) y[ks[i]] = 0.6f + 1.2f * i / (ks.size() - 1);
    const Out first = step(e, y, 0, 0, 0);
    const Out o = step(e, y, 0, 0, dth);
    const double c = std::cos(dth), s = std::sin(dth);
    const auto want = moved_reference(L, first.r, [&](double x, double yy) {
      return std::pair{c * x + s * yy, -s * x + c * yy};
    });
    CHECK(check_against_reference(L, e.back_slots(), o, want) >= 6);
    for (int b : e.back_slots()) CHECK(o.r[b] == first.r[b] && o.src[b] == hsr::kBackValue);
  }
}

TEST_CASE(paper_alg2_exact_on_the_side_opposite_the_turn) {
  // Eqs. (20)-(28) as printed are exact for a point on the side opposite to the turn with
  // |phi| + dtheta/2 <= pi (docs/method.md): the point then is where SE(2) puts it,
  // R(-dtheta) (q - t). Y': 3 m everywhere but one near point at the edge of the view on that
  // side (0.4 m at -45 deg for a left turn, +45 deg for a right one). The turn carries it out
  // of view into an unknown slot; no other point comes near it there, so that slot reads its
  // exact range.
  const Layout L = Layout::aligned(90);
  const auto& a = L.slot_angles();
  for (double w : {1.5, 0.75, -0.75, -1.5}) {
    const auto m = hsr::motion_from_velocity(0.15, w, 0.2);
    const int near = w > 0 ? 21 : 3;
    CHECK(a[near] * w < 0 && std::abs(a[near]) + std::abs(m.z()) / 2 <= kPi);
    hsr::PaperEstimator e(L);
    const auto y = known(L, [&](int s) { return s == near ? 0.4f : 3.0f; });
    const Out first = step(e, y, 0, 0, 0);
    CHECK(first.r[near] == 0.4f);
    const Out o = step(e, y, m.x(), m.y(), m.z());
    const double qx = 0.4 * std::cos(a[near]) - m.x(), qy = 0.4 * std::sin(a[near]) - m.y();
    const double c = std::cos(m.z()), s = std::sin(m.z());
    const double px = c * qx + s * qy, py = -s * qx + c * qy;
    const double bearing = std::atan2(py, px);
    CHECK(L.scan_spec().beam_index(bearing) < 0);  // out of view now
    const int k = nearest_unknown(L, bearing);
    CHECK(k == (w > 0 ? 20 : 4));
    CHECK(o.src[k] == hsr::kGeometric);
    CHECK_NEAR(o.r[k], std::hypot(px, py), 1e-6);
  }
}

TEST_CASE(paper_back_slots_and_first_step) {
  for (double fov : {90.0, 120.0, 150.0, 180.0}) {
    const Layout L = Layout::paper(fov);
    hsr::PaperEstimator e(L);
    CHECK((e.back_slots() == std::vector<int>{10, 11, 12, 13}));
    const Out o = step(e, known(L, [](int) { return 2.0f; }), 0, 0, 0);
    for (int b : e.back_slots()) {
      CHECK(o.src[b] == hsr::kBackValue);
      CHECK(o.r[b] == 3.0f);  // back_init
    }
  }
}

TEST_CASE(outputs_always_finite_and_in_range) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  const float specials[] = {kNaN, kInf, -kInf, -1.0f, 0.0f, 1e30f, 0.5f, 2.0f};
  for (double fov : {90.0, 180.0, 360.0}) {
    for (bool paper : {true, false}) {
      const Layout L = paper ? Layout::paper(fov) : Layout::aligned(fov);
      for (auto method : kMethods) {
        auto owned = hsr::make_estimator(L, method);
        Estimator& e = *owned;
        for (int i = 0; i < 300; ++i) {
          std::vector<float> y(L.n_total());
          for (auto& v : y) v = specials[rng() % 8];
          const Out o = step(e, y, 0.2 * U(rng), 0.2 * U(rng), 2.0 * U(rng));
          for (int s = 0; s < L.n_total(); ++s) {
            CHECK(std::isfinite(o.r[s]) && o.r[s] >= 0.12f && o.r[s] <= 3.5f);
            CHECK(o.src[s] < hsr::kSourceCount);
          }
          if (i % 50 == 0) e.reset();
        }
      }
    }
  }
}

TEST_CASE(intake_contract) {
  // finite: measured (clamped); +inf: range_max, measured; -inf: range_min, measured (never
  // range_max); NaN: not measured, even in a slot the layout calls known.
  const Layout L = Layout::paper(90, hsr::PlannerSpec{24, 0.2, 5.0});
  for (auto method : kMethods) {
    auto e = hsr::make_estimator(L, method);
    auto y = known(L, [](int) { return 2.0f; });
    y[0] = kInf;
    y[1] = -kInf;
    y[2] = kNaN;
    y[3] = 4.0f;   // beyond the default 3.5 m band: kept with range_max 5
    y[10] = 1.0f;  // an unknown slot: ignored
    const Out o = step(*e, y, 0, 0, 0);
    CHECK(o.src[0] == hsr::kMeasured && o.r[0] == 5.0f);
    CHECK(o.src[1] == hsr::kMeasured && o.r[1] == 0.2f);
    CHECK(o.src[2] != hsr::kMeasured);
    CHECK(o.src[3] == hsr::kMeasured && o.r[3] == 4.0f);
    CHECK(o.src[10] != hsr::kMeasured);
    for (int s = 0; s < 24; ++s) CHECK(o.r[s] >= 0.2f && o.r[s] <= 5.0f);
  }
}

TEST_CASE(method_none_reads_range_max) {
  const Layout L = Layout::aligned(120);
  hsr::NoneEstimator e(L);
  auto y = known(L, [](int s) { return 0.5f + 0.1f * s; });
  y[L.known_slots()[1]] = kNaN;
  for (int i = 0; i < 3; ++i) {
    const Out o = step(e, y, 0.1 * i, 0.0, 0.3 * i);
    for (int s = 0; s < 24; ++s) {
      if (L.is_known(s) && s != L.known_slots()[1]) {
        CHECK(o.src[s] == hsr::kMeasured);
        CHECK(o.r[s] == 0.5f + 0.1f * s);
      } else {
        CHECK(o.src[s] == hsr::kPrior);
        CHECK(o.r[s] == 3.5f);
      }
    }
  }
}

TEST_CASE(method_interpolate_is_memoryless_circular_interpolation) {
  // Reference: for each slot not measured, the measured slots before and after it counter-
  // clockwise, and the value linear in ccw angle between them.
  for (bool paper : {true, false}) {
    const Layout L = paper ? Layout::paper(150) : Layout::aligned(200);
    hsr::InterpolateEstimator e(L);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> U(0.3, 3.2);
    for (int i = 0; i < 20; ++i) {
      auto y = known(L, [&](int) { return static_cast<float>(U(rng)); });
      if (i % 4 == 1) y[L.known_slots()[2]] = kNaN;
      const Out o = step(e, y, 0.3, -0.1, 1.0);  // the motion is ignored: memoryless
      const auto& a = L.slot_angles();
      std::vector<int> meas;
      for (int s : L.known_slots())
        if (!std::isnan(y[s])) meas.push_back(s);
      for (int s = 0; s < 24; ++s) {
        if (std::find(meas.begin(), meas.end(), s) != meas.end()) {
          CHECK(o.src[s] == hsr::kMeasured && o.r[s] == y[s]);
          continue;
        }
        int prev = -1, next = -1;
        double dp = 1e9, dn = 1e9;
        for (int m : meas) {
          const double back = ccw(a[m], a[s]), fwd = ccw(a[s], a[m]);
          if (back < dp) dp = back, prev = m;
          if (fwd < dn) dn = fwd, next = m;
        }
        const double want = y[prev] + (y[next] - y[prev]) * dp / (dp + dn);
        CHECK(o.src[s] == hsr::kInterpolated);
        CHECK_NEAR(o.r[s], want, 1e-5);
      }
    }
    // nothing measured: the prior (range_max)
    const Out o = step(e, std::vector<float>(24, kNaN), 0, 0, 0);
    for (int s = 0; s < 24; ++s) CHECK(o.src[s] == hsr::kPrior && o.r[s] == 3.5f);
  }
}

TEST_CASE(nan_in_a_known_slot_is_estimated_from_memory) {
  // Slot 0 measured at 1 m, then NaN (the beam left the camera's real view): every memory
  // puts the point back where it was.
  const Layout L = Layout::aligned(90);
  for (auto method :
       {Estimator::Method::Paper, Estimator::Method::Reproject, Estimator::Method::Map}) {
    auto e = hsr::make_estimator(L, method);
    auto y = known(L, [](int s) { return s == 0 ? 1.0f : 2.0f; });
    step(*e, y, 0, 0, 0);
    y[0] = kNaN;
    const Out o = step(*e, y, 0, 0, 0);
    CHECK(o.src[0] == (method == Estimator::Method::Map ? hsr::kMapped : hsr::kGeometric));
    CHECK_NEAR(o.r[0], 1.0, 1e-6);
  }
}

TEST_CASE(huge_motion_never_crashes) {
  // Huge motions: d * d must not overflow into a NaN eta that is cast to an index.
  const Layout L = Layout::paper(90);
  std::vector<float> x(8, 2.0f), y(24);
  L.sort(x.data(), y.data());
  hsr::PaperEstimator p(L);
  step(p, y, 0.01, 0, 0.01);
  const Out first = step(p, y, 1e300, 0, 0);
  for (float v : first.r) CHECK(std::isfinite(v) && v >= 0.12f && v <= 3.5f);
  const double big[] = {1e150, 1e154, 1e155, 1e200, 1e300, 1.7e308, -1.7e308};
  for (auto method : kMethods) {
    for (bool aligned : {false, true}) {
      const Layout M = aligned ? Layout::aligned(120) : Layout::paper(120);
      auto e = hsr::make_estimator(M, method);
      std::vector<float> z(24);
      std::vector<float> xs(M.scan_spec().n_beams(), 1.5f);
      M.sort(xs.data(), z.data());
      for (double b : big) {
        for (int k = 0; k < 6; ++k) {
          const double dx = k % 3 == 0 ? b : 0.0, dy = k % 3 == 1 ? b : 0.0;
          const double dth = k < 3 ? 0.0 : (k == 3 ? b : 0.5);
          const Out o = step(*e, z, dx, dy, dth);
          for (float v : o.r) CHECK(std::isfinite(v) && v >= 0.12f && v <= 3.5f);
          const Out back = step(*e, z, -dx, -dy, 0.0);  // and back: inf - inf in memory
          for (float v : back.r) CHECK(std::isfinite(v) && v >= 0.12f && v <= 3.5f);
        }
      }
    }
  }
}

TEST_CASE(reproject_memory_max_age) {
  // Eight points measured once, then nothing is measured. The first step turns by pi: every
  // point is mirrored through the robot, p' = -p. A point is kept while its age (steps since
  // it was measured) is <= max_age, and forgotten on the step it exceeds it.
  const Layout L = Layout::paper(90);
  const auto& a = L.slot_angles();
  for (int max_age : {0, 1, 3, 7}) {
    hsr::ReprojectConfig cfg;
    cfg.max_age = max_age;
    hsr::ReprojectEstimator e(L, cfg);
    std::vector<float> y(24, kNaN);
    const auto& ks = L.known_slots();
    for (size_t i = 0; i < ks.size(); ++i) y[ks[i]] = 0.5f + 2.0f * i / (ks.size() - 1);
    step(e, y, 0, 0, 0);
    CHECK(e.memory().size() == 8);
    const std::vector<float> none(24, kNaN);
    for (int k = 1; k < 10; ++k) {
      const Out o = step(e, none, 0, 0, k == 1 ? kPi : 0.0);
      const int geometric = static_cast<int>(std::count(o.src.begin(), o.src.end(), 1));
      if (k <= max_age) {
        CHECK(e.memory().size() == 8);  // the estimates made from them are never remembered
        for (size_t i = 0; i < ks.size() && e.memory().size() == 8; ++i) {
          CHECK_NEAR(e.memory()[i].x(), -y[ks[i]] * std::cos(a[ks[i]]), 1e-6);
          CHECK_NEAR(e.memory()[i].y(), -y[ks[i]] * std::sin(a[ks[i]]), 1e-6);
        }
        CHECK(geometric > 0);
      } else {
        CHECK(e.memory().empty());
        CHECK(std::count(o.src.begin(), o.src.end(), hsr::kPrior) == 24);
      }
    }
  }
}

TEST_CASE(reproject_memory_max_points_keeps_the_newest) {
  // Twelve steps turning 0.9 rad each; step i measures every known slot at 0.3 + 0.2 i m, so
  // an old point back in view is always measured beyond its margin (seen through: forgotten)
  // and every step adds its 8 points. At most max_points are kept, the newest: this step's
  // points, then (room left) older ones.
  const Layout L = Layout::paper(90);
  const auto& a = L.slot_angles();
  const auto& ks = L.known_slots();
  for (int max_points : {0, 5, 13}) {
    hsr::ReprojectConfig cfg;
    cfg.max_points = max_points;
    hsr::ReprojectEstimator e(L, cfg);
    for (int i = 0; i < 12; ++i) {
      const float r = 0.3f + 0.2f * i;
      step(e, known(L, [&](int) { return r; }), 0, 0, 0.9);
      const auto& mem = e.memory();
      CHECK(mem.size() <= static_cast<size_t>(max_points));
      CHECK(mem.size() >= std::min<size_t>(max_points, 8));  // at least this step's
      // How many of this step's points are in memory: all 8, or max_points if fewer.
      int newest = 0;
      for (int s : ks)
        for (const auto& p : mem)
          if (std::hypot(p.x() - r * std::cos(a[s]), p.y() - r * std::sin(a[s])) < 1e-6) {
            ++newest;
            break;
          }
      CHECK(newest == static_cast<int>(std::min<size_t>(max_points, 8)));
    }
    if (max_points == 0) {
      const Out o = step(e, std::vector<float>(24, kNaN), 0, 0, 0.5);
      CHECK(std::count(o.src.begin(), o.src.end(), 1) == 0);
    }
  }
}

TEST_CASE(estimator_errors) {
  const Layout L = Layout::paper(90);
  hsr::PaperConfig c;
  c.back_init = 9.0;
  CHECK_THROWS_MSG(hsr::PaperEstimator(L, c), "back_init");
  c = {};
  c.prior = 0.0;  // outside the band
  CHECK_THROWS_MSG(hsr::PaperEstimator(L, c), "prior");
  hsr::ReprojectConfig r;
  r.max_age = -1;
  CHECK_THROWS_MSG(hsr::ReprojectEstimator(L, r), "max_age");
  r = {};
  r.max_points = -1;
  CHECK_THROWS_MSG(hsr::ReprojectEstimator(L, r), "max_points");
  r = {};
  r.robot_radius = -0.1;
  CHECK_THROWS_MSG(hsr::ReprojectEstimator(L, r), "robot_radius");
  r = {};
  r.free_space_margin = std::nan("");
  CHECK_THROWS_MSG(hsr::ReprojectEstimator(L, r), "free_space_margin");
  hsr::InterpolateConfig ic;
  ic.prior = 4.0;
  CHECK_THROWS(hsr::InterpolateEstimator(L, ic));
  for (auto method : kMethods) {
    auto e = hsr::make_estimator(L, method);
    CHECK(e->method() == method);
    std::vector<float> y(24, kNaN), out(24);
    std::vector<std::uint8_t> src(24);
    // non-finite motion names the argument
    for (double bad : {std::nan(""), HUGE_VAL, -HUGE_VAL}) {
      CHECK_THROWS(e->step(y.data(), bad, 0, 0, out.data(), src.data()));
      CHECK_THROWS(e->step(y.data(), 0, bad, 0, out.data(), src.data()));
      CHECK_THROWS(e->step(y.data(), 0, 0, bad, out.data(), src.data()));
    }
    for (double bad : {std::nan(""), HUGE_VAL, -HUGE_VAL}) {
      CHECK_THROWS_MSG(e->step(y.data(), bad, 0, 0, out.data(), src.data()), "dx must");
      CHECK_THROWS_MSG(e->step(y.data(), 0, bad, 0, out.data(), src.data()), "dy must");
      CHECK_THROWS_MSG(e->step(y.data(), 0, 0, bad, out.data(), src.data()), "dtheta must");
    }
  }
}

TEST_MAIN
