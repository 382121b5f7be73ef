#include <cmath>
#include <iostream>
#include <limits>

#include "check.hpp"
#include "hsr/scan_spec.hpp"

using hsr::kPi;
using hsr::ScanSpec;

// Table 1 of the paper prints two decimals; equations (2)-(4) reproduce it within 0.011 for
// 90, 120 and 150 degrees (the table mixes rounding and truncation).
TEST_CASE(table1_rows_follow_equations) {
  struct Row {
    double fov, amin, amax, inc;
    int n;
  };
  const Row rows[] = {
      {90, -0.68, 0.88, 0.22, 8}, {120, -0.95, 1.14, 0.23, 10}, {150, -1.20, 1.40, 0.23, 12}};
  for (const Row& row : rows) {
    const ScanSpec s = ScanSpec::from_fov(row.fov);
    CHECK(s.n_beams() == row.n);
    CHECK_NEAR(s.angle_min(), row.amin, 0.011);
    CHECK_NEAR(s.angle_max(), row.amax, 0.011);
    CHECK_NEAR(s.angle_increment(), row.inc, 0.011);
    CHECK(!s.full_circle());
  }
}

TEST_CASE(equations_closed_form) {
  for (double fov : {90.0, 120.0, 150.0, 180.0}) {
    const ScanSpec s = ScanSpec::from_fov(fov);
    const int n = static_cast<int>(fov / 15) + 2;
    const double th = fov * kPi / 180;
    CHECK(s.n_beams() == n);
    CHECK_NEAR(s.angle_max(), th / 2 + 0.1, 1e-12);
    CHECK_NEAR(s.angle_increment(), th / (n - 1), 1e-12);
    CHECK_NEAR(s.angle_min(), th / 2 + 0.1 - th, 1e-12);
    CHECK_NEAR(s.angles()[n - 1], s.angle_max(), 1e-12);
  }
  // 180 degrees: eq. (2) gives 1.6708 where Table 1 prints 1.65 (documented in docs/method.md).
  const ScanSpec s180 = ScanSpec::from_fov(180);
  CHECK_NEAR(s180.angle_max(), 1.6707963, 1e-6);
  CHECK_NEAR(s180.angle_min(), -1.4707963, 1e-6);
  CHECK_NEAR(s180.angle_increment(), kPi / 13, 1e-12);
}

TEST_CASE(full_circle_specs) {
  const ScanSpec c = ScanSpec::from_fov(360);
  CHECK(c.n_beams() == 24);
  CHECK(c.full_circle());
  CHECK_NEAR(c.angle_min(), -kPi, 1e-15);
  CHECK_NEAR(c.angle_increment(), 2 * kPi / 24, 1e-15);
  const ScanSpec l = ScanSpec::laser(24);
  CHECK(l.n_beams() == 24);
  CHECK(l.full_circle());
  CHECK(l.angle_min() == 0.0);
  CHECK_NEAR(l.angles()[6], kPi / 2, 1e-12);
  // A ROS-style -pi..pi spec does not get a 25th beam on top of the first.
  const ScanSpec ros(-kPi, kPi, 2 * kPi / 360);
  CHECK(ros.n_beams() == 360);
  CHECK(ros.full_circle());
  CHECK(ScanSpec::laser(360).n_beams() == 360);
}

TEST_CASE(non_integer_fov_rounds_half_up) {
  CHECK(ScanSpec::from_fov(100).n_beams() == 9);   // 100/15 = 6.67 -> 7
  CHECK(ScanSpec::from_fov(97).n_beams() == 8);    // 6.47 -> 6
  CHECK(ScanSpec::from_fov(97.5).n_beams() == 9);  // 6.5 -> 7
  CHECK(ScanSpec::from_fov(1).n_beams() == 2);
  const ScanSpec s = ScanSpec::from_fov(100);
  CHECK_NEAR(s.angles()[8] - s.angles()[0], 100 * kPi / 180, 1e-12);
}

