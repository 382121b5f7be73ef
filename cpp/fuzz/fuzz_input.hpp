// Turns a fuzzer's byte string into the typed arguments of the core's entry points. Values
// are drawn raw (any bit pattern: NaN, inf, subnormals, huge) or from a table of extremes,
// so mutations reach both the checks and the arithmetic behind them.
#pragma once
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>

namespace hsr_fuzz {

class Input {
 public:
  Input(const std::uint8_t* data, std::size_t size) : p_(data), n_(size) {}

  bool empty() const { return n_ == 0; }

  std::uint8_t byte() {
    if (n_ == 0) return 0;
    --n_;
    return *p_++;
  }

  template <typename T>
  T raw() {
    T v{};
    unsigned char buf[sizeof(T)] = {};
    for (std::size_t i = 0; i < sizeof(T); ++i) buf[i] = byte();
    std::memcpy(&v, buf, sizeof(T));
    return v;
  }

  // A double: one byte picks raw bits, a small "sane" value, or an extreme.
  double real() {
    static constexpr double kInf = std::numeric_limits<double>::infinity();
    static const double kExtremes[] = {0.0,
                                       -0.0,
                                       1.0,
                                       -1.0,
                                       0.5,
                                       3.5,
                                       1e-300,
                                       5e-324,
                                       1e154,
                                       -1e154,
                                       1e300,
                                       -1e300,
                                       std::numeric_limits<double>::max(),
                                       kInf,
                                       -kInf,
                                       std::numeric_limits<double>::quiet_NaN(),
                                       3.14159265358979,
                                       6.28318530717959,
                                       2147483648.0,
                                       -2147483649.0};
    const std::uint8_t k = byte();
    if (k < 96) return raw<double>();
    if (k < 192) return (static_cast<double>(raw<std::int16_t>()) / 1024.0);  // [-32, 32]
    return kExtremes[k % (sizeof(kExtremes) / sizeof(kExtremes[0]))];
  }

  float real32() { return static_cast<float>(real()); }  // out of range: +-inf (IEEE)

  // A value of T: raw bits for an integer type (a double out of its range cannot be cast),
  // real() otherwise.
  template <typename T>
  T value() {
    if constexpr (std::is_integral_v<T>) {
      return raw<T>();
    } else {
      return static_cast<T>(real());
    }
  }

  // An int in [lo, hi].
  int in_range(int lo, int hi) {
    const std::uint32_t span = static_cast<std::uint32_t>(hi - lo) + 1u;
    return lo + static_cast<int>(raw<std::uint32_t>() % span);
  }

 private:
  const std::uint8_t* p_;
  std::size_t n_;
};

}  // namespace hsr_fuzz
