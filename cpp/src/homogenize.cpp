#include "hsr/homogenize.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "hsr/binner.hpp"
#include "hsr/depth_pass.hpp"
#include "hsr/depth_tables.hpp"

namespace hsr {
namespace {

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
  using namespace detail;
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
  using C = detail::Compute<T>;
  check_intrinsics(K, D.scale);
  const auto geometry =
      detail::depth_geometry<T, C>(*this, *depth_cache_, D.cols, D.rows, K, D.scale, footprint);
  const detail::DepthPass<T> pass(*this, D, K, footprint, geometry);
  const Eigen::Index rows_per_task =
      std::max<Eigen::Index>(1, detail::kMinPointsPerThread / std::max<Eigen::Index>(1, D.cols));
  detail::parallel_bins(D.rows, rows_per_task, n_threads_, spec_.n_beams(), out,
                        [&](Eigen::Index v0, Eigen::Index v1, float* bins) {
                          if (pass.sw.ok)
                            detail::sweep_rows(pass, v0, v1, bins);
                          else
                            detail::scan_rows(pass, v0, v1, bins);
                        });
  detail::finish(*this, options_.mark_unseen ? &pass.tab.unseen : nullptr, out);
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
