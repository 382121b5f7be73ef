#include "hsr/homogenize.hpp"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <type_traits>
#include <vector>

namespace hsr {
namespace {

// Points are processed in chunks: a branch-free, vectorizable pass computes each point's beam
// and range into small buffers, then a scalar pass scatters them into the beams. The scatter
// (a min into one of n beams) cannot be vectorized; the pass before it carries the cost.
constexpr int kChunk = 256;
constexpr std::int32_t kDrop = -1;   // filtered out, or outside every beam
constexpr std::int32_t kExact = -2;  // too close to a bin edge for the fast angle: redo exactly
constexpr std::int32_t kSplat = -3;  // depth footprint may cross a bin edge: splat it exactly
// Below this many points per thread, starting a thread costs more than it saves.
constexpr Eigen::Index kMinPointsPerThread = 32768;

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

// The per-call constants of binning, in the compute precision T.
template <typename T>
struct Binner {
  const ScanSpec* spec;
  T R[9], t[3];
  T zmin, zmax, rmin, rmax;
  T start, inv_inc;
  // The fast angle is trusted only this far (in units of beams) from a bin edge; its error is
  // the polynomial's plus a few roundings of values up to 2*pi, well under this margin.
  T margin;
  std::int32_t n;
  bool full;

  Binner(const Homogenizer& h) : spec(&h.spec()) {
    const Eigen::Matrix4d& E = h.extrinsic();
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) R[3 * i + j] = static_cast<T>(E(i, j));
      t[i] = static_cast<T>(E(i, 3));
    }
    zmin = static_cast<T>(h.min_height());
    zmax = static_cast<T>(h.max_height());
    rmin = static_cast<T>(spec->range_min());
    rmax = static_cast<T>(spec->range_max());
    const double inc = spec->angle_increment();
    double s = std::remainder(spec->angle_min() - 0.5 * inc, kTwoPi);  // in [-pi, pi]
    if (s >= kPi) s -= kTwoPi;
    start = static_cast<T>(s);
    inv_inc = static_cast<T>(1.0 / inc);
    margin = static_cast<T>((std::is_same<T, float>::value ? 1e-5 : 1e-6) / inc);
    n = spec->n_beams();
    full = spec->full_circle();
  }

  // Vectorizable. X, Y, Z: robot-frame points; hw (optional): footprint half-width numerator,
  // in beams times range (divided by r below). Writes a beam index or a code, and the range.
  // The vectorizable kernel. X, Y, Z: robot-frame points; hw (footprint only): the
  // footprint's half-width numerator in beams times metres (divided by r here). Writes a beam
  // index or a code, and the range. Two loops, no calls, no short-circuits, selects on T only:
  // shaped for the auto-vectorizer. kFloor: std::floor vectorizes (SSE4.1 and up); else the
  // truncating cast does (f >= 0 here, so both are floor).
  template <bool kFootprint, bool kFloor>
  void classify(int m, const T* __restrict X, const T* __restrict Y,
                       const T* __restrict Z, const T* __restrict hw,
                       std::int32_t* __restrict idx, T* __restrict r) const {
    constexpr T kPiT = T(kPi), kHalfPiT = T(kPi / 2), kTwoPiT = T(kTwoPi);
    constexpr T kMaxT = std::numeric_limits<T>::max();
    const T zlo = zmin, zhi = zmax, rlo = rmin, rhi = rmax, s0 = start, ii = inv_inc;
    const T nf = static_cast<T>(n), lastf = static_cast<T>(full ? n - 1 : kDrop);
    const T nearf = static_cast<T>(kFootprint ? kSplat : kExact), dropf = T(kDrop);
    const T turn = kTwoPiT * ii;  // a full turn, in beams: the wrap point is an edge too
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
      T code = (kf < nf) ? kf : lastf;
      code = (sane & (frac >= band) & (frac <= T(1) - band) & (f <= turn - band))
                 ? code
                 : nearf;
      code = ((z >= zlo) & (z <= zhi) & (std::abs(z) <= kMaxT) & (rr >= rlo) & (rr <= rhi))
                 ? code
                 : dropf;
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
    return spec->beam_index(std::atan2(static_cast<double>(y), static_cast<double>(x)));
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
    scatter(m, idx, r, bins, [&](int j, float* out) {
      const int b = exact_beam(X[j], Y[j]);
      if (b >= 0) keep_min(out, b, r[j]);
    });
  }
};

