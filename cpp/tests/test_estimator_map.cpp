// Method "map" against closed-form geometry: a straight wall x = kWall in the frame the robot
// starts in, seen by a camera whose every beam reads the exact distance to it.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "check.hpp"
#include "estimator_helpers.hpp"
#include "hsr/estimator_map.hpp"

using hsr::kPi;
using hsr::Layout;
using hsr::MapConfig;
using hsr::MapEstimator;

using estimator_test::kInf;
using estimator_test::kNaN;
using estimator_test::Out;
using estimator_test::step;

namespace {
const double kWall = 1.02;  // m: off the 5 cm cell boundaries
const double kRangeMax = 3.5;

// The range from the origin of a robot at heading theta to the wall x = wall (robot at x =
// robot_x), along the robot-frame angle a: +inf where the wall is behind or beyond range_max.
float wall_range(double robot_x, double theta, double a, double wall = kWall) {
  const double c = std::cos(theta + a);
  if (c <= 1e-12) return kInf;
  const double r = (wall - robot_x) / c;
  return r <= kRangeMax ? static_cast<float>(r) : kInf;
}

// The layout's sorted slots as the camera sees the wall (NaN in the unknown slots).
std::vector<float> camera(const Layout& L, double robot_x, double theta) {
  const Eigen::VectorXd a = L.scan_spec().angles();
  std::vector<float> x(a.size()), y(L.n_total());
  for (int i = 0; i < a.size(); ++i) x[i] = wall_range(robot_x, theta, a[i]);
  L.sort(x.data(), y.data());
  return y;
}

// A dense camera: beams every degree over the layout's field of view.
struct Dense {
  std::vector<double> angles;
  std::vector<float> ranges;
};
Dense dense(const Layout& L, double robot_x, double theta) {
  Dense d;
  const double half = L.fov_deg() / 2;
  for (double deg = -half; deg <= half + 1e-9; deg += 1.0) {
    d.angles.push_back(deg * kPi / 180);
    d.ranges.push_back(wall_range(robot_x, theta, d.angles.back()));
  }
  return d;
}

// Hands the camera's beams (or other ranges on its angles) to the map for its next step.
void observe(MapEstimator& e, const Dense& d, const std::vector<float>& ranges) {
  e.observe(d.angles.data(), ranges.data(), static_cast<int>(ranges.size()));
}
void observe(MapEstimator& e, const Dense& d) { observe(e, d, d.ranges); }

MapConfig with_max_age(int max_age) {
  MapConfig c;
  c.max_age = max_age;
  return c;
}

std::vector<float> blind(const Layout& L) { return std::vector<float>(L.n_total(), kNaN); }

// A hit's range can be off by where its cell's surface point lies along the ray: at most a
// cell's diagonal.
double cell_tolerance(const MapConfig& c) { return c.cell_size * std::sqrt(2.0); }

double sigmoid(double l) { return 1.0 / (1.0 + std::exp(-l)); }

}  // namespace

TEST_CASE(turning_in_place_recovers_the_wall_behind) {
  // The robot turns in place by pi in front of the wall; at the end the wall is behind it,
  // where the camera cannot see. Every slot whose direction the camera swept on the way must
  // read the analytic distance to the wall; a direction it never looked at is not mapped.
  for (bool use_dense : {true, false}) {
    for (bool paper : {false, true}) {
      const Layout L = paper ? Layout::paper(90) : Layout::aligned(90);
      MapEstimator e(L);
      // The dense camera turns pi/10 a step. The slots alone (7-8 beams, 15 degrees apart)
      // need finer steps to draw the wall without holes: pi/120 puts hits at most a cell apart
      // along it up to 45 degrees from its normal.
      const int n = use_dense ? 10 : 120;
      const double widest = (use_dense ? 60 : 45) * kPi / 180;
      Out o;
      for (int k = 0; k <= n; ++k) {
        const double theta = k * kPi / n;
        if (use_dense) {
          const Dense d = dense(L, 0, theta);
          observe(e, d);
        }
        o = step(e, camera(L, 0, theta), 0, 0, k == 0 ? 0.0 : kPi / n);
      }
      CHECK(std::abs(hsr::wrap_angle(e.pose_theta() - kPi)) < 1e-9);
      int checked = 0;
      const auto& phi = L.slot_angles();
      for (int s : L.unknown_slots()) {
        const double psi = hsr::wrap_angle(kPi + phi[s]);  // the slot's direction at the start
        if (psi >= -30 * kPi / 180 && psi <= widest) {
          ++checked;
          CHECK(o.src[s] == hsr::kMapped);
          CHECK_NEAR(o.r[s], kWall / std::cos(psi), cell_tolerance(e.config()));
          CHECK(e.confidence()[s] > 0.5f);
        }
        if (std::abs(psi + kPi / 2) < 0.2) {
          // never looked at (the camera swept -45..225 degrees): interpolated
          CHECK(o.src[s] == hsr::kInterpolated);
          CHECK(e.confidence()[s] == 0.0f);
        }
      }
      CHECK(checked >= 4);
      for (int s : L.known_slots()) CHECK(o.src[s] == hsr::kMeasured && e.confidence()[s] == 1.0f);
    }
  }
}

