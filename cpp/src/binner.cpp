#include "hsr/binner.hpp"

namespace hsr::detail {

double aperture_in_beams(const Homogenizer& h) {
  const double a = h.options().aperture / h.spec().angle_increment();
  return a < 0.5 ? a : 2.0;
}

std::vector<unsigned char> unseen_beams(const Homogenizer& h, double lo, double hi) {
  const int n = h.spec().n_beams();
  const double a = std::min(0.5, aperture_in_beams(h));
  const double turn = kTwoPi / h.spec().angle_increment();
  std::vector<unsigned char> unseen(n, 1);
  if (!(lo <= hi)) return unseen;  // nothing seen (NaN: no finite point)
  for (int i = 0; i < n; ++i) {
    double seen = 0.0;
    for (double shift : {-turn, 0.0, turn}) {
      const double c = i + 0.5;
      seen += std::max(0.0, std::min(hi + shift, c + a) - std::max(lo + shift, c - a));
    }
    unseen[i] = seen < a + kHalfTie;  // a is half the aperture's width
  }
  return unseen;
}

void finish(const Homogenizer& h, const std::vector<unsigned char>* unseen, float* out) {
  const int n = h.spec().n_beams();
  if (h.options().min_depth)
    for (int i = 0; i < n; ++i)
      if (out[i] == kTooCloseValue) out[i] = -std::numeric_limits<float>::infinity();
  if (unseen != nullptr)
    for (int i = 0; i < n; ++i)
      if ((*unseen)[i]) out[i] = std::numeric_limits<float>::quiet_NaN();
}

template <typename T>
T squared_threshold(T r, bool above) {
  constexpr T kInf = std::numeric_limits<T>::infinity();
  if (!(r > T(0))) return above ? T(0) : (r == T(0) ? T(0) : -kInf);
  if (r == kInf) return kInf;
  T s = r * r;
  if (above) {
    while (s > T(0) && std::sqrt(std::nextafter(s, T(0))) >= r) s = std::nextafter(s, T(0));
    while (std::sqrt(s) < r) s = std::nextafter(s, kInf);
  } else {
    while (s < kInf && std::sqrt(std::nextafter(s, kInf)) <= r) s = std::nextafter(s, kInf);
    while (s > T(0) && std::sqrt(s) > r) s = std::nextafter(s, T(0));
  }
  return s;
}

template float squared_threshold<float>(float, bool);
template double squared_threshold<double>(double, bool);

}  // namespace hsr::detail
