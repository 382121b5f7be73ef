#include <cmath>
#include <limits>
#include <vector>

#include "check.hpp"
#include "hsr/layout.hpp"

using hsr::kPi;
using hsr::Layout;

namespace {
std::vector<int> range(int a, int b) {  // [a, b]
  std::vector<int> v;
  for (int i = a; i <= b; ++i) v.push_back(i);
  return v;
}
std::vector<int> cat(std::vector<int> a, const std::vector<int>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}
double ccw(double from, double to) {
  double d = std::fmod(to - from, 2 * kPi);
  return d < 0 ? d + 2 * kPi : d;
}
}  // namespace

TEST_CASE(paper_known_slots_match_table1) {
  CHECK(Layout::paper(90).known_slots() == cat(range(0, 3), range(20, 23)));
  CHECK(Layout::paper(120).known_slots() == cat(range(0, 4), range(19, 23)));
  CHECK(Layout::paper(150).known_slots() == cat(range(0, 5), range(18, 23)));
  CHECK(Layout::paper(180).known_slots() == cat(range(0, 6), range(17, 23)));
  CHECK(Layout::paper(360).known_slots() == range(0, 23));
  CHECK(Layout::paper(90).unknown_slots() == range(4, 19));
  CHECK(Layout::paper(90).n_unknown() == 16);   // eq. (9)
  CHECK_NEAR(Layout::paper(90).c_x(), 3.0, 0);  // eq. (11)
}

TEST_CASE(paper_slots_go_counter_clockwise_from_the_front) {
  for (double fov : {90.0, 120.0, 150.0, 180.0, 360.0}) {
    const Layout L = Layout::paper(fov);
    const auto& a = L.slot_angles();
    CHECK(a[0] >= (fov == 360.0 ? 0.0 : 1e-3) && a[0] < 0.5);     // at or just left of the front
    CHECK(a[L.n_total() - 1] <= 0 && a[L.n_total() - 1] > -0.5);  // just right of it
    double total = 0;
    for (int s = 0; s < L.n_total(); ++s) {
      const double step = ccw(a[s], a[(s + 1) % L.n_total()]);
      CHECK(step > 0.05 && step < 0.5);
      total += step;
    }
    CHECK_NEAR(total, 2 * kPi, 1e-9);  // once round the circle
  }
}

TEST_CASE(paper_sort_and_angles) {
  const Layout L = Layout::paper(90);
  const auto a = L.scan_spec().angles();
  // Beams X[4..7] (left of the front) fill slots 0..3, X[0..3] slots 20..23.
  std::vector<float> x(8), y(24);
  for (int i = 0; i < 8; ++i) x[i] = 1.0f + i;
  L.sort(x.data(), y.data());
  for (int k = 0; k < 4; ++k) {
    CHECK(y[k] == x[4 + k]);
    CHECK(y[20 + k] == x[k]);
    CHECK_NEAR(L.slot_angles()[k], a[4 + k], 1e-12);
    CHECK_NEAR(L.slot_angles()[20 + k], a[k], 1e-12);
  }
  for (int s = 4; s < 20; ++s) CHECK(std::isnan(y[s]));
  // Eq. (14): the unseen angle from X[7] round the back to X[0]; N_u slots inside it.
  CHECK_NEAR(L.gamma(), 2 * kPi - (a[7] - a[0]), 1e-12);
  CHECK_NEAR(L.gamma(), 2 * kPi - kPi / 2, 1e-12);
  CHECK_NEAR(L.xi(), L.gamma() / 17, 1e-12);
  for (int j = 0; j < 16; ++j)
    CHECK_NEAR(std::remainder(L.slot_angles()[4 + j] - (a[7] + (j + 1) * L.xi()), 2 * kPi), 0,
               1e-12);
}

TEST_CASE(paper_odd_beam_count_gives_the_extra_beam_to_the_left) {
  // 100 degrees: eq. (4) N = floor(100/15 + 0.5) + 2 = 9 beams, eq. (3) inc = 100/8 = 12.5
  // degrees, eq. (2) theta_max = 50 deg + 0.1 rad, theta_min = theta_max - 100 deg. An odd N
  // gives the extra beam to the left half (docs/method.md): X[4..8] fill slots 0..4 (X[4] is at
  // +0.1 rad, left of the front), X[0..3] slots 20..23; the 15 unknown slots 5..19 share
  // Gamma = 360 - 100 degrees in 16 gaps from X[8].
  const Layout L = Layout::paper(100);
  const double deg = kPi / 180, inc = 12.5 * deg, amax = 50 * deg + 0.1, amin = amax - 100 * deg;
  CHECK(L.scan_spec().n_beams() == 9);
  CHECK(L.known_slots() == cat(range(0, 4), range(20, 23)));
  CHECK(L.unknown_slots() == range(5, 19));
  std::vector<float> x(9), y(24);
  for (int i = 0; i < 9; ++i) x[i] = 1.0f + i;
  L.sort(x.data(), y.data());
  for (int k = 0; k < 5; ++k) {
    CHECK(L.slot_of_beam()[4 + k] == k);
    CHECK(y[k] == x[4 + k]);
    CHECK_NEAR(L.slot_angles()[k], amin + (4 + k) * inc, 1e-12);
  }
  CHECK_NEAR(L.slot_angles()[0], 0.1, 1e-12);
  for (int k = 0; k < 4; ++k) {
    CHECK(L.slot_of_beam()[k] == 20 + k);
    CHECK(y[20 + k] == x[k]);
    CHECK_NEAR(L.slot_angles()[20 + k], amin + k * inc, 1e-12);
  }
  for (int s = 5; s < 20; ++s) CHECK(std::isnan(y[s]));
  CHECK_NEAR(L.gamma(), 2 * kPi - 100 * deg, 1e-12);
  CHECK_NEAR(L.xi(), (2 * kPi - 100 * deg) / 16, 1e-12);
  for (int j = 0; j < 15; ++j)
    CHECK_NEAR(std::remainder(L.slot_angles()[5 + j] - (amax + (j + 1) * L.xi()), 2 * kPi), 0,
               1e-12);
}