TEST_CASE(driving_away_keeps_the_wall_until_it_leaves_the_window) {
  // The wall is seen once straight ahead, then the camera goes blind and the robot backs away
  // 0.3 m a step: slot 0 (angle 0) reads the wall at kWall + 0.3 k while the wall's cells are
  // within the 2 m window (along x, in cells: wall column 20, robot column about -6 k,
  // half-width 40: k <= 3), and never again once they have left it, even back at the start.
  const Layout L = Layout::aligned(90);
  MapConfig cfg;
  cfg.window = 2.0;
  cfg.max_unknown = 2.0;  // the ground the robot backed over was never seen
  MapEstimator e(L, cfg);
  const Dense d = dense(L, 0, 0);
  observe(e, d);
  Out o = step(e, camera(L, 0, 0), 0, 0, 0);
  CHECK(o.src[0] == hsr::kMeasured);
  // The beams ending in the wall's cell on slot 0's ray, [1.00, 1.05) x [0, 0.05): 0, 1 and 2
  // degrees (kWall tan 3 deg = 0.053).
  int ending = 0;
  for (size_t i = 0; i < d.angles.size(); ++i) {
    const double py = kWall * std::tan(d.angles[i]);
    ending += py >= 0 && py < 0.05;
  }
  CHECK(ending == 3);
  for (int k = 1; k <= 3; ++k) {
    o = step(e, blind(L), -0.3, 0, 0);
    CHECK_NEAR(e.pose_x(), -0.3 * k, 1e-12);
    CHECK(o.src[0] == hsr::kMapped);
    CHECK_NEAR(o.r[0], kWall + 0.3 * k, 1e-5);  // perpendicular: the surface point is exact
    CHECK_NEAR(e.confidence()[0], sigmoid(ending * e.config().hit), 1e-6);
  }
  o = step(e, blind(L), -0.3, 0, 0);  // the wall is 44 columns away: it left the window
  CHECK(o.src[0] != hsr::kMapped);
  for (int k = 0; k < 4; ++k) o = step(e, blind(L), 0.3, 0, 0);
  CHECK_NEAR(e.pose_x(), 0.0, 1e-12);
  CHECK(o.src[0] != hsr::kMapped);
  CHECK(std::abs(o.r[0] - kWall) > 0.5);
}

TEST_CASE(free_space_seen_is_kept_until_it_is_too_old) {
  // Nothing within range_max ahead (every beam +inf): that free space is mapped as range_max
  // while it is no older than max_age, also after the robot turned away and back; then it is
  // forgotten and nothing at all is known.
  const Layout L = Layout::aligned(90);
  for (int max_age : {0, 3, 8}) {
    MapEstimator e(L, with_max_age(max_age));
    const Dense d = dense(L, 0, 0);
    std::vector<float> none(d.angles.size(), kInf);
    observe(e, d, none);
    step(e, blind(L), 0, 0, 0);
    for (int k = 1; k <= 10; ++k) {
      // Half a turn away and back (facing the free space again from k = 8 on).
      const double dth = k <= 4 ? kPi / 4 : k <= 8 ? -kPi / 4 : 0.0;
      const Out o = step(e, blind(L), 0.0, 0, dth);
      if (k < 8) continue;
      if (k <= max_age) {
        for (int s : L.known_slots()) {
          CHECK(o.src[s] == hsr::kMapped);
          CHECK(o.r[s] == 3.5f);
          CHECK(e.confidence()[s] > 0.5f);
        }
      } else {
        for (int s = 0; s < L.n_total(); ++s) CHECK(o.src[s] == hsr::kPrior);
      }
    }
  }
}

TEST_CASE(evidence_forgotten_after_max_age_steps) {
  // The wall ahead at kWall, then blind and still: mapped while its age (steps since it was
  // seen) is <= max_age.
  const Layout L = Layout::aligned(90);
  for (int max_age : {0, 1, 5}) {
    MapEstimator e(L, with_max_age(max_age));
    const Dense d = dense(L, 0, 0);
    observe(e, d);
    step(e, camera(L, 0, 0), 0, 0, 0);
    for (int age = 1; age <= 7; ++age) {
      const Out o = step(e, blind(L), 0, 0, 0);
      if (age <= max_age) {
        CHECK(o.src[0] == hsr::kMapped);
        CHECK_NEAR(o.r[0], kWall, 1e-5);
      } else {
        CHECK(o.src[0] == hsr::kPrior);
        CHECK(e.known_cells().empty());
      }
    }
  }
}