// Runtime dispatch: f(simd) runs inside an AVX2 build of itself where the CPU has AVX2
// (simd = std::true_type: the kernels use instructions up to AVX2) and in the baseline build
// (SSE2 on x86-64) elsewhere. `flatten` inlines f and all it calls into the AVX2 function so
// that they are compiled for it. Both builds compute the same values (no FMA contraction).
#if (defined(__x86_64__) || defined(__i386__)) && defined(__GNUC__)
#define HSR_DISPATCH_AVX2 1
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

// Runs body(begin, end, bins) over [0, n) split across threads, each with its own bins, and
// merges by min: the result is identical to one thread since min is exact and associative.
template <typename Body>
void parallel_bins(Eigen::Index n, Eigen::Index min_per_thread, int n_threads, int n_beams,
                   float* out, const Body& body) {
  std::fill(out, out + n_beams, std::numeric_limits<float>::infinity());
  const Eigen::Index by_size = std::max<Eigen::Index>(1, n / std::max<Eigen::Index>(1, min_per_thread));
  const int workers = static_cast<int>(std::min<Eigen::Index>(n_threads, by_size));
  if (workers <= 1) {
    body(Eigen::Index(0), n, out);
    return;
  }
  std::vector<std::vector<float>> partial(
      workers, std::vector<float>(n_beams, std::numeric_limits<float>::infinity()));
  std::vector<std::thread> threads;
  threads.reserve(workers - 1);
  const Eigen::Index step = (n + workers - 1) / workers;
  for (int w = 1; w < workers; ++w) {
    const Eigen::Index b = std::min(n, w * step), e = std::min(n, (w + 1) * step);
    threads.emplace_back([&, b, e, w] { body(b, e, partial[w].data()); });
  }
  body(Eigen::Index(0), std::min(n, step), partial[0].data());
  for (auto& th : threads) th.join();
  for (const auto& p : partial)
    for (int i = 0; i < n_beams; ++i) out[i] = std::min(out[i], p[i]);
}

template <typename T>
using Compute = std::conditional_t<std::is_same<T, double>::value, double, float>;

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
    } else {
      return;
    }
  }
  throw std::invalid_argument(os.str());
}

void check_intrinsics(const PinholeIntrinsics& K, double depth_scale) {
  const std::pair<const char*, double> positive[] = {{"fx", K.fx}, {"fy", K.fy},
                                                     {"depth_scale", depth_scale}};
  for (const auto& [name, v] : positive)
    if (!std::isfinite(v) || !(v > 0.0))
      throw std::invalid_argument(std::string(name) + " must be finite and > 0");
  if (!std::isfinite(K.cx)) throw std::invalid_argument("cx must be finite");
  if (!std::isfinite(K.cy)) throw std::invalid_argument("cy must be finite");
}

Homogenizer::Homogenizer(const ScanSpec& spec, const Eigen::Matrix4d& extrinsic,
                         double min_height, double max_height, int n_threads)
    : spec_(spec),
      extrinsic_(extrinsic),
      min_height_(min_height),
      max_height_(max_height),
      n_threads_(n_threads) {
  check_rigid(extrinsic, "extrinsic");
  if (std::isnan(min_height) || std::isnan(max_height))
    throw std::invalid_argument("min_height and max_height must not be NaN");
  if (min_height > max_height) throw std::invalid_argument("min_height must be <= max_height");
  if (n_threads < 0) throw std::invalid_argument("n_threads must be >= 0 (0: all cores)");
  if (n_threads == 0) n_threads_ = std::max(1u, std::thread::hardware_concurrency());
}

