#pragma once
// Helpers shared by the estimator tests: the non-finite ranges of the intake contract and one
// step of an estimator, its output returned by value.
#include <cstdint>
#include <limits>
#include <vector>

#include "hsr/estimator.hpp"

namespace estimator_test {

const float kNaN = std::numeric_limits<float>::quiet_NaN();
const float kInf = std::numeric_limits<float>::infinity();

struct Out {
  std::vector<float> r;
  std::vector<std::uint8_t> src;
};

inline Out step(hsr::Estimator& e, const std::vector<float>& y, double dx, double dy, double dth) {
  Out o{std::vector<float>(y.size()), std::vector<std::uint8_t>(y.size())};
  e.step(y.data(), dx, dy, dth, o.r.data(), o.src.data());
  return o;
}

}  // namespace estimator_test
