#pragma once
// The depth path's tables, computed once per image geometry and reused (docs/method.md,
// "Depth images"): the per-column tables of any camera (DepthTablesT) and, for a level camera,
// the column sweep's key segments (SweepTablesT); DepthCache keeps the last of each. Internal to
// the core (namespace hsr::detail).
#include <Eigen/Core>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <type_traits>
#include <vector>

#include "hsr/homogenize.hpp"

namespace hsr::detail {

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
// membership (seg_code: a beam or kDrop; see safe_depths) and, with the footprint, reaches the
// same beams (seg_splat: other beams than its own, so the segment's nearest pixel is splatted;
// see footprint_segments), and the keys between segments, which take the exact kernel.
// collo..colhi (colhi -1: none) is the part of the column's tail in the range band and at or
// beyond min_depth: the tail is the group of joined segments (seg_joined) that holds the last
// segment, from segment tail[u] on. Its pixels fold into the column's minimum, which goes
// through its segment (tail_segment; code[u] where that is the tail's one beam). rlo (range_min)
// and tck (min_depth; 0 without) are kept for the columns that have a pixel below collo ("mixed":
// decided pixel by pixel from the segments).
template <typename T, typename C>
struct SweepTablesT {
  std::shared_ptr<const DepthTablesT<C>> base;
  double scale = 0;
  bool footprint = false;
  bool ok = false;        // false: this geometry takes the per-pixel fast pass
  std::vector<T> lo, hi;  // per row
  std::vector<std::int64_t> collo, colhi, rlo, tck;  // per column
  std::vector<std::ptrdiff_t> tail;                  // per column: the tail's first segment, or -1
  // per column: the tail's beam (or kDrop) where the tail is one segment whose pixels go to its
  // beam alone; else kSplat (look the segment up)
  std::vector<std::int32_t> code;
  std::vector<T> cap;  // per column: colhi as a raw value (0 if none), the clip of the maxima
  std::vector<std::size_t> seg_off;  // column u's segments: [seg_off[u], seg_off[u + 1])
  std::vector<std::int64_t> seg_klo, seg_khi;
  std::vector<std::int32_t> seg_code;
  std::vector<unsigned char> seg_splat;  // 1: the segment's nearest pixel is splatted
  // 1: the segment follows the previous one of its column without a gap and is dominated by it
  // (every beam one of its pixels gets, the previous one's nearest pixel gives a range no
  // farther): a group of joined segments is decided by its nearest pixel
  std::vector<unsigned char> seg_joined;