TEST_CASE(paper_360) {
  const Layout L = Layout::paper(360);
  CHECK(L.scan_spec().n_beams() == 24);
  CHECK(L.scan_spec().full_circle());
  for (int k = 0; k < 24; ++k)
    CHECK_NEAR(std::remainder(L.slot_angles()[k] - k * kPi / 12, 2 * kPi), 0, 1e-12);
  CHECK(L.slot_of_beam()[12] == 0);
  CHECK(L.slot_of_beam()[0] == 12);
}

TEST_CASE(aligned_layout) {
  const Layout L = Layout::aligned(90);
  CHECK(L.known_slots() == cat(range(0, 3), range(21, 23)));  // -45 .. 45 degrees
  CHECK(L.scan_spec().n_beams() == 7);
  const auto a = L.scan_spec().angles();
  for (int i = 0; i < 7; ++i) {
    const int s = L.slot_of_beam()[i];
    CHECK_NEAR(std::remainder(L.slot_angles()[s] - a[i], 2 * kPi), 0, 1e-12);
    CHECK_NEAR(std::remainder(L.slot_angles()[s] - s * kPi / 12, 2 * kPi), 0, 1e-12);
  }
  CHECK(Layout::aligned(180).known_slots().size() == 13);
  CHECK(Layout::aligned(360).known_slots() == range(0, 23));
  CHECK(Layout::aligned(120).known_slots() == cat(range(0, 4), range(20, 23)));
}

TEST_CASE(layout_errors) {
  CHECK_THROWS(Layout::paper(0));
  CHECK_THROWS(Layout::paper(400));
  CHECK_THROWS(Layout::paper(std::nan("")));
  CHECK_THROWS(Layout::paper(90, {1}));
  CHECK_THROWS(Layout::paper(300, {20}));  // 22 beams by eq. (4): more than the slots
  CHECK_THROWS(Layout::aligned(-1));
}

TEST_CASE(planner_band_flows_into_the_scan_spec) {
  // The defaults are the paper's planner: 24 slots, 0.12-3.5 m.
  const hsr::PlannerSpec d;
  CHECK(d.n_total == 24);
  CHECK_NEAR(d.range_min, 0.12, 0);
  CHECK_NEAR(d.range_max, 3.5, 0);
  for (double fov : {90.0, 180.0, 360.0}) {
    for (int paper = 0; paper < 2; ++paper) {
      const hsr::PlannerSpec p{30, 0.2, 5.0};
      const Layout L = paper ? Layout::paper(fov, p) : Layout::aligned(fov, p);
      CHECK(L.planner() == p);
      CHECK(L.n_total() == 30);
      CHECK_NEAR(L.scan_spec().range_min(), 0.2, 0);
      CHECK_NEAR(L.scan_spec().range_max(), 5.0, 0);
      const Layout D = paper ? Layout::paper(fov) : Layout::aligned(fov);
      CHECK_NEAR(D.scan_spec().range_max(), 3.5, 0);
    }
  }
  CHECK_THROWS((Layout::paper(90, hsr::PlannerSpec{24, 0.5, 0.5})));
  CHECK_THROWS((Layout::paper(90, hsr::PlannerSpec{24, -0.1, 3.5})));
  CHECK_THROWS((Layout::aligned(90, hsr::PlannerSpec{24, 0.1, std::nan("")})));
  CHECK_THROWS((Layout::aligned(90, hsr::PlannerSpec{24, 0.1, HUGE_VAL})));
  // a band beyond float32 (fuzz_estimator: its inf outputs interpolated to NaN)
  CHECK_THROWS((Layout::paper(1, hsr::PlannerSpec{6, 3.36e94, 1.19e103})));
  CHECK_THROWS((Layout::aligned(90, hsr::PlannerSpec{24, 0.1, 2e6})));
  CHECK(Layout::aligned(90, hsr::PlannerSpec{24, 0.1, 1e6}).planner().range_max == 1e6);
  CHECK_THROWS((Layout::aligned(90, hsr::PlannerSpec{2000, 0.1, 3.5})));
}

TEST_CASE(wrap_angle_range) {
  CHECK_NEAR(hsr::wrap_angle(kPi), kPi, 0);
  CHECK_NEAR(hsr::wrap_angle(-kPi), kPi, 0);
  CHECK_NEAR(hsr::wrap_angle(3 * kPi / 2), -kPi / 2, 1e-15);
}

TEST_MAIN
