#include "hsr/estimator_memoryless.hpp"

namespace hsr {

// The prior is range_max: with every unmeasured slot set here, the shared interpolation has
// nothing left to fill, and a step with nothing measured reads range_max everywhere too.
NoneEstimator::NoneEstimator(const Layout& layout, const NoneConfig& config)
    : Estimator(layout, layout.planner().range_max), config_(config) {}

void NoneEstimator::estimate(const Motion&, float* out, std::uint8_t* source) {
  for (int s = 0; s < layout().n_total(); ++s) {
    if (source[s] == kMeasured) continue;
    out[s] = prior();
    source[s] = kPrior;
  }
}

InterpolateEstimator::InterpolateEstimator(const Layout& layout, const InterpolateConfig& config)
    : Estimator(layout, config.prior), config_(config) {}

}  // namespace hsr