  bool matches(const std::shared_ptr<const DepthTablesT<C>>& b, double s, bool fp) const {
    return base == b && scale == s && footprint == fp;
  }
  // The segment of column u's tail holding key k, for collo[u] <= k <= colhi[u].
  std::ptrdiff_t tail_segment(Eigen::Index u, std::int64_t k) const {
    std::size_t i = static_cast<std::size_t>(tail[u]);
    while (k > seg_khi[i]) ++i;
    return static_cast<std::ptrdiff_t>(i);
  }
  // The segment of column u holding key k, or -1 (between segments: the exact kernel).
  std::ptrdiff_t segment(Eigen::Index u, std::int64_t k) const {
    for (std::size_t i = seg_off[u]; i < seg_off[u + 1]; ++i)
      if (k >= seg_klo[i] && k <= seg_khi[i]) return static_cast<std::ptrdiff_t>(i);
    return -1;
  }
};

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

// The margin of the half-plane tests, in metres: 1e-5 of the largest |P| + |t| a valid point
// can have, far above the float rounding of a point P (below 1e-6 of it).
double wedge_margin(const Homogenizer& h);

// The membership interval (in beams from the first bin edge) around position f, and its
// membership (a beam or kDrop), under the Homogenizer's aperture: [lo, hi] and code.
void membership_interval(const Homogenizer& h, double f, double& lo, double& hi,
                         std::int32_t& code);

// The beams that one side of a footprint reaches: from position fc (the centre's, in beams from
// the first bin edge, in [0, turn)) to fe (the edge's) the shorter way round, as up to two
// ranges [lo, hi] of beam indices written to out (a: the aperture's half-width in beams, 1/2
// for the whole bin); returns how many.
struct BeamRange {
  int lo, hi;
};
int side_beams(double fc, double fe, double turn, double a, int n, BeamRange out[2]);

// A wedge of directions from the robot's origin: the positions [lo, hi] in beams from the
// first bin edge (hi - lo under half a turn) and its two edges' inward normals.
struct Wedge {
  double lo, hi;
  Eigen::Vector2d n1, n2;
  Wedge(const ScanSpec& spec, double lo, double hi);
};

// The depths d > 0 at which every point P = d a + t (a: each of the n_rays robot-frame
// horizontal directions, t: the camera's horizontal offset) lies at least delta inside the
// wedge, plus rel |P| (a margin relative to the point's distance). An edge with inward normal n
// gives n.P - rel |P| >= n.P - rel (d |a| + |t|) >= d m + c, with m the smallest n.a - rel |a|
// over the rays (a lower bound for every d >= 0) and c = n.t - rel |t|: d >= (delta - c) / m for
// m > 0, d <= (c - delta) / -m for m < 0. [lo, hi] (empty: lo > hi) and the smallest m of the
// two edges (slope; NaN if one is).
struct DepthInterval {
  double lo, hi, slope;
};
DepthInterval wedge_depths(const Wedge& w, const Eigen::Vector2d* rays, int n_rays,
                           const Eigen::Vector2d& t, double delta, double rel = 0.0);

template <typename C>
std::shared_ptr<const DepthTablesT<C>> build_tables(const Homogenizer& h, Eigen::Index W,
                                                    Eigen::Index H, const PinholeIntrinsics& K);

template <typename T, typename C>
std::shared_ptr<const SweepTablesT<T, C>> build_sweep(const Homogenizer& h,
                                                      std::shared_ptr<const DepthTablesT<C>> base,
                                                      double scale_d, bool footprint);

// The tables of one from_depth call: the cached ones where the geometry is the same.
template <typename T, typename C>
struct DepthGeometry {
  std::shared_ptr<const DepthTablesT<C>> tables;
  std::shared_ptr<const SweepTablesT<T, C>> sweep;
};

}  // namespace hsr::detail

namespace hsr {

// The depth tables of the last (size, intrinsics) seen, per compute precision, and the sweep
// tables per image type and footprint flag (the bench and the simulator alternate both on one
// Homogenizer), guarded by mu.
struct DepthCache {
  std::mutex mu;
  std::shared_ptr<const detail::DepthTablesT<float>> f;
  std::shared_ptr<const detail::DepthTablesT<double>> d;
  std::shared_ptr<const detail::SweepTablesT<std::uint16_t, float>> sweep_u16[2];
  std::shared_ptr<const detail::SweepTablesT<float, float>> sweep_f[2];
  std::shared_ptr<const detail::SweepTablesT<double, double>> sweep_d[2];
  auto& slot(float*) { return f; }
  auto& slot(double*) { return d; }
  auto& sweep_slot(std::uint16_t*, bool fp) { return sweep_u16[fp]; }
  auto& sweep_slot(float*, bool fp) { return sweep_f[fp]; }
  auto& sweep_slot(double*, bool fp) { return sweep_d[fp]; }
};

}  // namespace hsr

namespace hsr::detail {

// The tables for image type T (compute precision C) of size W x H under K, depth scale and
// footprint flag: the cache's where they match, else built (and cached). Thread-safe.
template <typename T, typename C>
DepthGeometry<T, C> depth_geometry(const Homogenizer& h, DepthCache& cache, Eigen::Index W,
                                   Eigen::Index H, const PinholeIntrinsics& K, double scale,
                                   bool footprint) {
  std::lock_guard<std::mutex> lock(cache.mu);
  auto& slot = cache.slot(static_cast<C*>(nullptr));
  if (!slot || !slot->matches(W, H, K)) slot = build_tables<C>(h, W, H, K);
  auto& ss = cache.sweep_slot(static_cast<T*>(nullptr), footprint);
  if (!ss || !ss->matches(slot, scale, footprint))
    ss = build_sweep<T, C>(h, slot, scale, footprint);
  return {slot, ss};
}

}  // namespace hsr::detail
