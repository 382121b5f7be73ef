// Tests of hsr::ApproximateTimeSync. The timeline scenarios and their expected outputs are those
// of ROS1 message_filters' test/test_approximate_time_policy.cpp (the independent reference),
// run with the same queue sizes, the default age penalty 0.1 and the same rate bounds. The
// max_interval, per-source rate bound and age_penalty scenarios are not in the ROS suite; their
// expected outputs were traced by hand through ROS's approximate_time.h (the traces are in the
// comments).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <limits>
#include <set>
#include <utility>
#include <vector>

#include "check.hpp"
#include "hsr/sync.hpp"

using hsr::ApproximateTimeSync;
using hsr::SyncDropped;
using hsr::SyncSet;

namespace {

using Input = std::vector<std::pair<double, int>>;  // (stamp, source), in arrival order
using Stamps = std::vector<std::vector<double>>;    // per set, the stamp of each source

// Pushes the timeline (ids = position in it) and returns the stamps of every published set.
Stamps run(ApproximateTimeSync& sync, const Input& in) {
  Stamps out;
  for (std::size_t n = 0; n < in.size(); ++n)
    for (const SyncSet& set : sync.push(in[n].second, in[n].first, n)) {
      std::vector<double> stamps;
      for (const auto& m : set) stamps.push_back(m.stamp);
      out.push_back(stamps);
    }
  return out;
}

bool same(const Stamps& got, const Stamps& want) {
  if (got == want) return true;
  std::cerr << "  got:";
  for (const auto& s : got) {
    std::cerr << " (";
    for (double t : s) std::cerr << t << " ";
    std::cerr << ")";
  }
  std::cerr << "\n  want:";
  for (const auto& s : want) {
    std::cerr << " (";
    for (double t : s) std::cerr << t << " ";
    std::cerr << ")";
  }
  std::cerr << "\n";
  return false;
}

Stamps run_ros(int k, int queue_size, const Input& in, std::vector<double> bound = {}) {
  ApproximateTimeSync sync(k, queue_size, std::numeric_limits<double>::infinity(), 0.1, bound);
  return run(sync, in);
}

}  // namespace

// ---------------------------------------------------------------- ROS test_approximate_time_policy

TEST_CASE(ExactMatch) {
  // A: a..b..c   B: A..B..C   ->  (a,A) (b,B) (c,C)
  const Input in = {{0, 0}, {0, 1}, {3, 0}, {3, 1}, {6, 0}, {6, 1}};
  CHECK(same(run_ros(2, 10, in), {{0, 0}, {3, 3}, {6, 6}}));
}

TEST_CASE(PerfectMatch) {
  // A: a..b..c.   B: .A..B..C   ->  (a,A) (b,B)
  const Input in = {{0, 0}, {1, 1}, {3, 0}, {4, 1}, {6, 0}, {7, 1}};
  CHECK(same(run_ros(2, 10, in), {{0, 1}, {3, 4}}));
}

TEST_CASE(ImperfectMatch) {
  // A: a.xb..c.   B: .A...B.C   ->  (a,A) (c,B)
  const Input in = {{0, 0}, {1, 1}, {2, 0}, {3, 0}, {5, 1}, {6, 0}, {7, 1}};
  CHECK(same(run_ros(2, 10, in), {{0, 1}, {6, 5}}));
}

TEST_CASE(Acceleration) {
  // A: a...........b....c.   B: .......A.......B..C   ->  (b,A) (c,C)
  const Input in = {{0, 0}, {7, 1}, {12, 0}, {15, 1}, {17, 0}, {18, 1}};
  CHECK(same(run_ros(2, 10, in), {{12, 7}, {17, 18}}));
}

