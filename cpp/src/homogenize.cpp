#include "hsr/homogenize.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <tuple>
#include <type_traits>
#include <vector>

#include "hsr/thread_pool.hpp"

namespace hsr {
namespace {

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
double aperture_in_beams(const Homogenizer& h) {
  const double a = h.options().aperture / h.spec().angle_increment();
  return a < 0.5 ? a : 2.0;
}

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
#if (defined(__x86_64__) || defined(__i386__)) && defined(__GNUC__)
#define HSR_DISPATCH_AVX2 1
#include <immintrin.h>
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

#ifdef HSR_DISPATCH_AVX2
// x, y, z of m interleaved float points (x0 y0 z0 x1 ...): eight points from three pairs of
// 128-bit loads and five shuffles, where the compiler moves the 24 values one by one.
__attribute__((target("avx2"))) void deinterleave_avx2(const float* p, int m, float* x, float* y,
                                                       float* z) {
  int j = 0;
  for (; j + 8 <= m; j += 8, p += 24) {
    // m03 = x0 y0 z0 x1 | x4 y4 z4 x5, m14 = y1 z1 x2 y2 | y5 z5 x6 y6, m25 = z2 x3 y3 z3 | z6 ..
    __m256 m03 = _mm256_castps128_ps256(_mm_loadu_ps(p));
    __m256 m14 = _mm256_castps128_ps256(_mm_loadu_ps(p + 4));
    __m256 m25 = _mm256_castps128_ps256(_mm_loadu_ps(p + 8));
    m03 = _mm256_insertf128_ps(m03, _mm_loadu_ps(p + 12), 1);
    m14 = _mm256_insertf128_ps(m14, _mm_loadu_ps(p + 16), 1);
    m25 = _mm256_insertf128_ps(m25, _mm_loadu_ps(p + 20), 1);
    const __m256 xy = _mm256_shuffle_ps(m14, m25, _MM_SHUFFLE(2, 1, 3, 2));  // x2 y2 x3 y3
    const __m256 yz = _mm256_shuffle_ps(m03, m14, _MM_SHUFFLE(1, 0, 2, 1));  // y0 z0 y1 z1
    _mm256_storeu_ps(x + j, _mm256_shuffle_ps(m03, xy, _MM_SHUFFLE(2, 0, 3, 0)));
    _mm256_storeu_ps(y + j, _mm256_shuffle_ps(yz, xy, _MM_SHUFFLE(3, 1, 2, 0)));
    _mm256_storeu_ps(z + j, _mm256_shuffle_ps(yz, m25, _MM_SHUFFLE(3, 0, 3, 1)));
  }
  for (; j < m; ++j, p += 3) x[j] = p[0], y[j] = p[1], z[j] = p[2];
}

// The shuffle de-interleave for float points; other point types keep the scalar loop. An
// overload rather than a call under `if constexpr`: clang checks a non-dependent call in a
// discarded branch of a generic lambda (the double instantiation would not compile).
template <class T, class C>
inline bool deinterleave_fast(const T*, int, C*, C*, C*) {
  return false;
}
inline bool deinterleave_fast(const float* p, int m, float* x, float* y, float* z) {
  deinterleave_avx2(p, m, x, y, z);
  return true;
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
// in the edges, which decided such ties either way before (camera150's two edges differed).
constexpr double kHalfTie = 1e-9;  // beams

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

// Turns the binning's accumulators into the output: the too-close value into -inf, unseen
// beams into NaN.
void finish(const Homogenizer& h, const std::vector<unsigned char>* unseen, float* out) {
  const int n = h.spec().n_beams();
  if (h.options().min_depth)
    for (int i = 0; i < n; ++i)
      if (out[i] == kTooCloseValue) out[i] = -std::numeric_limits<float>::infinity();
  if (unseen != nullptr)
    for (int i = 0; i < n; ++i)
      if ((*unseen)[i]) out[i] = std::numeric_limits<float>::quiet_NaN();
}

// The smallest s with sqrt(s) >= r (above = false: the largest s with sqrt(s) <= r), in T:
// comparing x*x + y*y with it is comparing sqrt(x*x + y*y) with r, exactly, without a sqrt.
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

}  // namespace

// Tables of a depth image geometry: (size, intrinsics) under the Homogenizer's extrinsic,
// spec and options, in the compute precision C.
//
// The ray through pixel (u, v) in the robot frame is R [(u-cx)/fx, (v-cy)/fy, 1]: a column
// part plus a row part. A pixel's point P = d a + t (xy) lies in the wedge of one membership
// (a beam's aperture or the gap beside it) when n.P > 0 for the wedge's two inward edge
// normals n. Over a column the directions a (footprint corners u +- 1/2, rows 0 and H-1)
// form a parallelogram, so n.a >= m (the smallest n.a over its corners) and n.P >= d m + n.t:
// beyond dsafe = (delta - n.t) / m, every pixel of the column is at least delta inside the
// wedge, far beyond any rounding of P. Those pixels need no angle: a multiply-add per
// coordinate, a compare and a min. Nearer pixels (rare), too-close pixels, and the columns
// whose directions straddle an edge ("complex") go through the exact per-point kernel.
template <typename C>
struct DepthTablesT {
  Eigen::Index W = -1, H = -1;
  PinholeIntrinsics K;
  std::vector<C> colx, coly, colz, rowx, rowy, rowz;
  Eigen::Matrix3Xd edge;           // the robot-frame column-edge rays u - 1/2, for the footprint
  std::vector<C> dsafe;            // per column; -inf for complex columns (never flagged)
  std::vector<std::int32_t> beam;  // per column: beam, kDrop, or kExact (complex)
  std::vector<Eigen::Index> complex_cols, risky_cols;  // risky: fast, but d < dsafe possible
  std::vector<unsigned char> unseen;                   // per beam (mark_unseen)
  // Cameras without roll (every column's height factor colz is the same): a pixel's height
  // Z = d (colz + rowz) + tz depends on the row and the depth only, and rounding is monotone,
  // so the depths d whose Z passes the height band (and d > 0, Z finite) are one interval of
  // floats per row, [dlo, dhi], found exactly by bisection over the representable values:
  // the fast pass then tests the band with two compares on d. Empty: dlo = inf, dhi = 0.
  bool windows = false;
  std::vector<C> dlo, dhi;

  bool matches(Eigen::Index w, Eigen::Index hgt, const PinholeIntrinsics& k) const {
    return W == w && H == hgt && K.fx == k.fx && K.fy == k.fy && K.cx == k.cx && K.cy == k.cy;
  }
};

// The column sweep (a level camera's depth image, see build_sweep): per image type T, depth
// scale and footprint flag, over one DepthTablesT. A pixel's raw value x is in its row's height
// window iff lo[v] <= x <= hi[v]. Per column, the keys (raw_key below) of a pixel in that window
// split into segments [seg_klo, seg_khi] within which every pixel is safely inside one
// membership (seg_code: a beam or kDrop; see safe_depths), and the keys between segments, which
// take the exact kernel. collo..colhi (colhi -1: none) is the part of the column's last segment
// in the range band and at or beyond min_depth: its pixels fold into the column's minimum and go
// to code[u]. rlo (range_min) and tck (min_depth; 0 without) are kept for the columns that have
// a pixel below collo ("mixed": decided pixel by pixel from the segments).
template <typename T, typename C>
struct SweepTablesT {
  std::shared_ptr<const DepthTablesT<C>> base;
  double scale = 0;
  bool footprint = false;
  bool ok = false;        // false: this geometry takes the per-pixel fast pass
  std::vector<T> lo, hi;  // per row
  std::vector<std::int64_t> collo, colhi, rlo, tck;  // per column
  std::vector<std::int32_t> code;                    // per column
  std::vector<T> cap;  // per column: colhi as a raw value (0 if none), the clip of the maxima
  std::vector<std::size_t> seg_off;  // column u's segments: [seg_off[u], seg_off[u + 1])
  std::vector<std::int64_t> seg_klo, seg_khi;
  std::vector<std::int32_t> seg_code;

