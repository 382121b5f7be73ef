#pragma once
// The point kernel of homogenization, shared by the cloud path (Homogenizer::homogenize) and the
// depth path's exact kernel: the per-call binning constants, the branch-free classification of a
// chunk of points, the scatter into beams, the AVX2 dispatch and the per-thread bins. Internal to
// the core (namespace hsr::detail); docs/method.md, "Precision and the fast angle" and "Speed".
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <type_traits>
#include <vector>

#include "hsr/homogenize.hpp"
#include "hsr/thread_pool.hpp"

#if (defined(__x86_64__) || defined(__i386__)) && defined(__GNUC__)
#define HSR_DISPATCH_AVX2 1
#include <immintrin.h>
#endif

namespace hsr::detail {

// Points are processed in chunks: a branch-free, vectorizable pass computes each point's beam
// and range into small buffers, then a scalar pass scatters them into the beams. The scatter
// (a min into one of n beams) cannot be vectorized; the pass before it carries the cost.
constexpr int kChunk = 256;
constexpr std::int32_t kDrop = -1;   // filtered out, or outside every beam
constexpr std::int32_t kExact = -2;  // too close to a bin edge for the fast angle: redo exactly
constexpr std::int32_t kSplat = -3;  // depth footprint may cross a bin edge: splat it exactly
// Below this many points per task, waking a pool worker costs more than it saves.
constexpr Eigen::Index kMinPointsPerThread = 16384;

// atan(q) for q in [0, 1]; odd polynomial fitted in the minimax sense, |error| < 2.5e-7 rad.
template <typename T>
inline T atan01(T q) {
  const T s = q * q;
  return q * (T(0.99999611) +
              s * (T(-0.33317368) +
                   s * (T(0.19807815) +
                        s * (T(-0.13233337) +
                             s * (T(0.07962356) + s * (T(-0.03360411) + s * T(0.00681175)))))));
}

// The aperture's half-width in beams, or 2 (never reached: |frac - 1/2| <= 1/2) for the
// whole bin.
double aperture_in_beams(const Homogenizer& h);

// The per-call constants of binning, in the compute precision T.
template <typename T>
struct Binner {
  const Homogenizer* h;
  const ScanSpec* spec;
  T R[9], t[3];
  T zmin, zmax, rmin, rmax;
  T start, inv_inc;
  // The fast angle is trusted only this far (in units of beams) from a bin edge or an aperture
  // boundary; its error is the polynomial's plus a few roundings of values up to 2*pi, well
  // under this margin.
  T margin;
  T ap;  // aperture_in_beams
  std::int32_t n;
  bool full;