TEST_CASE(DroppedMessages) {
  // A: a...b...c.d..e.   B: .A.B...C...D..E
  const Input in = {{0, 0}, {1, 1},  {3, 1},  {4, 0},  {7, 1},
                    {8, 0}, {10, 0}, {11, 1}, {13, 0}, {14, 1}};
  // Queue size 1 (too small): (b,B) (d,D)
  CHECK(same(run_ros(2, 1, in), {{4, 3}, {10, 11}}));
  // Queue size 2 (just enough): (a,A) (b,B) (c,C) (d,D)
  CHECK(same(run_ros(2, 2, in), {{0, 1}, {4, 3}, {8, 7}, {10, 11}}));
}

TEST_CASE(LongQueue) {
  // Queue size 5.  A: abcdefghiklmnp.   B: ...j......o....   ->  (l,o)
  Input in;
  for (int t = 0; t <= 8; ++t) in.push_back({double(t), 0});
  in.push_back({3, 1});
  for (int t = 9; t <= 12; ++t) in.push_back({double(t), 0});
  in.push_back({10, 1});
  in.push_back({13, 0});
  CHECK(same(run_ros(2, 5, in), {{10, 10}}));
}

TEST_CASE(DoublePublish) {
  // A: a..b   B: .A.B   ->  one push of b publishes (a,A) then (b,B)
  ApproximateTimeSync sync(2, 10);
  CHECK(sync.push(0, 0, 0).empty());
  CHECK(sync.push(1, 1, 1).empty());
  CHECK(sync.push(1, 3, 2).empty());
  const auto sets = sync.push(0, 3, 3);
  CHECK(sets.size() == 2);
  if (sets.size() == 2) {
    CHECK(sets[0][0].stamp == 0 && sets[0][1].stamp == 1);
    CHECK(sets[0][0].id == 0 && sets[0][1].id == 1);
    CHECK(sets[1][0].stamp == 3 && sets[1][1].stamp == 3);
    CHECK(sets[1][0].id == 3 && sets[1][1].id == 2);
  }
  CHECK(sync.published() == 2);
}

TEST_CASE(FourTopics) {
  // A: a....e..i.m..n.   B: .b....g..j....o   C: ..c...h...k....   D: ...d.f.....l...
  const Input in = {{0, 0}, {1, 1}, {2, 2},  {3, 3},  {5, 0},  {5, 3},  {6, 1}, {6, 2},
                    {8, 0}, {9, 1}, {10, 2}, {11, 3}, {10, 0}, {13, 0}, {14, 1}};
  CHECK(same(run_ros(4, 10, in), {{0, 1, 2, 3}, {5, 6, 6, 5}, {10, 9, 10, 11}}));
}

TEST_CASE(EarlyPublish) {
  // A: a......e   B: .b   C: ..c   D: ...d   ->  e publishes (a,b,c,d)
  const Input in = {{0, 0}, {1, 1}, {2, 2}, {3, 3}, {7, 0}};
  CHECK(same(run_ros(4, 10, in), {{0, 1, 2, 3}}));
}

TEST_CASE(RateBound) {
  // A: a..b..c.   B: .A..B..C
  const Input in = {{0, 0}, {1, 1}, {3, 0}, {4, 1}, {6, 0}, {7, 1}};
  // Rate bound A 1.5: (a,A) (b,B)
  CHECK(same(run_ros(2, 10, in, {1.5, 0}), {{0, 1}, {3, 4}}));
  // Rate bound A 2: (c,C) can be proven optimal at once
  CHECK(same(run_ros(2, 10, in, {2, 0}), {{0, 1}, {3, 4}, {6, 7}}));
}

TEST_CASE(RateBoundAll) {
  const Input in = {{0, 0}, {1, 1}, {3, 0}, {4, 1}, {6, 0}, {7, 1}};
  CHECK(same(run_ros(2, 10, in), {{0, 1}, {3, 4}}));
  CHECK(same(run_ros(2, 10, in, {2, 2}), {{0, 1}, {3, 4}, {6, 7}}));
}

// ---------------------------------------------------------------- per-source rate bound
// (hand-traced)

