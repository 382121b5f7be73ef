#pragma once
// The memoryless baselines of the ablation (docs/results/ablation): what the planner sees without
// the paper's estimation.
//   none        every slot not measured now reads range_max ("nothing there"), source kPrior
//   interpolate every slot not measured now is interpolated circularly between the measured
//               ones (kInterpolated); nothing measured: the prior everywhere (kPrior)
#include <limits>

#include "hsr/estimator.hpp"

namespace hsr {

struct NoneConfig {  // nothing to set: the reading is the band's range_max
  void validate(const PlannerSpec&) const {}
};

struct InterpolateConfig {
  // The value of every slot when none is measured (NaN: range_max), m.
  double prior = std::numeric_limits<double>::quiet_NaN();
  void validate(const PlannerSpec& band) const { check_prior(prior, band); }
};

class NoneEstimator : public Estimator {
 public:
  explicit NoneEstimator(const Layout& layout, const NoneConfig& config = {});
  Method method() const override { return Method::None; }
  const NoneConfig& config() const { return config_; }

 private:
  void estimate(const Motion& motion, float* out, std::uint8_t* source) override;
  NoneConfig config_;
};

class InterpolateEstimator : public Estimator {
 public:
  explicit InterpolateEstimator(const Layout& layout, const InterpolateConfig& config = {});
  Method method() const override { return Method::Interpolate; }
  const InterpolateConfig& config() const { return config_; }

 private:
  // Nothing to add: the shared finish interpolates from the measured slots.
  void estimate(const Motion&, float*, std::uint8_t*) override {}
  InterpolateConfig config_;
};

}  // namespace hsr
