#pragma once
// Method "paper": the paper's Algorithms 1-3 (Section IV), with the previous step's full
// output Y' as the only memory (docs/method.md, "Estimation").
#include <limits>
#include <vector>

#include "hsr/estimator.hpp"

namespace hsr {

struct PaperConfig {
  // Alg. 3's initial back value, a collision-free distance in the band (m).
  double back_init = 3.0;
  // The value of a slot when nothing at all is known (NaN: range_max), m.
  double prior = std::numeric_limits<double>::quiet_NaN();
  // std::invalid_argument naming the field unless back_init lies in the band and the prior
  // is NaN or in it.
  void validate(const PlannerSpec& band) const;
};

// The slots Alg. 3 estimates: the (up to) four unknown slots nearest the back, ascending. For
// the paper's 24-slot layouts these are slots 10-13.
std::vector<int> back_slots(const Layout& layout);

class PaperEstimator : public Estimator {
 public:
  explicit PaperEstimator(const Layout& layout, const PaperConfig& config = {});
  Method method() const override { return Method::Paper; }
  void reset() override;
  const PaperConfig& config() const { return config_; }
  const std::vector<int>& back_slots() const { return back_slots_; }

 private:
  void estimate(const Motion& motion, float* out, std::uint8_t* source) override;
  void remember(const float* out) override;

  PaperConfig config_;
  SlotLookup lookup_;
  std::vector<int> back_slots_;
  std::vector<bool> is_back_;
  bool has_memory_ = false;
  std::vector<float> previous_;  // Y', the previous full output
};

}  // namespace hsr