  Binner(const Homogenizer& hom) : h(&hom), spec(&hom.spec()) {
    const Eigen::Matrix4d& E = hom.extrinsic();
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) R[3 * i + j] = static_cast<T>(E(i, j));
      t[i] = static_cast<T>(E(i, 3));
    }
    zmin = static_cast<T>(hom.min_height());
    zmax = static_cast<T>(hom.max_height());
    rmin = static_cast<T>(spec->range_min());
    rmax = static_cast<T>(spec->range_max());
    const double inc = spec->angle_increment();
    double s = std::remainder(spec->angle_min() - 0.5 * inc, kTwoPi);  // in [-pi, pi]
    if (s >= kPi) s -= kTwoPi;
    start = static_cast<T>(s);
    inv_inc = static_cast<T>(1.0 / inc);
    margin = static_cast<T>((std::is_same<T, float>::value ? 1e-5 : 1e-6) / inc);
    ap = static_cast<T>(aperture_in_beams(hom));
    n = spec->n_beams();
    full = spec->full_circle();
  }

  // The vectorizable kernel. X, Y, Z: robot-frame points; hw (footprint only): the
  // footprint's half-width numerator in beams times metres (divided by r here); tc (kTooClose
  // only): 1 for a too-close point, else 0. Writes a beam index or a code, and the range
  // (kTooCloseValue for a too-close point); with ext, folds the finite points' positions (in
  // beams from the first edge) into ext[0] = min and ext[1] = min of the negation. Two loops,
  // no calls, no short-circuits, selects on T only: shaped for the auto-vectorizer. kFloor:
  // std::floor vectorizes (SSE4.1 and up); else the truncating cast does (f >= 0 here, so
  // both are floor).
  template <bool kFootprint, bool kFloor, bool kTooClose>
  void classify(int m, const T* __restrict X, const T* __restrict Y, const T* __restrict Z,
                const T* __restrict hw, const T* __restrict tc, std::int32_t* __restrict idx,
                T* __restrict r, float* ext = nullptr) const {
    constexpr T kPiT = T(kPi), kHalfPiT = T(kPi / 2), kTwoPiT = T(kTwoPi);
    constexpr T kMaxT = std::numeric_limits<T>::max();
    const T zlo = zmin, zhi = zmax, rlo = rmin, rhi = rmax, s0 = start, ii = inv_inc;
    const T nf = static_cast<T>(n), lastf = static_cast<T>(full ? n - 1 : kDrop);
    const T nearf = static_cast<T>(kFootprint ? kSplat : kExact), dropf = T(kDrop);
    const T turn = kTwoPiT * ii;  // a full turn, in beams: the wrap point is an edge too
    const T apw = ap;
    alignas(64) T F[kChunk];
    for (int j = 0; j < m; ++j) {
      const T x = X[j], y = Y[j];
      r[j] = std::sqrt(x * x + y * y);
      const T ax = std::abs(x), ay = std::abs(y);
      const T hi = ax > ay ? ax : ay, lo = ax > ay ? ay : ax;
      T a = atan01(lo / hi);  // 0/0 = NaN at the origin: caught by `sane`, redone exactly
      a = (ay > ax) ? kHalfPiT - a : a;
      a = (x < T(0)) ? kPiT - a : a;
      a = (y < T(0)) ? -a : a;
      T off = a - s0;
      off = (off < T(0)) ? off + kTwoPiT : off;
      off = (off >= kTwoPiT) ? off - kTwoPiT : off;
      F[j] = off * ii;  // position in beams from the first beam's lower edge
    }
    if (ext != nullptr) {
      T lo = static_cast<T>(ext[0]), nhi = static_cast<T>(ext[1]);
      for (int j = 0; j < m; ++j) {  // NaN (a non-finite point) compares false: skipped
        lo = F[j] < lo ? F[j] : lo;
        nhi = -F[j] < nhi ? -F[j] : nhi;
      }
      ext[0] = static_cast<float>(lo);
      ext[1] = static_cast<float>(nhi);
    }
    for (int j = 0; j < m; ++j) {
      const T z = Z[j], rr = r[j];
      T f = F[j];
      const bool sane = (f >= T(0)) & (f < T(16777216));  // false for NaN; keeps casts defined
      f = sane ? f : T(0.5);
      T kf;
      if constexpr (kFloor) {
        kf = std::floor(f);
      } else {
        kf = static_cast<T>(static_cast<std::int32_t>(f));
      }
      const T frac = f - kf;
      T band = margin;
      if constexpr (kFootprint) band += hw[j] / rr;
      const T dc = std::abs(frac - T(0.5));  // from the beam's centre, in beams
      T code = (kf < nf) ? kf : lastf;
      code = (dc <= apw) ? code : dropf;
      code = (sane & (frac >= band) & (frac <= T(1) - band) & (f <= turn - band) &
              (std::abs(dc - apw) >= band))
                 ? code
                 : nearf;
      const bool height = (z >= zlo) & (z <= zhi) & (std::abs(z) <= kMaxT);
      const bool range = (rr >= rlo) & (rr <= rhi);
      if constexpr (kTooClose) {
        const bool close = tc[j] != T(0);
        code = (height & (range | close)) ? code : dropf;
        r[j] = close ? T(kTooCloseValue) : rr;
      } else {
        code = (height & range) ? code : dropf;
      }
      idx[j] = static_cast<std::int32_t>(code);
    }
  }

  void transform(int m, const T* __restrict x, const T* __restrict y, const T* __restrict z,
                 T* __restrict X, T* __restrict Y, T* __restrict Z) const {
    for (int j = 0; j < m; ++j) {
      X[j] = R[0] * x[j] + R[1] * y[j] + R[2] * z[j] + t[0];
      Y[j] = R[3] * x[j] + R[4] * y[j] + R[5] * z[j] + t[1];
      Z[j] = R[6] * x[j] + R[7] * y[j] + R[8] * z[j] + t[2];
    }
  }

  // The reference definition, in double precision.
  int exact_beam(T x, T y) const {
    return h->beam_index(std::atan2(static_cast<double>(y), static_cast<double>(x)));
  }

  static void keep_min(float* bins, int b, double r) {
    const float v = static_cast<float>(r);
    if (v < bins[b]) bins[b] = v;
  }

  // Neighbouring points (a row of an image) mostly share a beam, so a running min is written
  // when the beam changes, instead of a load-min-store chain through memory for every point;
  // within a run, eight points at a time go through a min tree, not a chain of dependent
  // mins. Points classified near an edge (code < kDrop) go one by one to special(j, bins).
  // A run of dropped points (cur == kDrop) is folded the same way and never written.
  template <typename Special>
  void scatter(int m, const std::int32_t* idx, const T* r, float* bins,
               const Special& special) const {
    std::int32_t cur = kDrop;
    T best = std::numeric_limits<T>::infinity();
    int j = 0;
    while (j < m) {
      // Eight points in the current beam: a min tree instead of a chain of eight dependent mins.
      if (j + 8 <= m) {
        const std::int32_t* q = idx + j;
        if (((q[0] == cur) & (q[1] == cur) & (q[2] == cur) & (q[3] == cur) & (q[4] == cur) &
             (q[5] == cur) & (q[6] == cur) & (q[7] == cur))) {
          const T* p = r + j;
          const T a0 = p[0] < p[1] ? p[0] : p[1], a1 = p[2] < p[3] ? p[2] : p[3];
          const T a2 = p[4] < p[5] ? p[4] : p[5], a3 = p[6] < p[7] ? p[6] : p[7];
          const T b0 = a0 < a1 ? a0 : a1, b1 = a2 < a3 ? a2 : a3;
          const T c = b0 < b1 ? b0 : b1;
          best = c < best ? c : best;
          j += 8;
          continue;
        }
      }
      const std::int32_t b = idx[j];
      if (b < kDrop) {
        special(j, bins);
      } else if (b != cur) {
        if (cur >= 0) keep_min(bins, cur, best);
        cur = b;
        best = r[j];
      } else {
        best = r[j] < best ? r[j] : best;
      }
      ++j;
    }
    if (cur >= 0) keep_min(bins, cur, best);
  }

  void scatter(int m, const std::int32_t* idx, const T* r, const T* X, const T* Y,
               float* bins) const {
    auto special = [&](int j, float* out) {
      const int b = exact_beam(X[j], Y[j]);
      if (b >= 0) keep_min(out, b, r[j]);
    };
    if constexpr (std::is_same<T, float>::value) {
      if (scatter_span(m, idx, r, bins, special)) return;
    }
    scatter(m, idx, r, bins, special);
  }

  // The scatter for a chunk whose beams span at most kSpan consecutive indices (a row of a
  // camera's cloud over a coarse spec): per beam, a masked minimum over the whole chunk, in
  // vector lanes. The ranges of kept points are non-negative floats (or kTooCloseValue),
  // whose bit patterns order as their values do: an integer minimum, which vectorizes where
  // a float one does not (without fast-math). Points near an edge go to special, one by one.
  // False (nothing done): the span is wider.
  template <typename Special>
  bool scatter_span(int m, const std::int32_t* __restrict idx, const float* __restrict r,
                    float* bins, const Special& special) const {
    constexpr int kSpan = 8;
    constexpr std::int32_t kNone = std::numeric_limits<std::int32_t>::max();
    // Written as the vectorizer accepts them: the codes (negative) are huge as unsigned, so
    // the unsigned minimum is the lowest beam; the select is a bit mask.
    std::uint32_t ulo = std::numeric_limits<std::uint32_t>::max();
    std::int32_t hi = kDrop, nspecial = 0;
    for (int j = 0; j < m; ++j) {
      const std::int32_t b = idx[j];
      const std::uint32_t ub = static_cast<std::uint32_t>(b);
      ulo = ub < ulo ? ub : ulo;
      hi = b > hi ? b : hi;
      nspecial += b < kDrop;
    }
    const std::int32_t lo = static_cast<std::int32_t>(std::min<std::uint32_t>(ulo, kNone));
    if (hi >= 0 && hi - lo >= kSpan) return false;
    if (hi >= 0) {
      for (std::int32_t b = lo; b <= hi; ++b) {
        std::int32_t best = kNone;
        for (int j = 0; j < m; ++j) {
          std::int32_t w;
          std::memcpy(&w, r + j, sizeof w);
          const std::int32_t mask = -static_cast<std::int32_t>(idx[j] == b);
          best = std::min(best, (w & mask) | (kNone & ~mask));
        }
        if (best != kNone) {
          float v;
          std::memcpy(&v, &best, sizeof v);
          keep_min(bins, b, v);
        }
      }
    }
    for (int j = 0; nspecial > 0 && j < m; ++j)
      if (idx[j] < kDrop) special(j, bins), --nspecial;
    return true;
  }
};