TEST_CASE(RateBoundIsPerSource) {
  // RateBound mirrored: A (source 0) at 1 4 7, B (source 1) at 0 3 6; arrival B0 A1 B3 A4 B6 A7.
  // Queue 10, age penalty 0.1 (scale 1.1), so the bound of B, not A, is what can prove a set.
  const Input in = {{0, 1}, {1, 0}, {3, 1}, {4, 0}, {6, 1}, {7, 0}};
  // Bound {0, 2}. A1: fronts A1 B0 -> end A (pivot 0, pivot time 1), start B; candidate
  // (A1,B0), start 0, end 1; B0 to past, B empty. start != pivot; (1-1)*1.1 >= 1-0 no; virtual
  // search: virtual B = max(past B0 + 2, pivot 1) = 2, A = 1 -> end B 2, start A 1;
  // (2-1)*1.1 = 1.1 >= 1-0: proven -> publish (A1,B0) at once. A4 and A7 likewise: (4,3),
  // (7,6), each proven by virtual B = 3+2 (6+2) against pivot 4 (7).
  CHECK(same(run_ros(2, 10, in, {0, 2}), {{1, 0}, {4, 3}, {7, 6}}));
  // Bound {2, 0} (the bound on the wrong source). A1: same candidate, but virtual B = max(0+0,
  // 1) = 1 -> end B 1 (ties to the last), start A 1; 0 >= 1 no, 0 < 1-0: no proof. B3: fronts A1
  // B3 -> end B; (3-1)*1.1 >= 1-0: not better, A1 to past; start A == pivot -> publish (A1,B0),
  // B3 stays. A4: candidate (A4,B3), pivot A at 4; virtual B = max(3, 4) = 4: 0 >= 1 no, 0 < 1:
  // no proof. B6: (6-4)*1.1 >= 1, A4 to past, start == pivot -> publish (A4,B3). A7: candidate
  // (A7,B6), virtual B = 7: no proof, and nothing else arrives.
  CHECK(same(run_ros(2, 10, in, {2, 0}), {{1, 0}, {4, 3}}));
  CHECK(same(run_ros(2, 10, in), {{1, 0}, {4, 3}}));
}

// ---------------------------------------------------------------- age_penalty (hand-traced)

TEST_CASE(AgePenaltyChangesTheChoice) {
  // A = source 0, B = source 1, queue 10, no max_interval, no rate bound. Arrival order:
  // B0.5 B1.55 A1.05 B2.05 B4.15 A1.55 B6.25; s = 1 + age_penalty.
  // B0.5, B1.55: A empty, nothing happens. A1.05: both non-empty -> process:
  //  1. fronts A1.05 B0.5: end A (1.05), start B (0.5); no pivot, span 0.55 -> candidate
  //     (A1.05,B0.5), start 0.5, end 1.05, pivot A at 1.05; B0.5 to past (B front B1.55).
  //     start B != pivot A; (1.05-1.05)*s >= 1.05-0.5 no; both deques non-empty: go on.
  //  2. fronts A1.05 B1.55: end B (1.55), start A (1.05). Better candidate iff
  //     (1.55-1.05)*s < 1.05-0.5, i.e. 0.5 s < 0.55, i.e. age_penalty < 0.1.
  //     a) age_penalty < 0.1: new candidate (A1.05,B1.55), start 1.05, end 1.55 (B0.5 in past
  //        is dropped); A1.05 to past; start A == pivot A -> publish (A1.05,B1.55). Both
  //        deques empty. B2.05, B4.15 wait. A1.55: fronts A1.55 B2.05: end B, start A ->
  //        candidate (A1.55,B2.05), pivot B at 2.05; A1.55 to past, A empty; 0*s >= 0.5 no;
  //        virtual A = max(1.55 + 0, 2.05) = 2.05, B = 2.05 -> end B, start A: 0 >= 0.5 no,
  //        0 < 2.05-1.55: no proof. B6.25 just queues. One set: (1.05,1.55).
  //     b) age_penalty >= 0.1: not better; A1.05 to past; start A == pivot -> publish
  //        (A1.05,B0.5); B1.55 back at B's front. B2.05, B4.15 queue. A1.55: fronts A1.55
  //        B1.55 -> end B (ties to the last), start A, span 0: candidate (A1.55,B1.55), pivot
  //        B at 1.55; A1.55 to past; (1.55-1.55)*s >= 1.55-1.55 -> publish. B6.25 queues.
  //        Two sets: (1.05,0.5) (1.55,1.55).
  // At exactly 0.1 the test is a tie, 0.5 * 1.1 >= 0.55, which holds in doubles too: 1.55 and
  // 1.05 are the same distance (4.44e-17) above their decimals, so 1.55 - 1.05 is 0.5 exactly,
  // and 0.5 * 1.1 and 1.05 - 0.5 are both the double nearest 0.55. 0.05 and 0.2 are clear.
  const Input in = {{0.5, 1}, {1.55, 1}, {1.05, 0}, {2.05, 1}, {4.15, 1}, {1.55, 0}, {6.25, 1}};
  const double inf = std::numeric_limits<double>::infinity();
  for (double age : {0.0, 0.05}) {
    ApproximateTimeSync sync(2, 10, inf, age);
    CHECK(same(run(sync, in), {{1.05, 1.55}}));
    CHECK(sync.pending(0) == 1 && sync.pending(1) == 3);  // A1.55 (in past); B2.05 B4.15 B6.25
  }
  for (double age : {0.1, 0.2}) {
    ApproximateTimeSync sync(2, 10, inf, age);
    CHECK(same(run(sync, in), {{1.05, 0.5}, {1.55, 1.55}}));
    CHECK(sync.pending(0) == 0 && sync.pending(1) == 3);  // B2.05 B4.15 B6.25
  }
}

