// hsr._core._bench (not public API; core.cpp makes the submodule): what belongs to no
// stage, the CPU's own arithmetic peak, for tools/bench_train.py's floor. The homogenizer's
// baselines (classic_loop, pool_overhead) are bound beside it from homogenize.cpp.
#include <chrono>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>

#include "common.hpp"

#if (defined(__x86_64__) || defined(__i386__)) && defined(__GNUC__)
#include <immintrin.h>
#define HSR_BENCH_FMA 1
#endif

namespace hsr::py_bind {
namespace {

constexpr int kChains = 12;  // independent FMA chains (see fma_chains)

#ifdef HSR_BENCH_FMA
// kChains independent chains of 8-lane fused multiply-adds, x <- x * b + c: enough chains to
// cover the FMA units' latency (4 cycles, 2 units on current x86 cores), so the loop runs at
// the units' throughput. b and c come in at run time so nothing folds; with b = c = 1 every
// lane counts up by one per iteration, exactly while below 2^24 (the checksum).
__attribute__((target("avx2,fma"))) double fma_chains(std::int64_t iterations, float b, float c) {
  __m256 x[kChains];
  for (int i = 0; i < kChains; ++i) x[i] = _mm256_set1_ps(static_cast<float>(i));
  const __m256 vb = _mm256_set1_ps(b), vc = _mm256_set1_ps(c);
  for (std::int64_t n = 0; n < iterations; ++n) {
#pragma GCC unroll 12
    for (int i = 0; i < kChains; ++i) x[i] = _mm256_fmadd_ps(x[i], vb, vc);
  }
  double sum = 0.0;
  alignas(32) float lanes[8];
  for (int i = 0; i < kChains; ++i) {
    _mm256_store_ps(lanes, x[i]);
    for (float v : lanes) sum += v;
  }
  return sum;
}
#endif

// (multiply-adds per second, checksum) of `iterations` rounds of kChains x 8 float FMAs on
// one thread: the core's peak single-precision rate, the bound no matrix product passes.
std::pair<double, double> multiply_add_peak(std::int64_t iterations) {
  if (iterations < 1 || iterations > (std::int64_t{1} << 24) - kChains)
    throw py::value_error("iterations must be in [1, 2**24 - 12] (the checksum stays exact), got " +
                          std::to_string(iterations));
#ifdef HSR_BENCH_FMA
  if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma"))
    throw std::runtime_error("multiply_add_peak needs a CPU with AVX2 and FMA");
  volatile float one = 1.0f;  // opaque to the optimizer
  py::gil_scoped_release release;
  const auto t0 = std::chrono::steady_clock::now();
  const double sum = fma_chains(iterations, one, one);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return {static_cast<double>(iterations) * kChains * 8 / s, sum};
#else
  throw std::runtime_error("multiply_add_peak is implemented for x86-64 (AVX2 and FMA) only");
#endif
}

}  // namespace

void init_bench(py::module_& bench) {
  bench.def("multiply_add_peak", &multiply_add_peak, py::arg("iterations"),
            "(float multiply-adds per second, checksum) of iterations x 96 fused multiply-adds "
            "in 12 independent AVX2 chains on one thread: the core's peak rate. The checksum "
            "is sum over chains i and lanes of (i + iterations).");
}

}  // namespace hsr::py_bind