template <typename T>
void Homogenizer::homogenize(const PointsView<T>& P, float* out) const {
  using C = Compute<T>;
  const Binner<C> bin(*this);
  const Eigen::Index total = P.rows * P.cols;
  const bool dense = P.col_stride == 3 && P.coord_stride == 1;
  parallel_bins(total, kMinPointsPerThread, n_threads_, spec_.n_beams(), out,
                [&](Eigen::Index begin, Eigen::Index end, float* bins) {
                 run_dispatched([&](auto simd) {
                  constexpr bool kSimd = decltype(simd)::value;
                  alignas(64) C x[kChunk], y[kChunk], z[kChunk], X[kChunk], Y[kChunk], Z[kChunk],
                      r[kChunk];
                  alignas(64) std::int32_t idx[kChunk];
                  Eigen::Index i = begin;
                  while (i < end) {
                    // A chunk never crosses a row, so a row's points are one strided run.
                    const Eigen::Index row = i / P.cols, col = i % P.cols;
                    const int m = static_cast<int>(std::min<Eigen::Index>(
                        {Eigen::Index(kChunk), end - i, P.cols - col}));
                    const T* p = P.data + row * P.row_stride + col * P.col_stride;
                    if (dense) {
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
                    bin.template classify<false, kSimd>(m, X, Y, Z, nullptr, idx, r);
                    bin.scatter(m, idx, r, X, Y, bins);
                    i += m;
                  }
                 });
                });
}

template <typename T>
void Homogenizer::from_depth(const DepthView<T>& D, const PinholeIntrinsics& K, bool footprint,
                             float* out) const {
  check_intrinsics(K, D.scale);
  using C = Compute<T>;
  const Binner<C> bin(*this);
  const Eigen::Matrix3d R = extrinsic_.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = extrinsic_.topRightCorner<3, 1>();
  // The ray through pixel (u, v) in the robot frame is R * [(u-cx)/fx, (v-cy)/fy, 1]: a part
  // that depends on the column plus a part that depends on the row, so both are tabulated.
  // Column edges (u +- 1/2) are tabulated too, for the footprint.
  const Eigen::Index W = D.cols, H = D.rows;
  std::vector<C> colx(W), coly(W), colz(W);
  Eigen::Matrix3Xd edge(3, W + 1);
  for (Eigen::Index u = 0; u <= W; ++u)
    edge.col(u) = R.col(0) * ((u - 0.5 - K.cx) / K.fx) + R.col(2);
  for (Eigen::Index u = 0; u < W; ++u) {
    const Eigen::Vector3d c = R.col(0) * ((u - K.cx) / K.fx) + R.col(2);
    colx[u] = static_cast<C>(c.x());
    coly[u] = static_cast<C>(c.y());
    colz[u] = static_cast<C>(c.z());
  }
  // The footprint's half-length in the robot's xy plane per metre of depth; seen from the
  // origin at range r it spans at most asin(h/r) <= 1.05 h/r rad while h/r <= 1/2.
  const double h_unit = 0.5 * R.col(0).head<2>().norm() / K.fx;
  const C hw_unit = static_cast<C>(1.05 * h_unit / spec_.angle_increment());
  const double scale = D.scale;

  parallel_bins(H, std::max<Eigen::Index>(1, kMinPointsPerThread / std::max<Eigen::Index>(1, W)),
                n_threads_, spec_.n_beams(), out,
                [&](Eigen::Index v0, Eigen::Index v1, float* bins) {
                 run_dispatched([&](auto simd) {
                  constexpr bool kSimd = decltype(simd)::value;
                  alignas(64) C d[kChunk], X[kChunk], Y[kChunk], Z[kChunk], hw[kChunk],
                      r[kChunk];
                  alignas(64) std::int32_t idx[kChunk];
                  for (Eigen::Index v = v0; v < v1; ++v) {
                    const Eigen::Vector3d rowpart = R.col(1) * ((v - K.cy) / K.fy);
                    const C rx = static_cast<C>(rowpart.x()), ry = static_cast<C>(rowpart.y()),
                            rz = static_cast<C>(rowpart.z());
                    const C tx = static_cast<C>(t.x()), ty = static_cast<C>(t.y()),
                            tz = static_cast<C>(t.z());
                    const T* row = D.data + v * D.row_stride;
                    for (Eigen::Index u0 = 0; u0 < W; u0 += kChunk) {
                      const int m = static_cast<int>(std::min<Eigen::Index>(kChunk, W - u0));
                      for (int j = 0; j < m; ++j) {
                        const C dv = static_cast<C>(row[(u0 + j) * D.col_stride]) *
                                     static_cast<C>(scale);
                        // No return: NaN makes classify drop the point.
                        d[j] = (dv > C(0)) ? dv : std::numeric_limits<C>::quiet_NaN();
                      }
                      for (int j = 0; j < m; ++j) {
                        const Eigen::Index u = u0 + j;
                        X[j] = d[j] * (colx[u] + rx) + tx;
                        Y[j] = d[j] * (coly[u] + ry) + ty;
                        Z[j] = d[j] * (colz[u] + rz) + tz;
                        hw[j] = d[j] * hw_unit;
                      }
                      if (!footprint) {
                        bin.template classify<false, kSimd>(m, X, Y, Z, nullptr, idx, r);
                        bin.scatter(m, idx, r, X, Y, bins);
                        continue;
                      }
                      bin.template classify<true, kSimd>(m, X, Y, Z, hw, idx, r);
                      bin.scatter(m, idx, r, bins, [&](int j, float* out) {
                        // The centre, exactly, then every beam between it and each edge of the
                        // pixel, which takes that edge's range (the nearer side wins).
                        const double phi_c = std::atan2(double(Y[j]), double(X[j]));
                        const int bc = spec_.beam_index(phi_c);
                        if (bc >= 0) Binner<C>::keep_min(out, bc, r[j]);
                        const double inc = spec_.angle_increment();
                        const double off_c = spec_.offset(phi_c);
                        const double kc = std::floor(off_c / inc);
                        const double first = spec_.angle_min() - 0.5 * inc;
                        for (int side = 0; side < 2; ++side) {
                          const Eigen::Vector3d pe =
                              double(d[j]) * (edge.col(u0 + j + side) + rowpart) + t;
                          const double dphi =
                              std::remainder(std::atan2(pe.y(), pe.x()) - phi_c, kTwoPi);
                          const double ke = std::floor((off_c + dphi) / inc);
                          const double re = std::clamp(std::hypot(pe.x(), pe.y()),
                                                       spec_.range_min(), spec_.range_max());
                          const int step = ke > kc ? 1 : -1;
                          const int count =
                              static_cast<int>(std::min(std::abs(ke - kc), double(bin.n)));
                          for (int k = 1; k <= count; ++k) {
                            const int b = spec_.beam_index(first + (kc + step * k + 0.5) * inc);
                            if (b >= 0) Binner<C>::keep_min(out, b, re);
                          }
                        }
                      });
                    }
                  }
                 });
                });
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
    const ScanSpec& spec, const Eigen::Matrix4d& extrinsic, double min_height,
    double max_height) {
  return Homogenizer(spec, extrinsic, min_height, max_height).homogenize(points);
}

template void Homogenizer::homogenize<float>(const PointsView<float>&, float*) const;
template void Homogenizer::homogenize<double>(const PointsView<double>&, float*) const;
template void Homogenizer::from_depth<float>(const DepthView<float>&, const PinholeIntrinsics&,
                                             bool, float*) const;
template void Homogenizer::from_depth<double>(const DepthView<double>&, const PinholeIntrinsics&,
                                              bool, float*) const;
template void Homogenizer::from_depth<std::uint16_t>(const DepthView<std::uint16_t>&,
                                                     const PinholeIntrinsics&, bool,
                                                     float*) const;

}  // namespace hsr