// ---------------------------------------------------------------- max_interval (hand-traced)

TEST_CASE(MaxIntervalRejectsWideSets) {
  // A: a(0) b(10)   B: A(5) B(15), arrival a A b B.
  // No limit: a,A -> candidate (a,A), pivot B; b: (10-5)*1.1 >= 5-0, A moves to past, start ==
  // pivot -> publish (a,A). B: candidate (b,B), not provable yet.
  const Input in = {{0, 0}, {5, 1}, {10, 0}, {15, 1}};
  ApproximateTimeSync unlimited(2, 10);
  CHECK(same(run(unlimited, in), {{0, 5}}));
  // max_interval 4.9: every pair of fronts spans 5 > 4.9, so the oldest front is deleted each
  // time: a (by A), A (by b), b (by B). Nothing published; B still held.
  ApproximateTimeSync limited(2, 10, 4.9);
  CHECK(same(run(limited, in), {}));
  CHECK(limited.dropped() == (std::vector<std::uint64_t>{2, 1}));
  CHECK(limited.pending(0) == 0 && limited.pending(1) == 1);
  // The test is span > max_interval: a span of exactly 5 is allowed.
  ApproximateTimeSync boundary(2, 10, 5.0);
  CHECK(same(run(boundary, in), {{0, 5}}));
}

TEST_CASE(MaxIntervalKeepsMatching) {
  // max_interval 1.  A: a(0) b(4) c(10) d(11)   B: A(3) B(5) C(10.5); arrival a A b B c C d.
  // a,A: 3 > 1 -> delete a. b: fronts b=4 (end), A=3 (start) -> candidate (b,A), pivot
  // source 0 at 4, A moves to past; the virtual search cannot prove it optimal.
  // B(5): end B, start b: (5-4)*1.1 >= 4-3, b to past, start == pivot -> publish (b,A).
  // c(10): fronts c, B: 5 > 1 -> delete B. C(10.5): candidate (c,C), pivot source 1.
  // d(11): (11-10.5)*1.1 >= 10.5-10, C to past, start == pivot -> publish (c,C).
  const Input in = {{0, 0}, {3, 1}, {4, 0}, {5, 1}, {10, 0}, {10.5, 1}, {11, 0}};
  ApproximateTimeSync sync(2, 10, 1.0);
  CHECK(same(run(sync, in), {{4, 3}, {10, 10.5}}));
  CHECK(sync.dropped() == (std::vector<std::uint64_t>{1, 1}));
  CHECK(sync.published() == 2);
  CHECK(sync.pending(0) == 1 && sync.pending(1) == 0);
}