// Runtime dispatch: f(simd) runs inside an AVX2 build of itself where the CPU has AVX2
// (simd = std::true_type: the kernels use instructions up to AVX2) and in the baseline build
// (SSE2 on x86-64) elsewhere. `flatten` inlines f and all it calls into the AVX2 function so
// that they are compiled for it. Both builds compute the same values (no FMA contraction).
#ifdef HSR_DISPATCH_AVX2
template <typename F>
__attribute__((target("avx2"), flatten)) void run_avx2(const F& f) {
  f(std::true_type{});
}
// HSR_NO_AVX2=1 in the environment forces the baseline build (the tests run both).
inline bool cpu_has_avx2() {
  static const bool has = __builtin_cpu_supports("avx2") && !std::getenv("HSR_NO_AVX2");
  return has;
}
#endif

template <typename F>
void run_dispatched(const F& f) {
#ifdef HSR_DISPATCH_AVX2
  if (cpu_has_avx2()) return run_avx2(f);
#endif
  f(std::false_type{});
}

// Runs body(begin, end, bins) over [0, n) split into tasks on the persistent pool, each with
// its own bins, and merges by min: the result is identical to one thread since min is exact
// and associative.
template <typename Body>
void parallel_bins(Eigen::Index n, Eigen::Index min_per_thread, int n_threads, int n_beams,
                   float* out, const Body& body) {
  std::fill(out, out + n_beams, std::numeric_limits<float>::infinity());
  const Eigen::Index by_size =
      std::max<Eigen::Index>(1, n / std::max<Eigen::Index>(1, min_per_thread));
  const int workers = static_cast<int>(std::min<Eigen::Index>(n_threads, by_size));
  if (workers <= 1) {
    body(Eigen::Index(0), n, out);
    return;
  }
  std::vector<std::vector<float>> partial(
      workers, std::vector<float>(n_beams, std::numeric_limits<float>::infinity()));
  const Eigen::Index step = (n + workers - 1) / workers;
  parallel_for(workers, [&](int w) {
    const Eigen::Index b = std::min(n, w * step), e = std::min(n, (w + 1) * step);
    body(b, e, partial[w].data());
  });
  for (const auto& p : partial)
    for (int i = 0; i < n_beams; ++i) out[i] = std::min(out[i], p[i]);
}

