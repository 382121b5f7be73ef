// libFuzzer target: Layout (paper, aligned) and every Estimator method: random step /
// reset sequences with any ranges and motions, and any config; for method "map" also
// observe() with any beams between the steps.
// Motions of any size reach the core: beyond about 1e154, d*d overflows, and a NaN cast to
// an index would be out of bounds.
//
// Speed: building an estimator fills its SlotLookup (4096 angle bins, each against every
// unknown slot), which under the sanitizers and libFuzzer's comparison tracing took most of
// an input's time (~200 inputs/s). The estimator an input builds depends only on the
// arguments its first bytes read, so each distinct set of arguments is built once and kept
// never stepped; an input with known arguments steps a copy of it. A copy of a never-stepped
// estimator is the state a fresh construction gives, so every input behaves as it would
// alone (a saved crash replays the same), and the construction code still runs, under the
// same checks, for every new set of arguments.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "fuzz_input.hpp"
#include "hsr/estimator.hpp"
#include "hsr/estimator_map.hpp"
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

// The construction part of an input: the layout's and the estimator's arguments.
struct Params {
  double fov = 0;
  hsr::PlannerSpec planner;
  bool paper = false;
  bool custom = false;
  int method = 0;
  hsr::PaperConfig paper_config;
  hsr::ReprojectConfig reproject_config;
  hsr::InterpolateConfig interpolate_config;
  hsr::MapConfig map_config;
};

// Reads the construction part (in the order the corpus was written for).
Params read_params(hsr_fuzz::Input& in) {
  Params p;
  p.fov = (in.byte() & 1) ? in.real() : 60.0 + 15.0 * (in.byte() % 9);
  if (in.byte() & 1) {
    p.planner.n_total = in.in_range(-1, 64);
    p.planner.range_min = in.real();
    p.planner.range_max = in.real();
  }
  p.paper = in.byte() & 1;
  // Every method, each with any config of its own.
  p.custom = in.byte() & 1;
  p.method = in.byte() % 4;
  // Method 4 (map) shares method 3's byte values and takes one more byte, so that inputs
  // written before it existed read as they did.
  if (p.method == 3 && (in.byte() & 1)) p.method = 4;
  if (p.custom) {
    switch (p.method) {
      case 0:
        p.paper_config.back_init = in.real();
        p.paper_config.prior = in.real();
        break;
      case 1:
        p.reproject_config.max_age = in.in_range(-2, 200);
        p.reproject_config.max_points = in.in_range(-2, 5000);
        p.reproject_config.robot_radius = in.real();
        p.reproject_config.free_space_margin = in.real();
        p.reproject_config.prior = in.real();
        break;
      case 2:
        break;
      case 3:
        p.interpolate_config.prior = in.real();
        break;
      default: {
        hsr::MapConfig& c = p.map_config;
        c.cell_size = in.real();
        c.window = in.real();
        c.max_age = in.in_range(-2, 400);
        c.hit = in.real();
        c.miss = in.real();
        c.clamp = in.real();
        c.occupied = in.real();
        c.free = in.real();
        c.max_unknown = in.real();
        c.jump_distance = in.real();
        c.jump_angle = in.real();
        c.robot_radius = in.real();
        c.free_space_margin = in.real();
        c.prior = in.real();
      }
    }
  }
  return p;
}

// The arguments as bytes, the cache key: equal keys build equal estimators. Made from the
// values rather than the input's bytes, so the many byte strings that read as the same
// arguments (only one bit of a flag byte counts, ...) share one build.
std::string key_of(const Params& p) {
  std::string key;
  auto put = [&key](const auto& v) { key.append(reinterpret_cast<const char*>(&v), sizeof v); };
  put(p.fov);
  put(p.planner.n_total);
  put(p.planner.range_min);
  put(p.planner.range_max);
  put(p.paper);
  put(p.method);
  if (p.custom) {  // else the method's default config, the same for every key
    put(p.paper_config.back_init);
    put(p.paper_config.prior);
    put(p.reproject_config.max_age);
    put(p.reproject_config.max_points);
    put(p.reproject_config.robot_radius);
    put(p.reproject_config.free_space_margin);
    put(p.reproject_config.prior);
    put(p.interpolate_config.prior);
    const hsr::MapConfig& c = p.map_config;
    for (double v :
         {c.cell_size, c.window, c.hit, c.miss, c.clamp, c.occupied, c.free, c.max_unknown,
          c.jump_distance, c.jump_angle, c.robot_radius, c.free_space_margin, c.prior})
      put(v);
    put(c.max_age);
  }
  put(p.custom);
  return key;
}

