// libFuzzer target: Layout (paper, aligned) and every Estimator method: random step /
// reset sequences with any ranges and motions, and any config.
// Motions of any size reach the core (issue 16: the paper estimator used to segfault beyond
// about 1e154, when d*d overflowed and NaN was cast to an index).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <vector>

#include "fuzz_input.hpp"
#include "hsr/estimator.hpp"
#include "hsr/estimator_memoryless.hpp"
#include "hsr/estimator_paper.hpp"
#include "hsr/estimator_reproject.hpp"

namespace {

double motion(hsr_fuzz::Input& in) {
  // Often no motion at all on an axis, so single huge components are reached quickly.
  const std::uint8_t k = in.byte();
  double d = (k % 3 == 0)   ? 0.0
             : (k % 3 == 1) ? static_cast<double>(in.raw<std::int8_t>()) / 100.0
                            : in.real();
  return d;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  hsr_fuzz::Input in(data, size);
  try {
    const double fov = (in.byte() & 1) ? in.real() : 60.0 + 15.0 * (in.byte() % 9);
    hsr::PlannerSpec planner;
    if (in.byte() & 1) {
      planner.n_total = in.in_range(-1, 64);
      planner.range_min = in.real();
      planner.range_max = in.real();
    }
    const hsr::Layout layout =
        (in.byte() & 1) ? hsr::Layout::paper(fov, planner) : hsr::Layout::aligned(fov, planner);
    // Every method, each with any config of its own.
    const bool custom = in.byte() & 1;
    std::unique_ptr<hsr::Estimator> e;
    switch (in.byte() % 4) {
      case 0: {
        hsr::PaperConfig c;
        if (custom) {
          c.back_init = in.real();
          c.prior = in.real();
        }
        e = std::make_unique<hsr::PaperEstimator>(layout, c);
        break;
      }
      case 1: {
        hsr::ReprojectConfig c;
        if (custom) {
          c.max_age = in.in_range(-2, 200);
          c.max_points = in.in_range(-2, 5000);
          c.robot_radius = in.real();
          c.free_space_margin = in.real();
          c.prior = in.real();
        }
        e = std::make_unique<hsr::ReprojectEstimator>(layout, c);
        break;
      }
      case 2:
        e = std::make_unique<hsr::NoneEstimator>(layout);
        break;
      default: {
        hsr::InterpolateConfig c;
        if (custom) c.prior = in.real();
        e = std::make_unique<hsr::InterpolateEstimator>(layout, c);
      }
    }
    const std::size_t n = static_cast<std::size_t>(layout.n_total());
    std::vector<float> y(n), out(n);
    std::vector<std::uint8_t> source(n);
    while (!in.empty()) {
      if (in.byte() % 8 == 0) {
        e->reset();
        continue;
      }
      // Mostly what Layout::sort gives (NaN in the slots the camera cannot see), sometimes
      // anything.
      const bool sorted = in.byte() & 1;
      for (std::size_t i = 0; i < n; ++i) {
        if (sorted && !layout.is_known(static_cast<int>(i))) {
          y[i] = std::numeric_limits<float>::quiet_NaN();
        } else {
          y[i] = (in.byte() & 1) ? in.real32() : static_cast<float>(in.byte()) / 50.0f;
        }
      }
      const double dx = motion(in), dy = motion(in), dth = motion(in);
      e->step(y.data(), dx, dy, dth, out.data(), source.data());
      for (std::size_t i = 0; i < n; ++i) {
        // every slot is filled: inside the band, with a known source code
        if (!(out[i] >= static_cast<float>(planner.range_min) &&
              out[i] <= static_cast<float>(planner.range_max)) ||
            source[i] > hsr::kPrior) {
          __builtin_trap();
        }
      }
    }
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