  bool matches(const std::shared_ptr<const DepthTablesT<C>>& b, double s, bool fp) const {
    return base == b && scale == s && footprint == fp;
  }
  // The segment of column u holding key k, or -1 (between segments: the exact kernel).
  std::ptrdiff_t segment(Eigen::Index u, std::int64_t k) const {
    for (std::size_t i = seg_off[u]; i < seg_off[u + 1]; ++i)
      if (k >= seg_klo[i] && k <= seg_khi[i]) return static_cast<std::ptrdiff_t>(i);
    return -1;
  }
};

struct DepthCache {
  std::mutex mu;
  std::shared_ptr<const DepthTablesT<float>> f;
  std::shared_ptr<const DepthTablesT<double>> d;
  // [footprint]: the bench and the simulator alternate both on one Homogenizer
  std::shared_ptr<const SweepTablesT<std::uint16_t, float>> sweep_u16[2];
  std::shared_ptr<const SweepTablesT<float, float>> sweep_f[2];
  std::shared_ptr<const SweepTablesT<double, double>> sweep_d[2];
  std::shared_ptr<const DepthTablesT<float>>& slot(float*) { return f; }
  std::shared_ptr<const DepthTablesT<double>>& slot(double*) { return d; }
  auto& sweep_slot(std::uint16_t*, bool fp) { return sweep_u16[fp]; }
  auto& sweep_slot(float*, bool fp) { return sweep_f[fp]; }
  auto& sweep_slot(double*, bool fp) { return sweep_d[fp]; }
};

namespace {

// The membership interval (in beams from the first bin edge) around position f, and its
// membership (a beam or kDrop), under the Homogenizer's aperture: [lo, hi] and code.
void membership_interval(const Homogenizer& h, double f, double& lo, double& hi,
                         std::int32_t& code) {
  const ScanSpec& s = h.spec();
  const int n = s.n_beams();
  const double turn = kTwoPi / s.angle_increment();
  const double k = std::floor(f);
  const double a = aperture_in_beams(h);
  if (k >= n && !s.full_circle()) {
    lo = n, hi = turn, code = kDrop;
    return;
  }
  const double kb = std::min<double>(k, n - 1);
  lo = kb;
  hi = (kb == n - 1 && s.full_circle()) ? turn : kb + 1;
  code = static_cast<std::int32_t>(kb);
  if (a < 0.5) {
    const double c = kb + 0.5;
    if (f < c - a) {
      hi = c - a, code = kDrop;
    } else if (f > c + a) {
      lo = c + a, code = kDrop;
    } else {
      lo = c - a, hi = c + a;
    }
  }
}

// The interval [dlo, dhi] of finite depths d > 0 with height_ok (see DepthTablesT::windows):
// Z is monotone in d, so each band edge is one crossing, found by bisection over the bit
// patterns of the positive finite floats (ordered as the values are).
template <typename C>
std::pair<C, C> height_window(C cz, C rz, C tz, C zlo, C zhi) {
  using Bits = std::conditional_t<std::is_same<C, float>::value, std::uint32_t, std::uint64_t>;
  constexpr C kInfC = std::numeric_limits<C>::infinity();
  auto val = [](Bits b) {
    C x;
    std::memcpy(&x, &b, sizeof x);
    return x;
  };
  Bits lo_b, hi_b;
  {
    const C one = std::numeric_limits<C>::denorm_min(), top = std::numeric_limits<C>::max();
    std::memcpy(&lo_b, &one, sizeof one);
    std::memcpy(&hi_b, &top, sizeof top);
  }
  // The first bit pattern in [a, b] where the monotone (false..true) pred holds; b + 1: none.
  auto first_true = [&](Bits a, Bits b, auto pred) {
    Bits l = a, r = b + 1;
    while (l < r) {
      const Bits m = l + (r - l) / 2;
      if (pred(val(m)))
        r = m;
      else
        l = m + 1;
    }
    return l;
  };
  const C k = cz + rz;
  auto above_lo = [&](C d) {
    const C Zv = d * k + tz;
    return Zv >= zlo;
  };
  auto below_hi = [&](C d) {
    const C Zv = d * k + tz;
    return (Zv <= zhi) & (std::abs(Zv) <= std::numeric_limits<C>::max());
  };
  Bits a, b;        // the window as bit patterns, [a, b - 1]
  if (k >= C(0)) {  // Z non-decreasing in d (k = 0: constant)
    a = first_true(lo_b, hi_b, above_lo);
    b = first_true(lo_b, hi_b, [&](C d) { return !below_hi(d); });
  } else {
    a = first_true(lo_b, hi_b, below_hi);
    b = first_true(lo_b, hi_b, [&](C d) { return !above_lo(d); });
  }
  if (a >= b) return {kInfC, C(0)};
  return {val(a), val(b - 1)};
}

template <typename C>
std::shared_ptr<const DepthTablesT<C>> build_tables(const Homogenizer& h, Eigen::Index W,
                                                    Eigen::Index H, const PinholeIntrinsics& K) {
  auto tab = std::make_shared<DepthTablesT<C>>();
  DepthTablesT<C>& T = *tab;
  T.W = W, T.H = H, T.K = K;
  const Eigen::Matrix4d& E = h.extrinsic();
  const Eigen::Matrix3d R = E.topLeftCorner<3, 3>();
  const Eigen::Vector2d t = E.topRightCorner<2, 1>();
  const ScanSpec& spec = h.spec();
  const double inc = spec.angle_increment();
  const double start = spec.angle_min() - 0.5 * inc;
  T.colx.resize(W), T.coly.resize(W), T.colz.resize(W);
  T.rowx.resize(H), T.rowy.resize(H), T.rowz.resize(H);
  T.edge.resize(3, W + 1);
  for (Eigen::Index u = 0; u <= W; ++u)
    T.edge.col(u) = R.col(0) * ((u - 0.5 - K.cx) / K.fx) + R.col(2);
  for (Eigen::Index u = 0; u < W; ++u) {
    const Eigen::Vector3d c = R.col(0) * ((u - K.cx) / K.fx) + R.col(2);
    T.colx[u] = static_cast<C>(c.x()), T.coly[u] = static_cast<C>(c.y());
    T.colz[u] = static_cast<C>(c.z());
  }
  for (Eigen::Index v = 0; v < H; ++v) {
    const Eigen::Vector3d rp = R.col(1) * ((v - K.cy) / K.fy);
    T.rowx[v] = static_cast<C>(rp.x()), T.rowy[v] = static_cast<C>(rp.y());
    T.rowz[v] = static_cast<C>(rp.z());
  }
  T.windows =
      W > 0 && std::all_of(T.colz.begin(), T.colz.end(), [&](C z) { return z == T.colz[0]; });
  if (T.windows) {
    const C tz = static_cast<C>(E(2, 3)), zlo = static_cast<C>(h.min_height()),
            zhi = static_cast<C>(h.max_height());
    T.dlo.resize(H), T.dhi.resize(H);
    for (Eigen::Index v = 0; v < H; ++v) {
      const auto w = height_window<C>(T.colz[0], T.rowz[v], tz, zlo, zhi);
      T.dlo[v] = w.first, T.dhi[v] = w.second;
    }
  }
  // delta: 1e-5 of the largest |P| + |t| a valid point can have, in metres; float rounding
  // of P is below 1e-6 of it.
  const double delta = 1e-5 * (spec.range_max() + 2.0 * t.norm());
  auto dir = [&](double u, double v) -> Eigen::Vector2d {
    return (R.col(0) * ((u - K.cx) / K.fx) + R.col(1) * ((v - K.cy) / K.fy) + R.col(2)).head<2>();
  };
  T.dsafe.assign(W, -std::numeric_limits<C>::infinity());
  T.beam.assign(W, kExact);
  for (Eigen::Index u = 0; u < W; ++u) {
    const Eigen::Vector2d mid = dir(double(u), 0.5 * (H - 1));
    if (H == 0 || !mid.allFinite() || mid.norm() < 1e-12) continue;
    const double f = spec.offset(std::atan2(mid.y(), mid.x())) / inc;
    double lo, hi;
    std::int32_t code;
    membership_interval(h, f, lo, hi, code);
    if (!((hi - lo) * inc < kPi - 1e-6)) continue;  // the half-plane test needs a wedge < pi
    const double th1 = start + lo * inc, th2 = start + hi * inc;
    const Eigen::Vector2d n1(-std::sin(th1), std::cos(th1)), n2(std::sin(th2), -std::cos(th2));
    double ds = 0.0;
    bool ok = true;
    for (const Eigen::Vector2d& nrm : {n1, n2}) {
      double m = std::numeric_limits<double>::infinity();
      for (double du : {-0.5, 0.5})
        for (double v : {0.0, double(H - 1)}) m = std::min(m, nrm.dot(dir(u + du, v)));
      if (!(m > 1e-12)) {  // also NaN
        ok = false;
        break;
      }
      ds = std::max(ds, (delta - nrm.dot(t)) / m);
    }
    if (!ok || !(ds < 1e30)) continue;
    C dc = static_cast<C>(ds);
    if (static_cast<double>(dc) < ds) dc = std::nextafter(dc, std::numeric_limits<C>::infinity());
    T.dsafe[u] = dc;
    T.beam[u] = code;
  }
  // A valid pixel has r >= range_min, so d |a| + |t| >= range_min: d >= dmin below. A fast
  // column whose dsafe lies below that never needs the exact kernel.
  for (Eigen::Index u = 0; u < W; ++u) {
    if (T.beam[u] == kExact) {
      T.complex_cols.push_back(u);
      continue;
    }
    double amax = 0.0;
    for (double du : {-0.5, 0.5})
      for (double v : {0.0, double(H - 1)}) amax = std::max(amax, dir(u + du, v).norm());
    const double dmin = (spec.range_min() - t.norm()) / amax;
    if (!(static_cast<double>(T.dsafe[u]) <= dmin)) T.risky_cols.push_back(u);
  }
  if (h.options().mark_unseen) {
    // The view: azimuths of the rays through the image border (pixel edges), relative to the
    // central ray's, ignoring the camera's offset from the robot's origin.
    const Eigen::Vector2d c = dir(0.5 * (W - 1), 0.5 * (H - 1));
    double lo = 0.0, hi = 0.0;
    bool ok = W > 0 && H > 0 && c.norm() > 1e-12;
    const double c_az = std::atan2(c.y(), c.x());
    auto take = [&](double u, double v) {
      const Eigen::Vector2d a = dir(u, v);
      if (!(a.norm() > 1e-12)) ok = false;  // a border ray straight up or down: all around
      const double d = std::remainder(std::atan2(a.y(), a.x()) - c_az, kTwoPi);
      lo = std::min(lo, d), hi = std::max(hi, d);
    };
    for (Eigen::Index u = 0; ok && u <= W; ++u) {
      take(u - 0.5, -0.5);
      take(u - 0.5, H - 0.5);
    }
    for (Eigen::Index v = 0; ok && v <= H; ++v) {
      take(-0.5, v - 0.5);
      take(W - 0.5, v - 0.5);
    }
    if (ok) {
      const double off = spec.offset(c_az) / inc;
      T.unseen = unseen_beams(h, off + lo / inc, off + hi / inc);
    } else {
      T.unseen.assign(spec.n_beams(), W == 0 || H == 0);
    }
  }
  return tab;
}

// The depth kernel's fast pass over one row (see DepthTablesT), shaped for the
// auto-vectorizer: one loop, selects on C only; reads the image's row as it is (uint16 too).
// Folds each valid pixel at or beyond its column's
// dsafe into colmin (x^2 + y^2); flags (exc = 1) the valid pixels nearer than dsafe and, with
// kTooClose, the too-close ones (depth < tcd: -inf or in (0, min_depth)); returns 1 if any.
// kWindow: the height band is the row's depth window [dlo, dhi] (DepthTablesT::windows).
template <typename C, bool kTooClose, bool kWindow, typename T>
bool fast_row(Eigen::Index W, const T* __restrict db, C scale, const C* __restrict cxp,
              const C* __restrict cyp, const C* __restrict czp, const C* __restrict dsp,
              const C* __restrict tcp, C rx, C ry, C rz, C tx, C ty, C tz, C zlo, C zhi, C r2lo,
              C r2hi, C dlo, C dhi, C* __restrict cm, C* __restrict ex) {
  constexpr C kMaxC = std::numeric_limits<C>::max();
  constexpr C kInfC = std::numeric_limits<C>::infinity();
  int any = 0;  // an int OR: a float max reduction does not vectorize without fast-math
  for (Eigen::Index u = 0; u < W; ++u) {
    const C dv = static_cast<C>(db[u]) * scale;  // as DepthView defines it
    const C Xv = dv * (cxp[u] + rx) + tx, Yv = dv * (cyp[u] + ry) + ty;
    const C r2 = Xv * Xv + Yv * Yv;
    C ok;
    if constexpr (kWindow) {
      const C okz = ((dv >= dlo) & (dv <= dhi)) ? C(1) : C(0);
      ok = ((r2 >= r2lo) & (r2 <= r2hi)) ? okz : C(0);
    } else {
      const C Zv = dv * (czp[u] + rz) + tz;
      const C okz = ((Zv >= zlo) & (Zv <= zhi)) ? C(1) : C(0);
      const C okr = ((r2 >= r2lo) & (r2 <= r2hi)) ? okz : C(0);
      ok = ((dv > C(0)) & (std::abs(Zv) <= kMaxC)) ? okr : C(0);
    }
    C e = (dv < dsp[u]) ? ok : C(0);
    if constexpr (kTooClose) e = ((dv < tcp[u]) & ((dv > C(0)) | (dv == -kInfC))) ? C(1) : e;
    const C cand = (ok > e) ? r2 : kInfC;
    const C cur = cm[u];
    cm[u] = cand < cur ? cand : cur;
    ex[u] = e;
    any |= static_cast<int>(e);
  }
  return any != 0;
}

// The non-negative values of an image type, in order, as integer keys: an integer type's values
// themselves; a float's bit patterns from +0 to +inf, which order the non-negative floats as
// their values are ordered. raw_top: the largest key (the sweep's "no pixel" value).
template <typename T>
constexpr std::int64_t raw_top() {
  if constexpr (std::is_integral<T>::value) {
    return std::numeric_limits<T>::max();
  } else if constexpr (std::is_same<T, float>::value) {
    return 0x7F800000;
  } else {
    return 0x7FF0000000000000;
  }
}

template <typename T>
T raw_val(std::int64_t k) {
  if constexpr (std::is_integral<T>::value) {
    return static_cast<T>(k);
  } else {
    using Bits = std::conditional_t<std::is_same<T, float>::value, std::uint32_t, std::uint64_t>;
    const Bits b = static_cast<Bits>(k);
    T x;
    std::memcpy(&x, &b, sizeof x);
    return x;
  }
}

template <typename T>
std::int64_t raw_key(T x) {  // x >= +0
  if constexpr (std::is_integral<T>::value) {
    return static_cast<std::int64_t>(x);
  } else {
    using Bits = std::conditional_t<std::is_same<T, float>::value, std::uint32_t, std::uint64_t>;
    Bits b;
    std::memcpy(&b, &x, sizeof x);
    return static_cast<std::int64_t>(b);
  }
}

// The first key in [0, raw_top] where the monotone (false..true) pred of the raw value holds;
// raw_top + 1: none.
template <typename T, typename Pred>
std::int64_t first_key(const Pred& pred) {
  std::int64_t l = 0, r = raw_top<T>() + 1;
  while (l < r) {
    const std::int64_t m = l + (r - l) / 2;
    if (pred(raw_val<T>(m)))
      r = m;
    else
      l = m + 1;
  }
  return l;
}

// The memberships around the circle as pieces [lo, hi] of positions in beams from the first bin
// edge (as membership_interval gives them), each narrower than pi so that two half-planes
// bound it (see safe_depths). Neighbours of one code (the gaps on both sides of a bin edge
// under an aperture, the gap across the wrap) are one piece: a ray crossing between them needs
// no exact test.
std::vector<std::tuple<double, double, std::int32_t>> membership_pieces(const Homogenizer& h) {
  const ScanSpec& s = h.spec();
  const int n = s.n_beams();
  const double turn = kTwoPi / s.angle_increment(), a = aperture_in_beams(h);
  std::vector<std::tuple<double, double, std::int32_t>> p;
  auto add = [&](double lo, double hi, std::int32_t code) {
    if (!(hi > lo)) return;
    if (!p.empty() && std::get<2>(p.back()) == code && std::get<1>(p.back()) == lo) {
      std::get<1>(p.back()) = hi;
      return;
    }
    p.emplace_back(lo, hi, code);
  };
  for (int k = 0; k < n; ++k) {
    const double hk = (k == n - 1 && s.full_circle()) ? turn : k + 1.0;
    if (a < 0.5) {
      add(k, k + 0.5 - a, kDrop);
      add(k + 0.5 - a, k + 0.5 + a, k);
      add(k + 0.5 + a, hk, kDrop);
    } else {
      add(k, hk, k);
    }
  }
  if (!s.full_circle()) add(n, turn, kDrop);
  if (p.size() > 1 && std::get<2>(p.front()) == std::get<2>(p.back()) &&
      std::get<0>(p.front()) == 0) {
    std::get<1>(p.back()) = turn + std::get<1>(p.front());  // across the wrap
    p.erase(p.begin());
  }
  std::vector<std::tuple<double, double, std::int32_t>> out;
  const double wide = 0.5 * kPi / s.angle_increment();  // at most a quarter turn per piece
  // An increment too small for a turn to be a finite number of beams leaves no pieces: every
  // pixel then takes the exact kernel (fuzz_homogenize: a NaN piece count cast to int).
  if (!std::isfinite(turn) || !std::isfinite(wide) || !(wide > 0)) return out;
  for (const auto& [lo, hi, code] : p) {
    const double q = std::ceil((hi - lo) / wide);  // a piece spans at most two turns: q <= 8
    if (!(q >= 1 && q <= 8)) return {};
    const int m = static_cast<int>(q);
    for (int i = 0; i < m; ++i)
      out.emplace_back(lo + (hi - lo) * i / m, i + 1 == m ? hi : lo + (hi - lo) * (i + 1) / m,
                       code);
  }
  return out;
}

// The depths d at which a level camera's column u is safely inside one membership: per piece of
// membership_pieces, the interval [dlo, dhi] of d > 0 where every point P = d a + t of the
// column (a: the rays of rows 0 and H - 1 through the pixel's centre, or through its two
// horizontal edges with the footprint) is at least delta inside both edges of the piece's
// wedge. An edge with inward normal n gives n.P >= d m + n.t, m the smallest n.a over those
// rays (a lower bound for every d >= 0): d m + n.t >= delta is d >= (delta - n.t) / m for
// m > 0, d <= (n.t - delta) / -m for m < 0. delta is build_tables' margin, far beyond the
// float rounding of P, so such a pixel's beam needs no angle. Sorted by depth; the pieces'
// interiors are disjoint, so are the intervals.
std::vector<std::tuple<double, double, std::int32_t>> safe_depths(
    const Homogenizer& h, const PinholeIntrinsics& K, Eigen::Index u, Eigen::Index H,
    bool footprint, const std::vector<std::tuple<double, double, std::int32_t>>& pieces) {
  const Eigen::Matrix4d& E = h.extrinsic();
  const Eigen::Matrix3d R = E.topLeftCorner<3, 3>();
  const Eigen::Vector2d t = E.topRightCorner<2, 1>();
  const ScanSpec& spec = h.spec();
  const double inc = spec.angle_increment(), first = spec.angle_min() - 0.5 * inc;
  const double delta = 1e-5 * (spec.range_max() + 2.0 * t.norm());  // as build_tables
  std::vector<Eigen::Vector2d> rays;
  for (double du : footprint ? std::vector<double>{-0.5, 0.5} : std::vector<double>{0.0})
    for (double v : {0.0, double(H - 1)})
      rays.push_back(
          (R.col(0) * ((u + du - K.cx) / K.fx) + R.col(1) * ((v - K.cy) / K.fy) + R.col(2))
              .head<2>());
  std::vector<std::tuple<double, double, std::int32_t>> out;
  for (const auto& [lo, hi, code] : pieces) {
    const double th1 = first + lo * inc, th2 = first + hi * inc;
    double dl = 0.0, dh = std::numeric_limits<double>::infinity();
    for (const Eigen::Vector2d& nrm : {Eigen::Vector2d(-std::sin(th1), std::cos(th1)),
                                       Eigen::Vector2d(std::sin(th2), -std::cos(th2))}) {
      double m = std::numeric_limits<double>::infinity();
      for (const Eigen::Vector2d& a : rays) m = std::min(m, nrm.dot(a));
      const double c = nrm.dot(t);
      if (m > 0)
        dl = std::max(dl, (delta - c) / m);
      else if (m < 0)
        dh = std::min(dh, (c - delta) / -m);
      else if (!(c >= delta))  // also NaN
        dh = -1.0;
    }
    if (dl <= dh) out.emplace_back(dl, dh, code);
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The column sweep's tables. A level camera (no roll: DepthTablesT::windows; no tilt: every
// column's horizontal ray part colx + rowx, coly + rowy the same in every row) sees each column
// as one vertical ray fan: a pixel's x, y and so its range depend on the column and the depth
// only. Where |X| and |Y| cannot decrease as the depth grows (the camera's offset does not
// point against the column's ray: checked per column), rounding is monotone and the range is a
// non-decreasing function of the raw value, so over the pixels of one segment of a column
// (safe_depths, as raw keys) inside their rows' height windows the one with the smallest raw
// value is the nearest. The per-pixel work is then a window compare and a lane-wise minimum
// per column; afterwards a column whose minimum lies below collo (nearer than range_min,
// min_depth or the start of its last segment) is decided pixel by pixel from its segments,
// and only the pixels between segments take the exact kernel. Raw bounds come from bisection
// over the raw values through the same float expressions the fast pass evaluates, so
// membership is the exact kernel's, bit for bit.
// Not ok (the per-pixel fast pass runs): a rolled camera, a float image with min_depth (its
// -inf pixels are too close but in no window), or an integer image whose range band admits
// its largest value (the "no pixel" marker), or a column not level or not monotone (the
// camera's offset points against its ray: a camera behind the robot's origin looking forward,
// or beside it).
template <typename T, typename C>
std::shared_ptr<const SweepTablesT<T, C>> build_sweep(const Homogenizer& h,
                                                      std::shared_ptr<const DepthTablesT<C>> base,
                                                      double scale_d, bool footprint) {
  auto sw = std::make_shared<SweepTablesT<T, C>>();
  SweepTablesT<T, C>& S = *sw;
  S.base = base;
  S.scale = scale_d;
  S.footprint = footprint;
  const DepthTablesT<C>& B = *base;
  const Eigen::Index W = B.W, H = B.H;
  const bool too_close = h.options().min_depth.has_value();
  if (!B.windows || W == 0 || H == 0 || (too_close && !std::is_integral<T>::value)) return sw;
  const C scale = static_cast<C>(scale_d);
  auto depth = [&](T x) { return static_cast<C>(x) * scale; };  // as DepthView defines it
  const Eigen::Matrix4d& E = h.extrinsic();
  const C tx = static_cast<C>(E(0, 3)), ty = static_cast<C>(E(1, 3));
  const C r2lo = squared_threshold(static_cast<C>(h.spec().range_min()), true);
  const C r2hi = squared_threshold(static_cast<C>(h.spec().range_max()), false);
  const C md = too_close ? static_cast<C>(*h.options().min_depth) : C(0);
  const auto pieces = membership_pieces(h);
  S.collo.assign(W, 0);
  S.rlo.assign(W, 0);
  S.tck.assign(W, 0);
  S.colhi.assign(W, -1);
  S.code.assign(W, kDrop);
  S.seg_off.assign(1, 0);
  std::int64_t hicap = -1;
  for (Eigen::Index u = 0; u < W; ++u) {
    const C ax = B.colx[u] + B.rowx[0], ay = B.coly[u] + B.rowy[0];
    bool level = true;
    for (Eigen::Index v = 1; level && v < H; ++v)
      level = (B.colx[u] + B.rowx[v] == ax) && (B.coly[u] + B.rowy[v] == ay);
    const bool mono = ((ax >= C(0) && tx >= C(0)) || (ax <= C(0) && tx <= C(0))) &&
                      ((ay >= C(0) && ty >= C(0)) || (ay <= C(0) && ty <= C(0)));
    // A column whose range is not monotone in the depth would need the exact kernel for all
    // its pixels, slower than the per-pixel fast pass: then the fast pass takes the image.
    if (!level || !mono) return sw;
    auto r2 = [&](T x) {  // the fast pass's expressions (fast_row), in the same order
      const C dv = depth(x);
      const C Xv = dv * ax + tx, Yv = dv * ay + ty;
      return Xv * Xv + Yv * Yv;
    };
    S.rlo[u] = first_key<T>([&](T x) { return r2(x) >= r2lo; });
    if (too_close) S.tck[u] = first_key<T>([&](T x) { return depth(x) >= md; });
    S.colhi[u] = first_key<T>([&](T x) { return r2(x) > r2hi; }) - 1;
    hicap = std::max(hicap, S.colhi[u]);
    for (const auto& [dl_, dh_, code] : safe_depths(h, B.K, u, H, footprint, pieces)) {
      // Copies: C++17 lets no lambda capture a structured binding (gcc allows it, clang not).
      const auto dl = dl_, dh = dh_;
      const std::int64_t a = first_key<T>([&](T x) { return double(depth(x)) >= dl; });
      const std::int64_t b = first_key<T>([&](T x) { return double(depth(x)) > dh; }) - 1;
      if (a > b) continue;
      S.seg_klo.push_back(a), S.seg_khi.push_back(b), S.seg_code.push_back(code);
    }
    S.seg_off.push_back(S.seg_klo.size());
    S.collo[u] = S.colhi[u] + 1;  // no last segment: every pixel in the band is decided alone
    const std::size_t last = S.seg_klo.size() - 1;
    if (S.seg_off[u + 1] > S.seg_off[u] && S.seg_khi[last] >= S.colhi[u]) {
      S.collo[u] = std::max({S.rlo[u], S.tck[u], S.seg_klo[last]});
      S.code[u] = S.seg_code[last];
    }
  }
  if (std::is_integral<T>::value && hicap >= raw_top<T>()) return sw;
  S.cap.resize(W);
  for (Eigen::Index u = 0; u < W; ++u) S.cap[u] = raw_val<T>(std::max<std::int64_t>(S.colhi[u], 0));
  // The row windows, clipped to the largest colhi: a pixel beyond it is beyond range_max in
  // every column, and an integer image's top value stays free for "no pixel".
  S.lo.resize(H);
  S.hi.resize(H);
  for (Eigen::Index v = 0; v < H; ++v) {
    const C dlo = B.dlo[v], dhi = B.dhi[v];
    const std::int64_t a = first_key<T>([&](T x) { return depth(x) >= dlo; });
    const std::int64_t b = std::min(first_key<T>([&](T x) { return depth(x) > dhi; }) - 1,
                                    std::max<std::int64_t>(hicap, 0));
    const bool empty = !(dlo <= dhi) || a > b;
    S.lo[v] = raw_val<T>(empty ? raw_top<T>() : a);
    S.hi[v] = raw_val<T>(empty ? 0 : b);
  }
  S.ok = true;
  return sw;
}

// The sweep's pass over one row: per column, the lane-wise minimum of the raw values inside
// the row's window [lo, hi] (others: raw_top) into mn, and their maximum, each clipped to the
// column's cap (SweepTablesT::cap), into mx (others: 0). One loop, compares, selects, a min and
// a max on T (16 uint16 lanes per AVX2 instruction): shaped for the auto-vectorizer.
template <typename T>
void sweep_row(Eigen::Index W, const T* __restrict x, T lo, T hi, const T* __restrict cap,
               T* __restrict mn, T* __restrict mx) {
  const T none = raw_val<T>(raw_top<T>());
  for (Eigen::Index u = 0; u < W; ++u) {
    const T v = x[u];
    if constexpr (std::is_integral<T>::value) {
      // bit masks: GCC does not vectorize these selects on uint16 (they widen to int);
      // none is all ones (raw_top of an unsigned type)
      static_assert(std::is_unsigned<T>::value, "none must be all ones");
      const T m = static_cast<T>(-static_cast<T>((v >= lo) & (v <= hi)));
      mn[u] = std::min(static_cast<T>(v | static_cast<T>(~m)), mn[u]);
      mx[u] = std::max(static_cast<T>(std::min(v, cap[u]) & m), mx[u]);
    } else {
      const T c = ((v >= lo) & (v <= hi)) ? v : none;
      mn[u] = c < mn[u] ? c : mn[u];
      const T w = c < cap[u] ? c : cap[u];
      const T e = ((v >= lo) & (v <= hi)) ? w : T(0);
      mx[u] = e > mx[u] ? e : mx[u];
    }
  }
}

// One slot of the mixed columns' pass over one row of an integer image (see from_depth): per
// column, the minimum of the values inside both the row's window [lo, hi] and the column's slot
// [slo, shi] (others: raw_top) into mn, and hit set to all ones where the value was in the
// slot. flag_row then sets fl to all ones where a value inside the window is in no slot but in
// the range band [blo, bhi] or too close (<= chi), and says whether any is. Shaped like
// sweep_row for the auto-vectorizer (bit masks, 16 uint16 lanes per AVX2 instruction); an
// empty slot or band is [raw_top, 0].
// A run of mixed columns for slot_row and flag_row: columns [a, b) of the span, and the most
// segments a column of it has. At namespace scope: a class local to from_depth's generic lambda
// crashed GCC 12's debug-info output (the Debug build of make test-sanitize).
struct SlotRun {
  Eigen::Index a, b;
  std::size_t slots;
};

template <typename T>
void slot_row(Eigen::Index W, const T* __restrict x, T lo, T hi, const T* __restrict slo,
              const T* __restrict shi, T* __restrict mn, T* __restrict hit) {
  static_assert(std::is_unsigned<T>::value, "none must be all ones");
  for (Eigen::Index u = 0; u < W; ++u) {
    const T v = x[u];
    const T m =
        static_cast<T>(-static_cast<T>((v >= lo) & (v <= hi) & (v >= slo[u]) & (v <= shi[u])));
    mn[u] = std::min(static_cast<T>(v | static_cast<T>(~m)), mn[u]);
    hit[u] = static_cast<T>(hit[u] | m);
  }
}

template <typename T>
bool flag_row(Eigen::Index W, const T* __restrict x, T lo, T hi, const T* __restrict blo,
              const T* __restrict bhi, const T* __restrict chi, const T* __restrict hit,
              T* __restrict fl) {
  static_assert(std::is_unsigned<T>::value, "masks of an unsigned type");
  T any = 0;  // an OR of masks: vectorizes as the selects do
  for (Eigen::Index u = 0; u < W; ++u) {
    const T v = x[u];
    const T m = static_cast<T>(
        -static_cast<T>((v >= lo) & (v <= hi) & (((v >= blo[u]) & (v <= bhi[u])) | (v <= chi[u]))));
    fl[u] = static_cast<T>(m & static_cast<T>(~hit[u]));
    any = static_cast<T>(any | fl[u]);
  }
  return any != 0;
}

}  // namespace

void check_rigid(const Eigen::Matrix4d& m, const char* name) {
  std::ostringstream os;
  if (!m.allFinite()) {
    os << name << " must be finite";
  } else if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
    os << name << " must have last row [0, 0, 0, 1]";
  } else {
    const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
    if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 ||
        R.determinant() < 0.0) {
      os << name << " must be a rigid transform: its rotation must be orthonormal with det +1";
    } else if (m.topRightCorner<3, 1>().cwiseAbs().maxCoeff() > std::numeric_limits<float>::max()) {
      // the float32 kernels hold the translation as floats: beyond this it is inf there
      os << name << " translation must be within float32 range (|t| <= 3.40282347e+38 m)";
    } else {
      return;
    }
  }
  throw std::invalid_argument(os.str());
}

// The per-column tables and the float32 kernels hold these (and 1/fx, 1/fy) as floats: each
// must be a normal float32, else it turns into inf or 0 there (fx = 1e300 was inf; 1e-300, 0).
void check_intrinsics(const PinholeIntrinsics& K, double depth_scale) {
  constexpr double kLo = std::numeric_limits<float>::min(), kHi = std::numeric_limits<float>::max();
  auto fail = [](const char* name, const char* rule, double v) {
    std::ostringstream os;
    os.precision(17);
    os << name << " must be " << rule << ", got " << v;
    throw std::invalid_argument(os.str());
  };
  const std::pair<const char*, double> positive[] = {
      {"fx", K.fx}, {"fy", K.fy}, {"depth_scale", depth_scale}};
  for (const auto& [name, v] : positive)
    if (!(v >= kLo && v <= kHi))  // also NaN
      fail(name, "finite and in float32's normal range [1.17549435e-38, 3.40282347e+38]", v);
  const std::pair<const char*, double> centre[] = {{"cx", K.cx}, {"cy", K.cy}};
  for (const auto& [name, v] : centre)
    if (!(std::abs(v) <= kHi))
      fail(name, "finite and within float32 range (|v| <= 3.40282347e+38)", v);
}

Homogenizer::Homogenizer(const ScanSpec& spec, const Eigen::Matrix4d& extrinsic, double min_height,
                         double max_height, int n_threads, const HomogenizerOptions& options)
    : spec_(spec),
      extrinsic_(extrinsic),
      min_height_(min_height),
      max_height_(max_height),
      n_threads_(n_threads),
      options_(options),
      depth_cache_(std::make_shared<DepthCache>()) {
  check_rigid(extrinsic, "extrinsic");
  if (std::isnan(min_height) || std::isnan(max_height))
    throw std::invalid_argument("min_height and max_height must not be NaN");
  if (min_height > max_height) throw std::invalid_argument("min_height must be <= max_height");
  if (n_threads < 0 || n_threads > kMaxThreads)
    throw std::invalid_argument("n_threads must be in [0, " + std::to_string(kMaxThreads) +
                                "] (0: all cores)");
  if (!(options.aperture > 0.0))  // also NaN
    throw std::invalid_argument("aperture must be > 0 (radians; inf: the whole bin)");
  if (options.min_depth && !(std::isfinite(*options.min_depth) && *options.min_depth >= 0.0))
    throw std::invalid_argument("min_depth must be finite and >= 0 (metres)");
  if (n_threads == 0)
    n_threads_ = std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, kMaxThreads);
}

int Homogenizer::beam_index(double angle) const {
  const int b = spec_.beam_index(angle);
  if (b < 0 || !(options_.aperture < 0.5 * spec_.angle_increment())) return b;
  const double centre = spec_.angle_min() + b * spec_.angle_increment();
  return std::abs(std::remainder(angle - centre, kTwoPi)) <= options_.aperture ? b : -1;
}

template <typename T>
void Homogenizer::homogenize(const PointsView<T>& P, float* out) const {
  using C = Compute<T>;
  const Binner<C> bin(*this);
  const Eigen::Index total = P.rows * P.cols;
  const bool dense = P.col_stride == 3 && P.coord_stride == 1;
  const int n = spec_.n_beams();
  const bool too_close = options_.min_depth.has_value();
  const C md = too_close ? static_cast<C>(*options_.min_depth) : C(0);
  // With mark_unseen the bins carry two more accumulators: the view's extent, merged by min.
  const bool extent = options_.mark_unseen;
  std::vector<float> acc(n + (extent ? 2 : 0));
  parallel_bins(
      total, kMinPointsPerThread, n_threads_, static_cast<int>(acc.size()), acc.data(),
      [&](Eigen::Index begin, Eigen::Index end, float* bins) {
        run_dispatched([&](auto simd) {
          constexpr bool kSimd = decltype(simd)::value;
          alignas(64) C x[kChunk], y[kChunk], z[kChunk], X[kChunk], Y[kChunk], Z[kChunk], r[kChunk],
              tc[kChunk];
          alignas(64) std::int32_t idx[kChunk];
          float* ext = extent ? bins + n : nullptr;
          Eigen::Index i = begin;
          while (i < end) {
            // A chunk never crosses a row, so a row's points are one strided run.
            const Eigen::Index row = i / P.cols, col = i % P.cols;
            const int m = static_cast<int>(
                std::min<Eigen::Index>({Eigen::Index(kChunk), end - i, P.cols - col}));
            const T* p = P.data + row * P.row_stride + col * P.col_stride;
            bool done = false;  // de-interleaved with shuffles (float, AVX2)
#ifdef HSR_DISPATCH_AVX2
            if constexpr (kSimd) {
              if (dense) done = deinterleave_fast(p, m, x, y, z);
            }
#endif
            if (done) {
            } else if (dense) {
              for (int j = 0; j < m; ++j) {
                x[j] = static_cast<C>(p[3 * j]);
                y[j] = static_cast<C>(p[3 * j + 1]);
                z[j] = static_cast<C>(p[3 * j + 2]);
              }
            } else {
              for (int j = 0; j < m; ++j) {
                const T* q = p + j * P.col_stride;
                x[j] = static_cast<C>(q[0]);
                y[j] = static_cast<C>(q[P.coord_stride]);
                z[j] = static_cast<C>(q[2 * P.coord_stride]);
              }
            }
            bin.transform(m, x, y, z, X, Y, Z);
            if (too_close) {
              for (int j = 0; j < m; ++j) tc[j] = (z[j] < md) ? C(1) : C(0);
              bin.template classify<false, kSimd, true>(m, X, Y, Z, nullptr, tc, idx, r, ext);
            } else {
              bin.template classify<false, kSimd, false>(m, X, Y, Z, nullptr, nullptr, idx, r, ext);
            }
            bin.scatter(m, idx, r, X, Y, bins);
            i += m;
          }
        });
      });
  std::copy(acc.begin(), acc.begin() + n, out);
  if (extent) {
    const std::vector<unsigned char> unseen = unseen_beams(*this, acc[n], -acc[n + 1]);
    finish(*this, &unseen, out);
  } else {
    finish(*this, nullptr, out);
  }
}

template <typename T>
void Homogenizer::from_depth(const DepthView<T>& D, const PinholeIntrinsics& K, bool footprint,
                             float* out) const {
  check_intrinsics(K, D.scale);
  using C = Compute<T>;
  constexpr C kInfC = std::numeric_limits<C>::infinity();
  const Binner<C> bin(*this);
  const Eigen::Index W = D.cols, H = D.rows;
  std::shared_ptr<const DepthTablesT<C>> tables;
  std::shared_ptr<const SweepTablesT<T, C>> sweep;
  {
    std::lock_guard<std::mutex> lock(depth_cache_->mu);
    auto& slot = depth_cache_->slot(static_cast<C*>(nullptr));
    if (!slot || !slot->matches(W, H, K)) slot = build_tables<C>(*this, W, H, K);
    tables = slot;
    auto& ss = depth_cache_->sweep_slot(static_cast<T*>(nullptr), footprint);
    if (!ss || !ss->matches(tables, D.scale, footprint))
      ss = build_sweep<T, C>(*this, tables, D.scale, footprint);
    sweep = ss;
  }
  const DepthTablesT<C>& tab = *tables;
  const SweepTablesT<T, C>& sw = *sweep;
  const Eigen::Vector3d t = extrinsic_.topRightCorner<3, 1>();
  // The footprint's half-length in the robot's xy plane per metre of depth; seen from the
  // origin at range r it spans at most asin(h/r) <= 1.05 h/r rad while h/r <= 1/2.
  const double h_unit = 0.5 * extrinsic_.block<2, 1>(0, 0).norm() / K.fx;
  const C hw_unit = static_cast<C>(1.05 * h_unit / spec_.angle_increment());
  const C scale = static_cast<C>(D.scale);
  const bool too_close = options_.min_depth.has_value();
  const C md = too_close ? static_cast<C>(*options_.min_depth) : C(0);
  const C r2lo = squared_threshold(bin.rmin, true), r2hi = squared_threshold(bin.rmax, false);
  const C tx = static_cast<C>(t.x()), ty = static_cast<C>(t.y()), tz = static_cast<C>(t.z());
  const double inc = spec_.angle_increment();
  const double turn = kTwoPi / inc;  // a full turn, in beams (inf for a subnormal inc)
  const double ap = aperture_in_beams(*this);
  const int n = spec_.n_beams();

  parallel_bins(
      H, std::max<Eigen::Index>(1, kMinPointsPerThread / std::max<Eigen::Index>(1, W)), n_threads_,
      n, out, [&](Eigen::Index v0, Eigen::Index v1, float* bins) {
        run_dispatched([&](auto simd) {
          constexpr bool kSimd = decltype(simd)::value;
          std::vector<T> rowbuf(D.col_stride != 1 ? W : 0);
          std::vector<C> colmin(W, kInfC), exc(W);
          std::vector<C> tcd(too_close ? W : 0);
          for (Eigen::Index u = 0; too_close && u < W; ++u)
            tcd[u] = tab.beam[u] == kExact ? -kInfC : md;  // complex columns go the exact way
          std::vector<Eigen::Index> cols;
          cols.reserve(W);
          alignas(64) C d[kChunk], X[kChunk], Y[kChunk], Z[kChunk], hw[kChunk], r[kChunk],
              tc[kChunk];
          alignas(64) std::int32_t idx[kChunk];
          const C* __restrict cxp = tab.colx.data();
          const C* __restrict cyp = tab.coly.data();
          const C* __restrict czp = tab.colz.data();
          const C* __restrict dsp = tab.dsafe.data();
          const C zlo = bin.zmin, zhi = bin.zmax;

          // The exact kernel on the pixels of row v in `cols`.
          auto exact = [&](Eigen::Index v, C rx, C ry, C rz, const auto& depth_at) {
            const Eigen::Vector3d rowd =
                extrinsic_.block<3, 1>(0, 1) * ((static_cast<double>(v) - K.cy) / K.fy);
            for (std::size_t c0 = 0; c0 < cols.size(); c0 += kChunk) {
              const int m = static_cast<int>(std::min<std::size_t>(kChunk, cols.size() - c0));
              for (int j = 0; j < m; ++j) {
                const C dv = depth_at(cols[c0 + j]);
                const bool close = too_close & (dv < md) & ((dv > C(0)) | (dv == -kInfC));
                tc[j] = close ? C(1) : C(0);
                const C de = (dv == -kInfC) ? md : dv;  // -inf: placed at min_depth on its ray
                d[j] = (close | (de > C(0))) ? de : std::numeric_limits<C>::quiet_NaN();
              }
              for (int j = 0; j < m; ++j) {
                const Eigen::Index u = cols[c0 + j];
                X[j] = d[j] * (cxp[u] + rx) + tx;
                Y[j] = d[j] * (cyp[u] + ry) + ty;
                Z[j] = d[j] * (czp[u] + rz) + tz;
                hw[j] = d[j] * hw_unit;
              }
              if (!footprint) {
                if (too_close)
                  bin.template classify<false, kSimd, true>(m, X, Y, Z, nullptr, tc, idx, r);
                else
                  bin.template classify<false, kSimd, false>(m, X, Y, Z, nullptr, nullptr, idx, r);
                bin.scatter(m, idx, r, X, Y, bins);
                continue;
              }
              if (too_close)
                bin.template classify<true, kSimd, true>(m, X, Y, Z, hw, tc, idx, r);
              else
                bin.template classify<true, kSimd, false>(m, X, Y, Z, hw, nullptr, idx, r);
              bin.scatter(m, idx, r, bins, [&](int j, float* o) {
                // The centre, exactly. Then, per side, every beam whose aperture the segment
                // from the centre to that edge of the pixel reaches takes the edge's range (the
                // nearer side wins), except the centre's own beam when the centre is in its
                // aperture; an edge beyond range_max reaches nothing (footprint=False has no
                // point there either). A too-close pixel's edges mark the beams they reach too
                // close instead: the range band does not apply to it, and any valid return in
                // those beams still wins.
                const double phi_c = std::atan2(double(Y[j]), double(X[j]));
                const int bc = beam_index(phi_c);
                if (bc >= 0) Binner<C>::keep_min(o, bc, r[j]);
                const bool close = too_close && tc[j] != C(0);
                const double fc = spec_.offset(phi_c) / inc;  // in [0, turn)
                if (!std::isfinite(fc)) return;
                const Eigen::Index u = cols[c0 + j];
                const double a = std::min(ap, 0.5);
                for (int side = 0; side < 2; ++side) {
                  const Eigen::Vector3d pe = double(d[j]) * (tab.edge.col(u + side) + rowd) + t;
                  const double re = close ? double(kTooCloseValue)
                                          : std::max(std::hypot(pe.x(), pe.y()), spec_.range_min());
                  if (!close && !(re <= spec_.range_max())) continue;  // also NaN
                  // The edge's position is its point's (beam_index floors the same offset / inc):
                  // an edge exactly on a bin edge reaches the beam its azimuth is in, not one that
                  // a rounding of fc + dphi / inc happens to give (issue 17).
                  const double fe = spec_.offset(std::atan2(pe.y(), pe.x())) / inc;  // [0, turn)
                  if (!std::isfinite(fe)) continue;
                  // The segment from fc to fe the shorter way round (positions in beams from the
                  // first edge): [lo, hi], or, when that is more than half a turn, the rest of
                  // the circle, [hi, turn] and [0, lo], through the first edge and, for a partial
                  // circle, the gap (which way a half-turn segment goes is a tie). Decided on the
                  // positions, so a rounding of an angle never turns a tiny footprint into most
                  // of the circle. The beams b whose aperture [b + 1/2 - a, b + 1/2 + a] meets a
                  // piece (for the whole bin, a = 1/2, the bin is half-open as a point's is:
                  // b >= floor(lo)) are an integer range per piece, clamped to the spec's beams.
                  // So a pixel costs O(n_beams) however large its footprint; a loop stepping a
                  // double position from lo to hi never ended once positions passed 2^53 (a tiny
                  // angle_increment: turn ~ 1e20 beams).
                  const double lo = std::min(fc, fe), hi = std::max(fc, fe);
                  double pieces[2][2] = {{lo, hi}, {1.0, 0.0}};  // the second: empty
                  if (hi - lo > 0.5 * turn)
                    pieces[0][0] = 0.0, pieces[0][1] = lo, pieces[1][0] = hi, pieces[1][1] = turn;
                  for (const auto& pc : pieces) {
                    if (!(pc[0] <= pc[1])) continue;  // an empty piece
                    const double b_lo =
                        std::max({0.0, std::ceil(pc[0] - 0.5 - a), std::floor(pc[0])});
                    const double b_hi = std::min(n - 1.0, std::floor(pc[1] - 0.5 + a));
                    if (!(b_lo <= b_hi)) continue;  // both in [0, n - 1] past this test
                    for (int b = static_cast<int>(b_lo), e = static_cast<int>(b_hi); b <= e; ++b)
                      if (b != bc) Binner<C>::keep_min(o, b, re);  // bc holds the centre
                  }
                }
              });
            }
          };

          // A strided row is gathered first (scale 1 then keeps the values bit for bit).
          auto row_src = [&](Eigen::Index v) {
            const T* row = D.data + v * D.row_stride;
            if (D.col_stride == 1) return row;
            for (Eigen::Index u = 0; u < W; ++u) rowbuf[u] = row[u * D.col_stride];
            return static_cast<const T*>(rowbuf.data());
          };

          if (sw.ok) {  // the column sweep (build_sweep)
            const T none = raw_val<T>(raw_top<T>());
            std::vector<T> acc(W, none), accmax(W, T(0));
            for (Eigen::Index v = v0; v < v1; ++v)
              sweep_row(W, row_src(v), sw.lo[v], sw.hi[v], sw.cap.data(), acc.data(),
                        accmax.data());
            const C rx = tab.rowx[0], ry = tab.rowy[0];  // the same sums in every row (level)
            auto take = [&](Eigen::Index u, T x, std::int32_t b) {
              if (b < 0) return;
              const C dv = static_cast<C>(x) * scale;
              const C Xv = dv * (cxp[u] + rx) + tx, Yv = dv * (cyp[u] + ry) + ty;
              Binner<C>::keep_min(bins, b, std::sqrt(Xv * Xv + Yv * Yv));
            };
            std::vector<Eigen::Index> mixed;  // columns decided pixel by pixel
            for (Eigen::Index u = 0; u < W; ++u) {
              const std::int64_t k = raw_key(acc[u]);
              if (k >= sw.collo[u]) {  // every pixel in the last segment, or beyond range_max
                if (k <= sw.colhi[u]) take(u, acc[u], sw.code[u]);
                continue;
              }
              // The column's keys lie in [k, kx] (kx below the cap: not clipped). If that
              // interval is on one side of min_depth and range_min and inside one segment, its
              // pixels are decided together as the pixel-by-pixel pass below would.
              const std::int64_t kx = raw_key(accmax[u]);
              if (kx < sw.colhi[u]) {
                const std::ptrdiff_t s = sw.segment(u, k);
                const bool one = s >= 0 && kx <= sw.seg_khi[s];
                if (one && kx < sw.tck[u]) {  // all too close
                  if (sw.seg_code[s] >= 0)
                    Binner<C>::keep_min(bins, sw.seg_code[s], kTooCloseValue);
                  continue;
                }
                if (k >= sw.tck[u] && kx < sw.rlo[u]) continue;  // all nearer than range_min
                if (one && k >= sw.tck[u] && k >= sw.rlo[u]) {
                  take(u, acc[u], sw.seg_code[s]);
                  continue;
                }
              }
              mixed.push_back(u);
              acc[u] = none;
            }
            if (mixed.empty()) return;
            // The mixed columns, row by row over the span [ua, W): per segment of a column, its
            // "slot", the keys of the segment inside the range band and at or beyond min_depth;
            // the minimum of a row's in-window values in each slot, in vector lanes (slot_row),
            // without a branch per pixel (on unrelated neighbouring depths, the bench's random
            // scene, the scalar pass mispredicted about every third pixel: docs/benchmarks.md).
            // The in-window pixels in no slot but in the band or too close (between segments:
            // the exact kernel; too close: mark the segment) are flagged (flag_row) and go one
            // by one through the scalar pass below. Columns of the span that are not mixed have
            // empty slots and bands. Float images keep the scalar pass for every in-window
            // pixel: with 8 lanes and float compares the slots were no faster there (measured,
            // docs/benchmarks.md).
            constexpr bool kSlots = std::is_integral<T>::value;
            // The passes run over runs of mixed columns (gaps of up to kGap columns joined),
            // each with as many slots as its columns have segments at most, and each a multiple
            // of kGap columns long where the row allows (no scalar remainder loop: sixteen
            // uint16 lanes per AVX2 instruction).
            constexpr Eigen::Index kGap = 16;
            const Eigen::Index ua = mixed.front(), span = W - ua;
            std::vector<SlotRun> runs;
            std::vector<T> slo, shi, smin, blo, bhi, chi, hit, fl;
            if constexpr (kSlots) {
              std::size_t J = 0;
              for (Eigen::Index u : mixed) J = std::max(J, sw.seg_off[u + 1] - sw.seg_off[u]);
              slo.assign(J * span, none), shi.assign(J * span, T(0)), smin.assign(J * span, none);
              blo.assign(span, none), bhi.assign(span, T(0)), chi.assign(span, T(0));
              hit.assign(span, T(0)), fl.assign(span, T(0));
              for (Eigen::Index u : mixed) {
                const Eigen::Index c = u - ua;
                const std::int64_t bl = std::max(sw.rlo[u], sw.tck[u]), bh = sw.colhi[u];
                for (std::size_t i = sw.seg_off[u], j = 0; i < sw.seg_off[u + 1]; ++i, ++j) {
                  const std::int64_t a = std::max(sw.seg_klo[i], bl);
                  const std::int64_t b = std::min(sw.seg_khi[i], bh);
                  if (a > b) continue;
                  slo[j * span + c] = raw_val<T>(a), shi[j * span + c] = raw_val<T>(b);
                }
                if (sw.rlo[u] <= bh) blo[c] = raw_val<T>(sw.rlo[u]), bhi[c] = raw_val<T>(bh);
                if (sw.tck[u] > 0) chi[c] = raw_val<T>(sw.tck[u] - 1);
                const std::size_t m = sw.seg_off[u + 1] - sw.seg_off[u];
                if (!runs.empty() && c - runs.back().b < kGap) {
                  runs.back().b = c + 1, runs.back().slots = std::max(runs.back().slots, m);
                } else {
                  runs.push_back({c, c + 1, m});
                }
              }
              for (SlotRun& r : runs)  // the padding columns have empty slots and bands
                r.b = std::min(r.a + (r.b - r.a + kGap - 1) / kGap * kGap, span);
            }
            std::vector<T> segmin(sw.seg_klo.size(), none);
            std::vector<unsigned char> segclose(too_close ? sw.seg_klo.size() : 0, 0);
            for (Eigen::Index v = v0; v < v1; ++v) {
              const T* src = row_src(v);
              const T lo = sw.lo[v], hi = sw.hi[v];
              bool any = !kSlots;  // float images: every row goes through the scalar pass
              if constexpr (kSlots) {
                for (const SlotRun& r : runs) {
                  const Eigen::Index n = r.b - r.a;
                  const T* x = src + ua + r.a;
                  std::fill(hit.begin() + r.a, hit.begin() + r.b, T(0));
                  for (std::size_t j = 0; j < r.slots; ++j) {
                    const std::size_t o = j * span + r.a;
                    slot_row(n, x, lo, hi, slo.data() + o, shi.data() + o, smin.data() + o,
                             hit.data() + r.a);
                  }
                  any |= flag_row(n, x, lo, hi, blo.data() + r.a, bhi.data() + r.a,
                                  chi.data() + r.a, hit.data() + r.a, fl.data() + r.a);
                }
              }
              if (!any) continue;
              cols.clear();
              for (Eigen::Index u : mixed) {
                const T x = src[u];
                if (kSlots ? fl[u - ua] == T(0) : !((x >= lo) & (x <= hi))) continue;
                const std::int64_t k = raw_key(x);
                if (k >= sw.collo[u]) {
                  if (k <= sw.colhi[u]) acc[u] = x < acc[u] ? x : acc[u];
                  continue;
                }
                const bool close = k < sw.tck[u];
                if (!close && ((k < sw.rlo[u]) | (k > sw.colhi[u]))) continue;
                const std::ptrdiff_t s = sw.segment(u, k);
                if (s < 0)
                  cols.push_back(u);
                else if (close)
                  segclose[s] = 1;
                else
                  segmin[s] = x < segmin[s] ? x : segmin[s];
              }
              if (!cols.empty())
                exact(v, tab.rowx[v], tab.rowy[v], tab.rowz[v],
                      [&](Eigen::Index u) { return static_cast<C>(src[u]) * scale; });
            }
            for (Eigen::Index u : mixed) {
              if (acc[u] != none) take(u, acc[u], sw.code[u]);
              for (std::size_t s = sw.seg_off[u], j = 0; s < sw.seg_off[u + 1]; ++s, ++j) {
                if (kSlots && smin[j * span + (u - ua)] != none)
                  take(u, smin[j * span + (u - ua)], sw.seg_code[s]);
                if (segmin[s] != none) take(u, segmin[s], sw.seg_code[s]);
                if (too_close && segclose[s] && sw.seg_code[s] >= 0)
                  Binner<C>::keep_min(bins, sw.seg_code[s], kTooCloseValue);
              }
            }
            return;
          }

          for (Eigen::Index v = v0; v < v1; ++v) {
            const C rx = tab.rowx[v], ry = tab.rowy[v], rz = tab.rowz[v];
            const T* src = row_src(v);
            auto depth_at = [&](Eigen::Index u) { return static_cast<C>(src[u]) * scale; };
            // The fast pass over every column (complex columns' values are ignored): valid pixels
            // beyond dsafe fold into their column's minimum of x^2 + y^2; the others are flagged.
            const C dlo = tab.windows ? tab.dlo[v] : C(0), dhi = tab.windows ? tab.dhi[v] : C(0);
            auto fast = [&](auto close, auto window) {
              return fast_row<C, decltype(close)::value, decltype(window)::value>(
                  W, src, scale, cxp, cyp, czp, dsp, too_close ? tcd.data() : nullptr, rx, ry, rz,
                  tx, ty, tz, zlo, zhi, r2lo, r2hi, dlo, dhi, colmin.data(), exc.data());
            };
            using Yes = std::true_type;
            using No = std::false_type;
            const bool any = too_close ? (tab.windows ? fast(Yes{}, Yes{}) : fast(Yes{}, No{}))
                                       : (tab.windows ? fast(No{}, Yes{}) : fast(No{}, No{}));
            const C* ex = exc.data();
            cols.assign(tab.complex_cols.begin(), tab.complex_cols.end());
            if (any) {
              if (too_close) {
                for (Eigen::Index u = 0; u < W; ++u)
                  if (ex[u] != C(0)) cols.push_back(u);
              } else {
                for (Eigen::Index u : tab.risky_cols)
                  if (ex[u] != C(0)) cols.push_back(u);
              }
            }
            if (!cols.empty()) exact(v, rx, ry, rz, depth_at);
          }
          for (Eigen::Index u = 0; u < W; ++u)
            if (tab.beam[u] >= 0 && colmin[u] < kInfC)
              Binner<C>::keep_min(bins, tab.beam[u], std::sqrt(colmin[u]));
        });
      });
  finish(*this, options_.mark_unseen ? &tab.unseen : nullptr, out);
}

Eigen::VectorXf Homogenizer::homogenize(
    const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>& points)
    const {
  PointsView<float> v;
  v.data = points.data();
  v.rows = 1;
  v.cols = points.rows();
  v.col_stride = points.outerStride();
  v.coord_stride = 1;
  Eigen::VectorXf out(spec_.n_beams());
  homogenize(v, out.data());
  return out;
}

Eigen::VectorXf homogenize(
    const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>& points,
    const ScanSpec& spec, const Eigen::Matrix4d& extrinsic, double min_height, double max_height) {
  return Homogenizer(spec, extrinsic, min_height, max_height).homogenize(points);
}

template void Homogenizer::homogenize<float>(const PointsView<float>&, float*) const;
template void Homogenizer::homogenize<double>(const PointsView<double>&, float*) const;
template void Homogenizer::from_depth<float>(const DepthView<float>&, const PinholeIntrinsics&,
                                             bool, float*) const;
template void Homogenizer::from_depth<double>(const DepthView<double>&, const PinholeIntrinsics&,
                                              bool, float*) const;
template void Homogenizer::from_depth<std::uint16_t>(const DepthView<std::uint16_t>&,
                                                     const PinholeIntrinsics&, bool, float*) const;

}  // namespace hsr