// ---------------------------------------------------------------- robustness and accounting

TEST_CASE(OutOfOrderIsDroppedAndCounted) {
  ApproximateTimeSync sync(2, 10);
  std::vector<SyncDropped> dropped;
  CHECK(sync.push(0, 5, 100, &dropped).empty());
  CHECK(sync.push(0, 4, 101, &dropped).empty());  // older than 5 on source 0
  CHECK(dropped.size() == 1);
  if (dropped.size() == 1) {
    CHECK(dropped[0].source == 0);
    CHECK(dropped[0].message.id == 101);
    CHECK(dropped[0].message.stamp == 4);
  }
  CHECK(sync.dropped() == (std::vector<std::uint64_t>{1, 0}));
  CHECK(sync.pending(0) == 1);
  // Still works: B(5) publishes (5,5) at once (span 0 is provably optimal).
  const auto sets = sync.push(1, 5, 102);
  CHECK(sets.size() == 1);
  if (sets.size() == 1) CHECK(sets[0][0].id == 100 && sets[0][1].id == 102);
  // After a publish the last stamp is still remembered: 4.5 < 5 on source 0 is out of order.
  dropped.clear();
  CHECK(sync.push(0, 4.5, 104, &dropped).empty());
  CHECK(dropped.size() == 1 && dropped[0].message.id == 104);
  CHECK(sync.dropped()[0] == 2);
}

TEST_CASE(DuplicateStampsAreFine) {
  ApproximateTimeSync sync(2, 10);
  std::vector<SyncDropped> dropped;
  std::vector<SyncSet> sets;
  std::uint64_t id = 0;
  for (int n = 0; n < 4; ++n)
    for (int s = 0; s < 2; ++s)
      for (const auto& set : sync.push(s, 1.0, id++, &dropped)) sets.push_back(set);
  // Four messages per source, all at t=1: sets of span 0, each message used at most once.
  std::set<std::uint64_t> used;
  for (const auto& set : sets)
    for (const auto& m : set) {
      CHECK(m.stamp == 1.0);
      CHECK(used.insert(m.id).second);
    }
  // Equal fronts: end = source 1 (ties go to the last), start = source 0, span 0, so each
  // pair is provably optimal and published at once.
  CHECK(sets.size() == 4);
  CHECK(dropped.empty());
  for (int s = 0; s < 2; ++s) CHECK(4 == sync.published() + sync.dropped()[s] + sync.pending(s));
}

TEST_CASE(QueueOverflowReportsTheDroppedMessage) {
  ApproximateTimeSync sync(2, 2);
  std::vector<SyncDropped> dropped;
  sync.push(0, 0, 10, &dropped);
  sync.push(0, 1, 11, &dropped);
  CHECK(dropped.empty());
  sync.push(0, 2, 12, &dropped);  // third message on a queue of 2: the oldest goes
  CHECK(dropped.size() == 1 && dropped[0].message.id == 10 && dropped[0].source == 0);
  CHECK(sync.pending(0) == 2);
  CHECK(sync.dropped() == (std::vector<std::uint64_t>{1, 0}));
}

TEST_CASE(ResetForgetsEverything) {
  ApproximateTimeSync sync(3, 4);
  for (int n = 0; n < 20; ++n) sync.push(n % 3, n * 0.37, n);
  sync.reset();
  CHECK(sync.published() == 0);
  for (int s = 0; s < 3; ++s) {
    CHECK(sync.dropped()[s] == 0);
    CHECK(sync.pending(s) == 0);
  }
  // The last stamps are forgotten too: an early stamp is accepted again.
  std::vector<SyncDropped> dropped;
  sync.push(0, 0.0, 1, &dropped);
  CHECK(dropped.empty());
  // And it behaves like a new one (ExactMatch with 3 sources).
  sync.push(1, 0.0, 2);
  const auto sets = sync.push(2, 0.0, 3);
  CHECK(sets.size() == 1);
}