TEST_CASE(odometry_jump_clears_the_map) {
  // A step beyond jump_distance or jump_angle clears the map and restarts its frame at the
  // robot; a step just within them keeps it (and moves the wall by the motion).
  const Layout L = Layout::aligned(90);
  struct Case {
    double dx, dth;
    bool jump;
  };
  const MapConfig defaults;
  for (const Case c : {Case{0.45, 0.0, false}, Case{0.55, 0.0, true}, Case{0.0, 0.9, false},
                       Case{0.0, 1.1, true}, Case{0.0, -1.1, true}}) {
    MapEstimator e(L);
    CHECK(defaults.jump_distance == 0.5 && defaults.jump_angle == 1.0);
    const Dense d = dense(L, 0, 0);
    observe(e, d);
    step(e, camera(L, 0, 0), 0, 0, 0);
    const Out o = step(e, blind(L), c.dx, 0, c.dth);
    if (c.jump) {
      for (int s = 0; s < L.n_total(); ++s) CHECK(o.src[s] == hsr::kPrior);
      CHECK(e.pose_x() == 0.0 && e.pose_theta() == 0.0);
      CHECK(e.known_cells().empty());
    } else {
      CHECK(e.pose_x() == c.dx && e.pose_theta() == c.dth);
      // The slot whose direction now is nearest the start's heading: it looks at the part of
      // the wall the camera saw.
      int s = 0;
      for (int k = 0; k < L.n_total(); ++k)
        if (std::abs(hsr::wrap_angle(L.slot_angles()[k] + c.dth)) <
            std::abs(hsr::wrap_angle(L.slot_angles()[s] + c.dth)))
          s = k;
      CHECK(o.src[s] == hsr::kMapped);
      CHECK_NEAR(o.r[s], wall_range(c.dx, c.dth, L.slot_angles()[s]), cell_tolerance(defaults));
    }
  }
}

TEST_CASE(confidence_is_the_cells_probability) {
  // One beam along slot 0 (angle 0): a hit at kWall gives the hit cell log-odds `hit`, twice
  // 2 hit; a no-return beam gives every cell it crosses `miss`. Slot 0 is then read (NaN:
  // not measured) with those probabilities.
  const Layout L = Layout::aligned(90);
  MapEstimator e(L);
  const double zero = 0.0;
  const float wall = static_cast<float>(kWall), none = kInf;
  e.observe(&zero, &wall, 1);
  Out o = step(e, blind(L), 0, 0, 0);
  CHECK(o.src[0] == hsr::kMapped);
  CHECK_NEAR(o.r[0], kWall, 1e-6);
  CHECK_NEAR(e.confidence()[0], sigmoid(0.85), 1e-6);
  e.observe(&zero, &wall, 1);
  o = step(e, blind(L), 0, 0, 0);
  CHECK_NEAR(e.confidence()[0], sigmoid(1.7), 1e-6);
  // Only slot 0 is known: the others are interpolated from it.
  for (int s = 1; s < L.n_total(); ++s) CHECK(o.src[s] == hsr::kInterpolated);
  for (int s = 1; s < L.n_total(); ++s) CHECK(e.confidence()[s] == 0.0f);
  // The known cells: the beam's, in the robot frame; the occupied one holds the wall.
  int occupied = 0;
  for (const auto& c : e.known_cells()) {
    CHECK(std::abs(c.y) < 0.05 && c.x > -0.05 && c.x < kWall + 0.05);
    if (c.probability > 0.5f) {
      ++occupied;
      CHECK_NEAR(c.x, 1.025, 1e-9);
      CHECK_NEAR(c.y, 0.025, 1e-9);
    }
  }
  CHECK(occupied == 1);
  e.reset();
  CHECK(e.known_cells().empty());
  e.observe(&zero, &none, 1);
  o = step(e, blind(L), 0, 0, 0);
  CHECK(o.src[0] == hsr::kMapped && o.r[0] == 3.5f);
  CHECK_NEAR(e.confidence()[0], 1.0 - sigmoid(-0.4), 1e-6);
}