TEST_CASE(validation) {
  const double inf = std::numeric_limits<double>::infinity();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS(ScanSpec(nan, 1, 0.1));
  CHECK_THROWS(ScanSpec(0, inf, 0.1));
  CHECK_THROWS(ScanSpec(0, 1, 0));
  CHECK_THROWS(ScanSpec(0, 1, -0.1));
  CHECK_THROWS(ScanSpec(1, 0, 0.1));
  CHECK_THROWS(ScanSpec(0, 7, 0.1));
  CHECK_THROWS(ScanSpec(0, 1, 0.1, 0.5, 0.5));
  CHECK_THROWS(ScanSpec(0, 1, 0.1, -0.1, 0.5));
  CHECK_THROWS(ScanSpec(0, 1, 0.1, 0.1, inf));
  CHECK_THROWS(ScanSpec::from_fov(0));
  CHECK_THROWS(ScanSpec::from_fov(-90));
  CHECK_THROWS(ScanSpec::from_fov(360.5));
  CHECK_THROWS(ScanSpec::from_fov(nan));
  CHECK_THROWS(ScanSpec::laser(0));
  // A single beam: angle_max == angle_min.
  CHECK(ScanSpec(0.3, 0.3, 0.1).n_beams() == 1);
}

TEST_CASE(beam_index_edges_and_wrap) {
  const ScanSpec l = ScanSpec::laser(24);
  const double inc = 2 * kPi / 24;
  CHECK(l.beam_index(0.0) == 0);
  CHECK(l.beam_index(inc / 2 - 1e-12) == 0);
  CHECK(l.beam_index(inc / 2 + 1e-12) == 1);
  CHECK(l.beam_index(-inc / 2 + 1e-12) == 0);  // lower edge is inside
  CHECK(l.beam_index(-inc / 2 - 1e-12) == 23);
  CHECK(l.beam_index(kPi) == 12);
  CHECK(l.beam_index(-kPi) == 12);
  CHECK(l.beam_index(2 * kPi + 0.01) == 0);
  CHECK(l.beam_index(std::nan("")) == -1);
  // Every direction of a full circle lands in a beam: the one whose centre k * inc is nearest
  // (beam k covers [k - 1/2, k + 1/2) * inc), skipping directions within 1e-12 rad of an edge.
  int compared = 0;
  for (int i = 0; i < 100000; ++i) {
    const double a = -4 * kPi + 8 * kPi * i / 100000.0;
    const int b = l.beam_index(a);
    CHECK(b >= 0 && b < 24);
    const double u = a / inc;
    if (std::abs(u - std::floor(u) - 0.5) * inc < 1e-12) continue;
    const long k = std::lround(u);
    const int want = static_cast<int>(((k % 24) + 24) % 24);
    if (b != want) {
      CHECK(b == want);
      std::cerr << "  angle " << a << "\n";
      break;
    }
    ++compared;
  }
  CHECK(compared > 99000);
  // A full circle whose 24 beams fall short of 2*pi by 2*pi * 1e-10 (within the count slack):
  // the sliver between the upper edge of the last beam (23.5 inc) and the lower edge of the
  // first (2*pi - inc/2) belongs to the last beam.
  const double short_inc = 2 * kPi / 24 * (1 - 1e-10);
  const ScanSpec s(0, 23 * short_inc, short_inc);
  CHECK(s.n_beams() == 24 && s.full_circle());
  CHECK(s.beam_index(2 * kPi - short_inc / 2 - 3e-10) == 23);  // in the sliver
  CHECK(s.beam_index(-short_inc / 2 - 3e-10) == 23);           // the same direction
  CHECK(s.beam_index(23.5 * short_inc - 1e-9) == 23);          // just inside the last beam
  CHECK(s.beam_index(2 * kPi - short_inc / 2 + 1e-9) == 0);    // just inside the first
  // A spec straddling +-pi.
  const ScanSpec w(3.0, 3.0 + 5 * 0.2, 0.2);
  CHECK(w.n_beams() == 6);
  CHECK(w.beam_index(3.0) == 0);
  CHECK(w.beam_index(3.0 + 0.2 * 3) == 3);
  CHECK(w.beam_index(3.0 + 0.2 * 3 - 2 * kPi) == 3);
  CHECK(w.beam_index(3.0 + 1.0 + 0.0999) == 5);
  CHECK(w.beam_index(3.0 + 1.0 + 0.1001) == -1);
  CHECK(w.beam_index(2.8999) == -1);
  // Upper edge of the last beam is outside (ROS's one-past-the-end write cannot happen).
  const ScanSpec f = ScanSpec::from_fov(90);
  CHECK(f.beam_index(f.angle_max() + f.angle_increment() / 2 - 1e-12) == 7);
  CHECK(f.beam_index(f.angle_max() + f.angle_increment() / 2 + 1e-12) == -1);
}

TEST_MAIN