// What a construction builds: nothing (the core refused its arguments), or the layout, its
// band and a maker of copies of the never-stepped estimator.
struct Built {
  std::optional<hsr::Layout> layout;
  hsr::PlannerSpec planner;
  std::function<std::unique_ptr<hsr::Estimator>()> fresh;
};

template <typename E, typename... Args>
std::function<std::unique_ptr<hsr::Estimator>()> maker(const Args&... args) {
  auto prototype = std::make_shared<const E>(args...);
  return [prototype] { return std::make_unique<E>(*prototype); };
}

Built build(const Params& p) {
  Built b;
  b.planner = p.planner;
  try {
    const hsr::Layout layout =
        p.paper ? hsr::Layout::paper(p.fov, p.planner) : hsr::Layout::aligned(p.fov, p.planner);
    switch (p.method) {
      case 0:
        b.fresh = maker<hsr::PaperEstimator>(layout, p.paper_config);
        break;
      case 1:
        b.fresh = maker<hsr::ReprojectEstimator>(layout, p.reproject_config);
        break;
      case 2:
        b.fresh = maker<hsr::NoneEstimator>(layout);
        break;
      case 3:
        b.fresh = maker<hsr::InterpolateEstimator>(layout, p.interpolate_config);
        break;
      default:
        b.fresh = maker<hsr::MapEstimator>(layout, p.map_config);
    }
    b.layout = layout;
  } catch (const std::invalid_argument&) {
    b.fresh = nullptr;
  }
  return b;
}

// Built estimators by key_of(arguments), cleared when full (an entry is ~40 KB).
constexpr std::size_t kCacheEntries = 1024;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static std::map<std::string, Built> cache;
  hsr_fuzz::Input in(data, size);
  const Params params = read_params(in);
  std::string key = key_of(params);
  auto hit = cache.find(key);
  if (hit == cache.end()) {
    if (cache.size() >= kCacheEntries) cache.clear();
    hit = cache.emplace(std::move(key), build(params)).first;
  }
  const Built& built = hit->second;
  if (!built.fresh) return 0;
  try {
    const hsr::Layout& layout = *built.layout;
    const hsr::PlannerSpec& planner = built.planner;
    std::unique_ptr<hsr::Estimator> e = built.fresh();
    const std::size_t n = static_cast<std::size_t>(layout.n_total());
    std::vector<float> y(n), out(n);
    std::vector<std::uint8_t> source(n);
    auto* map = dynamic_cast<hsr::MapEstimator*>(e.get());
    std::vector<double> angles;
    std::vector<float> ranges;
    while (!in.empty()) {
      const std::uint8_t op = in.byte();
      if (op % 8 == 0) {
        e->reset();
        continue;
      }
      if (map != nullptr && op % 8 == 1) {
        // Beams of any angle and range; a non-finite angle is refused and nothing is kept.
        const int nb = in.byte() % 64;
        angles.resize(nb);
        ranges.resize(nb);
        for (int i = 0; i < nb; ++i) {
          angles[i] = (in.byte() & 1) ? in.real() : (static_cast<double>(in.byte()) - 128) / 40.0;
          ranges[i] = (in.byte() & 1) ? in.real32() : static_cast<float>(in.byte()) / 50.0f;
        }
        try {
          map->observe(angles.data(), ranges.data(), nb);
        } catch (const std::invalid_argument&) {
        }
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
            source[i] >= hsr::kSourceCount) {
          __builtin_trap();
        }
      }
    }
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