TEST_CASE(BadArgumentsThrow) {
  const double inf = std::numeric_limits<double>::infinity();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS(ApproximateTimeSync(1));
  CHECK_THROWS(ApproximateTimeSync(0));
  CHECK_THROWS(ApproximateTimeSync(2, 0));
  CHECK_THROWS(ApproximateTimeSync(2, -3));
  CHECK_THROWS(ApproximateTimeSync(2, 10, -1.0));
  CHECK_THROWS(ApproximateTimeSync(2, 10, nan));
  CHECK_THROWS(ApproximateTimeSync(2, 10, inf, -0.5));
  CHECK_THROWS(ApproximateTimeSync(2, 10, inf, nan));
  CHECK_THROWS(ApproximateTimeSync(2, 10, inf, inf));
  CHECK_THROWS(ApproximateTimeSync(2, 10, inf, 0.1, {1.0}));
  CHECK_THROWS(ApproximateTimeSync(2, 10, inf, 0.1, {1.0, -1.0}));
  CHECK_THROWS(ApproximateTimeSync(2, 10, inf, 0.1, {1.0, nan}));
  CHECK_THROWS(ApproximateTimeSync(2, 10, inf, 0.1, {1.0, inf}));
  ApproximateTimeSync ok(2, 1, 0.0, 0.0, {0.0, 0.0});  // the extremes that are allowed
  CHECK(ok.n_sources() == 2 && ok.queue_size() == 1 && ok.max_interval() == 0.0);
  ApproximateTimeSync sync(3);
  CHECK_THROWS(sync.push(-1, 0.0, 0));
  CHECK_THROWS(sync.push(3, 0.0, 0));
  CHECK_THROWS(sync.push(0, nan, 0));
  CHECK_THROWS(sync.push(0, inf, 0));
  CHECK_THROWS(sync.push(0, -inf, 0));
  CHECK_THROWS(sync.pending(3));
  // A rejected push changes nothing.
  CHECK(sync.pending(0) == 0 && sync.dropped()[0] == 0);
  // The error text names the offending argument, each one.
  CHECK_THROWS_MSG(ApproximateTimeSync(1), "n_sources");
  CHECK_THROWS_MSG(ApproximateTimeSync(2, 0), "queue_size");
  CHECK_THROWS_MSG(ApproximateTimeSync(2, 10, -1.0), "max_interval");
  CHECK_THROWS_MSG(ApproximateTimeSync(2, 10, nan), "max_interval");
  CHECK_THROWS_MSG(ApproximateTimeSync(2, 10, inf, -0.5), "age_penalty");
  CHECK_THROWS_MSG(ApproximateTimeSync(2, 10, inf, inf), "age_penalty");
  CHECK_THROWS_MSG(ApproximateTimeSync(2, 10, inf, 0.1, {1.0}), "inter_message_lower_bound");
  CHECK_THROWS_MSG(ApproximateTimeSync(2, 10, inf, 0.1, {1.0, -1.0}),
                   "inter_message_lower_bound[1]");
  CHECK_THROWS_MSG(ApproximateTimeSync(3, 10, inf, 0.1, {nan, 0.0, 0.0}),
                   "inter_message_lower_bound[0]");
  CHECK_THROWS_MSG(sync.push(7, 0.0, 0), "source");
  CHECK_THROWS_MSG(sync.push(-1, 0.0, 0), "source");
  CHECK_THROWS_MSG(sync.push(0, nan, 0), "stamp");
  CHECK_THROWS_MSG(sync.push(0, -inf, 0), "stamp");
  CHECK_THROWS_MSG(sync.pending(-1), "source");
}

// ---------------------------------------------------------------- randomized properties

namespace {

struct Lcg {
  std::uint64_t s;
  std::uint64_t next() {
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    return s >> 33;
  }
  double uniform() { return static_cast<double>(next()) / static_cast<double>(1ULL << 31); }
};

}  // namespace