template <typename T>
using Compute = std::conditional_t<std::is_same<T, double>::value, double, float>;

// Beams not mostly inside the view [lo, hi] (in beams from the first bin edge, lo <= hi):
// a beam is seen only where more than half of its aperture (its bin for the whole-bin
// default) overlaps the view, trying the view shifted by a turn either way for views that
// wrap. Exactly half is unseen: a beam centred on the view's edge (the aligned layout's beams
// at +-45 degrees on a 90-degree camera), whose measured half-aperture made policies learn
// slower (docs/results/ablation/half_seen/). kHalfTie absorbs the rounding of atan2/remainder
// in the edges, which would otherwise decide such ties either way (camera150's two edges).
constexpr double kHalfTie = 1e-9;  // beams
std::vector<unsigned char> unseen_beams(const Homogenizer& h, double lo, double hi);

// Turns the binning's accumulators into the output: the too-close value into -inf, unseen
// beams into NaN.
void finish(const Homogenizer& h, const std::vector<unsigned char>* unseen, float* out);

// The smallest s with sqrt(s) >= r (above = false: the largest s with sqrt(s) <= r), in T:
// comparing x*x + y*y with it is comparing sqrt(x*x + y*y) with r, exactly, without a sqrt.
// float and double.
template <typename T>
T squared_threshold(T r, bool above);

}  // namespace hsr::detail