TEST_CASE(observed_beams_replace_the_slots_and_add_up) {
  // With beams observed, the step's measured slots do not update the map: a camera slot
  // reading 0.5 m is not remembered, the observed wall at kWall is. Two observe calls before
  // one step both count.
  const Layout L = Layout::aligned(90);
  MapEstimator e(L);
  const double left = 0.0, right = -0.5;
  const float r_left = static_cast<float>(kWall), r_right = 1.5f;
  e.observe(&left, &r_left, 1);
  e.observe(&right, &r_right, 1);
  std::vector<float> y = blind(L);
  y[0] = 0.5f;
  Out o = step(e, y, 0, 0, 0);
  CHECK(o.src[0] == hsr::kMeasured && o.r[0] == 0.5f);
  o = step(e, blind(L), 0, 0, 0);
  CHECK(o.src[0] == hsr::kMapped);
  CHECK_NEAR(o.r[0], kWall, 1e-6);
  // The other beam's end, (1.5 cos 0.5, -1.5 sin 0.5), is an occupied cell too.
  auto occupied_near = [&](double x, double y) {
    for (const auto& c : e.known_cells())
      if (c.probability > 0.5f && std::abs(c.x - x) <= 0.025 && std::abs(c.y - y) <= 0.025)
        return true;
    return false;
  };
  CHECK(occupied_near(1.5 * std::cos(0.5), -1.5 * std::sin(0.5)));
  // Without observed beams the slots update the map.
  e.reset();
  step(e, y, 0, 0, 0);
  o = step(e, blind(L), 0, 0, 0);
  CHECK(o.src[0] == hsr::kMapped);
  CHECK_NEAR(o.r[0], 0.5, 1e-6);
  // Non-finite angles are refused, and nothing of that call is kept.
  const double bad[] = {0.1, std::nan("")};
  const float rs[] = {1.0f, 1.0f};
  CHECK_THROWS_MSG(e.observe(bad, rs, 2), "angles");
  step(e, blind(L), 0, 0, 0);
  CHECK(!occupied_near(std::cos(0.1), std::sin(0.1)));
}

TEST_CASE(map_is_deterministic_and_copies_are_independent) {
  const Layout L = Layout::paper(120);
  MapEstimator a(L), b(L);
  std::vector<Out> first;
  for (int k = 0; k < 40; ++k) {
    const double th = 0.1 * k;
    first.push_back(step(a, camera(L, -0.01 * k, th), 0.01, 0.0, 0.1));
    const Out o = step(b, camera(L, -0.01 * k, th), 0.01, 0.0, 0.1);
    CHECK(o.r == first.back().r && o.src == first.back().src);
  }
  MapEstimator c(a);  // a copy steps like the original
  const Out oa = step(a, blind(L), 0.0, 0.0, 0.2), oc = step(c, blind(L), 0.0, 0.0, 0.2);
  CHECK(oa.r == oc.r && oa.src == oc.src);
}

TEST_CASE(map_config_errors_name_the_field) {
  const Layout L = Layout::paper(90);
  const double nan = std::nan("");
  auto expect = [&](auto set, const char* field) {
    MapConfig c;
    set(c);
    CHECK_THROWS_MSG(MapEstimator(L, c), field);
  };
  expect([](MapConfig& c) { c.cell_size = 0; }, "cell_size must");
  expect([&](MapConfig& c) { c.cell_size = nan; }, "cell_size must");
  expect([](MapConfig& c) { c.window = 0.01; }, "window must");
  expect([](MapConfig& c) { c.window = 30.0; }, "window must");  // 600 cells > 512
  expect([](MapConfig& c) { c.max_age = -1; }, "max_age must");
  expect([](MapConfig& c) { c.hit = 0; }, "hit must");
  expect([](MapConfig& c) { c.miss = 0.1; }, "miss must");
  expect([](MapConfig& c) { c.clamp = -1; }, "clamp must");
  expect([](MapConfig& c) { c.occupied = 4.0; }, "occupied must");
  expect([](MapConfig& c) { c.free = 0.0; }, "free must");
  expect([](MapConfig& c) { c.max_unknown = -0.1; }, "max_unknown must");
  expect([](MapConfig& c) { c.jump_distance = 0; }, "jump_distance must");
  expect([&](MapConfig& c) { c.jump_angle = nan; }, "jump_angle must");
  expect([](MapConfig& c) { c.robot_radius = -1; }, "robot_radius must");
  expect([](MapConfig& c) { c.free_space_margin = -1; }, "free_space_margin must");
  expect([](MapConfig& c) { c.prior = 9.0; }, "prior must");
  MapConfig ok;
  ok.window = 25.0;  // 500 cells
  MapEstimator fine(L, ok);
  CHECK(fine.method() == hsr::Estimator::Method::Map);
}

TEST_MAIN