// Random interleavings of 2-5 sources with random gaps (some zero, some out of order): every
// message is used at most once, sets do not cross (per source, stamps and arrival order
// increase from set to set), spans respect max_interval, and every message is accounted for.
TEST_CASE(RandomStreamsKeepTheInvariants) {
  Lcg rng{12345};
  for (int trial = 0; trial < 400; ++trial) {
    const int k = 2 + static_cast<int>(rng.next() % 4);
    const int queue = 1 + static_cast<int>(rng.next() % 8);
    const double max_interval =
        rng.next() % 3 == 0 ? std::numeric_limits<double>::infinity() : rng.uniform() * 3;
    const double age = (rng.next() % 3) * 0.1;
    std::vector<double> bound(k);
    for (double& b : bound) b = rng.next() % 2 ? 0.0 : rng.uniform();
    ApproximateTimeSync sync(k, queue, max_interval, age, bound);
    std::vector<double> clock(k, 0.0);
    std::vector<std::uint64_t> pushed(k, 0);
    std::vector<int> source_of;
    std::vector<std::uint64_t> order_in_source;  // arrival rank within its source, by id
    std::set<std::uint64_t> used, dropped_ids;
    std::vector<SyncSet> all;
    std::vector<SyncDropped> dropped;
    const int n = 50 + static_cast<int>(rng.next() % 150);
    for (int id = 0; id < n; ++id) {
      const int s = static_cast<int>(rng.next() % k);
      const auto r = rng.next() % 10;
      double gap = r == 0 ? 0.0 : (r == 1 ? -rng.uniform() : rng.uniform() * 2);
      clock[s] += gap;
      source_of.push_back(s);
      order_in_source.push_back(pushed[s]++);
      for (auto& set : sync.push(s, clock[s], id, &dropped)) all.push_back(set);
    }
    bool ok = true;
    for (const auto& d : dropped) ok &= dropped_ids.insert(d.message.id).second;
    for (std::size_t m = 0; m < all.size(); ++m) {
      const SyncSet& set = all[m];
      ok &= static_cast<int>(set.size()) == k;
      double lo = set[0].stamp, hi = set[0].stamp;
      for (int s = 0; s < k; ++s) {
        ok &= source_of[set[s].id] == s;
        ok &= used.insert(set[s].id).second;
        ok &= dropped_ids.count(set[s].id) == 0;
        lo = std::min(lo, set[s].stamp);
        hi = std::max(hi, set[s].stamp);
        if (m > 0) {
          ok &= all[m - 1][s].stamp <= set[s].stamp;
          ok &= order_in_source[all[m - 1][s].id] < order_in_source[set[s].id];
        }
      }
      ok &= hi - lo <= max_interval;
    }
    ok &= sync.published() == all.size();
    for (int s = 0; s < k; ++s) {
      std::uint64_t d = 0;
      for (const auto& x : dropped) d += x.source == s;
      ok &= d == sync.dropped()[s];
      ok &= pushed[s] == sync.published() + sync.dropped()[s] + sync.pending(s);
      ok &= sync.pending(s) <= static_cast<std::size_t>(queue);
    }
    CHECK(ok);
    if (!ok) {
      std::cerr << "  trial " << trial << " k=" << k << " queue=" << queue << "\n";
      return;
    }
  }
}

// A long steady stream with jitter: the synchronizer keeps publishing (no stall), memory stays
// within the queues.
TEST_CASE(SteadyStreamsKeepPublishing) {
  Lcg rng{7};
  ApproximateTimeSync sync(3, 5);
  std::uint64_t id = 0;
  for (int frame = 0; frame < 2000; ++frame)
    for (int s = 0; s < 3; ++s) sync.push(s, frame * 0.1 + rng.uniform() * 0.01, id++);
  CHECK(sync.published() >= 1990);
  for (int s = 0; s < 3; ++s) CHECK(sync.pending(s) <= 5);
}

TEST_MAIN
