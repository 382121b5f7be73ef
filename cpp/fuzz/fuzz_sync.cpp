// libFuzzer target: ApproximateTimeSync with any construction and push sequence. Checks the
// policy's guarantees on every published set: one message per source, span within
// max_interval, every message used at most once, sets never cross.
#include <cmath>
#include <cstdint>
#include <set>
#include <stdexcept>
#include <vector>

#include "fuzz_input.hpp"
#include "hsr/sync.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  hsr_fuzz::Input in(data, size);
  try {
    const int n = in.in_range(-1, 5);
    const int q = in.in_range(-1, 12);
    const double max_interval = (in.byte() & 1) ? in.real() : std::fabs(in.real());
    const double age_penalty = in.real();
    std::vector<double> bounds;
    if (in.byte() & 1) {
      const int k = in.in_range(0, 6);
      for (int i = 0; i < k; ++i) bounds.push_back(in.real());
    }
    hsr::ApproximateTimeSync s(n, q, max_interval, age_penalty, bounds);
    std::set<std::uint64_t> used;
    std::vector<double> last(static_cast<std::size_t>(s.n_sources()), -INFINITY);
    std::uint64_t id = 0;
    double t = 0.0;
    while (!in.empty()) {
      const std::uint8_t op = in.byte();
      if (op % 16 == 0) {
        s.reset();
        used.clear();
        last.assign(last.size(), -INFINITY);
        continue;
      }
      // stamps mostly increase a little; sometimes anything at all
      t = (op & 0x80) ? in.real() : t + std::fabs(static_cast<double>(in.byte())) / 100.0;
      const int source = in.in_range(-1, s.n_sources());
      try {
        for (const auto& set : s.push(source, t, id++)) {
          if (static_cast<int>(set.size()) != s.n_sources()) __builtin_trap();
          double lo = INFINITY, hi = -INFINITY;
          for (std::size_t i = 0; i < set.size(); ++i) {
            lo = std::fmin(lo, set[i].stamp);
            hi = std::fmax(hi, set[i].stamp);
            if (!used.insert(set[i].id).second) __builtin_trap();
            if (set[i].stamp < last[i]) __builtin_trap();
            last[i] = set[i].stamp;
          }
          if (hi - lo > s.max_interval()) __builtin_trap();
        }
      } catch (const std::invalid_argument&) {
        // a bad source or stamp: documented, the synchronizer stays usable
      }
    }
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
