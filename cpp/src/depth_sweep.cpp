#include <algorithm>
#include <cmath>
#include <type_traits>

#include "hsr/depth_pass.hpp"

namespace hsr::detail {
namespace {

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

// One slot of the mixed columns' pass over one row of an integer image (see ColumnSweep): per
// column, the minimum of the values inside both the row's window [lo, hi] and the column's slot
// [slo, shi] (others: raw_top) into mn, and hit set to all ones where the value was in the
// slot. flag_row then sets fl to all ones where a value inside the window is in no slot but in
// the range band [blo, bhi] or too close (<= chi), and says whether any is. Shaped like
// sweep_row for the auto-vectorizer (bit masks, 16 uint16 lanes per AVX2 instruction); an
// empty slot or band is [raw_top, 0].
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

// A run of mixed columns for slot_row and flag_row: columns [a, b) of the span, and the most
// segments a column of it has.
struct SlotRun {
  Eigen::Index a, b;
  std::size_t slots;
};

// The column sweep (build_sweep) of one task's rows [v0, v1): every row folds into per-column
// minima and maxima of the in-window raw values (reduce); a column whose pixels the segments
// decide together goes to its beam from them (decide); the others ("mixed") are read again,
// row by row: per segment's slot in vector lanes for integer images (slot_row, flag_row), one
// by one for the flagged pixels and for float images, the pixels between segments through the
// exact kernel (mixed_row); the slots' and segments' minima go to their beams at the end
// (emit_mixed).
template <typename T>
class ColumnSweep {
  using C = Compute<T>;
  // Float images keep the scalar pass for every in-window pixel of a mixed column: with 8
  // lanes and float compares the slots were no faster there (docs/benchmarks.md).
  static constexpr bool kSlots = std::is_integral<T>::value;
  // The slot passes run over runs of mixed columns (gaps of up to kGap columns joined), each a
  // multiple of kGap columns long where the row allows (no scalar remainder loop: sixteen
  // uint16 lanes per AVX2 instruction).
  static constexpr Eigen::Index kGap = 16;

 public:
  ColumnSweep(const DepthPass<T>& p, Eigen::Index v0, Eigen::Index v1, float* bins)
      : p_(p), sw_(p.sw), tab_(p.tab), v0_(v0), v1_(v1), W_(p.tab.W), bins_(bins), rows_(p.D) {}

  void run() {
    run_dispatched([&](auto) { reduce(); });
    decide();
    if (mixed_.empty()) return;
    if constexpr (kSlots) prepare_slots();
    segmin_.assign(sw_.seg_klo.size(), none_);
    segclose_.assign(p_.too_close ? sw_.seg_klo.size() : 0, 0);
    run_dispatched([&](auto) {
      for (Eigen::Index v = v0_; v < v1_; ++v) mixed_row(v);
    });
    emit_mixed();
  }

 private:
  const T none_ = raw_val<T>(raw_top<T>());

  // Raw value x of column u into beam b (b < 0: nothing): its range, as the fast pass has it.
  void take(Eigen::Index u, T x, std::int32_t b) const {
    if (b < 0) return;
    const C dv = p_.depth(x);
    const C rx = tab_.rowx[0], ry = tab_.rowy[0];  // the same sums in every row (level)
    const C Xv = dv * (tab_.colx[u] + rx) + p_.tx, Yv = dv * (tab_.coly[u] + ry) + p_.ty;
    Binner<C>::keep_min(bins_, b, std::sqrt(Xv * Xv + Yv * Yv));
  }

  void reduce() {
    acc_.assign(W_, none_);
    accmax_.assign(W_, T(0));
    for (Eigen::Index v = v0_; v < v1_; ++v)
      sweep_row(W_, rows_(v), sw_.lo[v], sw_.hi[v], sw_.cap.data(), acc_.data(), accmax_.data());
  }

  void decide() {
    for (Eigen::Index u = 0; u < W_; ++u) {
      const std::int64_t k = raw_key(acc_[u]);
      if (k >= sw_.collo[u]) {  // every pixel in the last segment, or beyond range_max
        if (k <= sw_.colhi[u]) take(u, acc_[u], sw_.code[u]);
        continue;
      }
      // The column's keys lie in [k, kx] (kx below the cap: not clipped). If that interval is
      // on one side of min_depth and range_min and inside one segment, its pixels are decided
      // together as the pixel-by-pixel pass would.
      const std::int64_t kx = raw_key(accmax_[u]);
      if (kx < sw_.colhi[u]) {
        const std::ptrdiff_t s = sw_.segment(u, k);
        const bool one = s >= 0 && kx <= sw_.seg_khi[s];
        if (one && kx < sw_.tck[u]) {  // all too close
          if (sw_.seg_code[s] >= 0) Binner<C>::keep_min(bins_, sw_.seg_code[s], kTooCloseValue);
          continue;
        }
        if (k >= sw_.tck[u] && kx < sw_.rlo[u]) continue;  // all nearer than range_min
        if (one && k >= sw_.tck[u] && k >= sw_.rlo[u]) {
          take(u, acc_[u], sw_.seg_code[s]);
          continue;
        }
      }
      mixed_.push_back(u);
      acc_[u] = none_;
    }
  }

  // Per segment of a mixed column, its slot: the keys of the segment inside the range band and
  // at or beyond min_depth, over the span [ua_, W) of columns from the first mixed one; the
  // band and the too-close keys of the columns for flag_row; and the runs.
  void prepare_slots() {
    ua_ = mixed_.front(), span_ = W_ - ua_;
    std::size_t J = 0;
    for (Eigen::Index u : mixed_) J = std::max(J, sw_.seg_off[u + 1] - sw_.seg_off[u]);
    slo_.assign(J * span_, none_), shi_.assign(J * span_, T(0)), smin_.assign(J * span_, none_);
    blo_.assign(span_, none_), bhi_.assign(span_, T(0)), chi_.assign(span_, T(0));
    hit_.assign(span_, T(0)), fl_.assign(span_, T(0));
    for (Eigen::Index u : mixed_) {
      const Eigen::Index c = u - ua_;
      const std::int64_t bl = std::max(sw_.rlo[u], sw_.tck[u]), bh = sw_.colhi[u];
      for (std::size_t i = sw_.seg_off[u], j = 0; i < sw_.seg_off[u + 1]; ++i, ++j) {
        const std::int64_t a = std::max(sw_.seg_klo[i], bl);
        const std::int64_t b = std::min(sw_.seg_khi[i], bh);
        if (a > b) continue;
        slo_[j * span_ + c] = raw_val<T>(a), shi_[j * span_ + c] = raw_val<T>(b);
      }
      if (sw_.rlo[u] <= bh) blo_[c] = raw_val<T>(sw_.rlo[u]), bhi_[c] = raw_val<T>(bh);
      if (sw_.tck[u] > 0) chi_[c] = raw_val<T>(sw_.tck[u] - 1);
      const std::size_t m = sw_.seg_off[u + 1] - sw_.seg_off[u];
      if (!runs_.empty() && c - runs_.back().b < kGap) {
        runs_.back().b = c + 1, runs_.back().slots = std::max(runs_.back().slots, m);
      } else {
        runs_.push_back({c, c + 1, m});
      }
    }
    for (SlotRun& r : runs_)  // the padding columns have empty slots and bands
      r.b = std::min(r.a + (r.b - r.a + kGap - 1) / kGap * kGap, span_);
  }

  // The slots' minima of row v's in-window values (integer images); true if a pixel is flagged.
  bool slot_pass(const T* src, T lo, T hi) {
    bool any = false;
    for (const SlotRun& r : runs_) {
      const Eigen::Index n = r.b - r.a;
      const T* x = src + ua_ + r.a;
      std::fill(hit_.begin() + r.a, hit_.begin() + r.b, T(0));
      for (std::size_t j = 0; j < r.slots; ++j) {
        const std::size_t o = j * span_ + r.a;
        slot_row(n, x, lo, hi, slo_.data() + o, shi_.data() + o, smin_.data() + o,
                 hit_.data() + r.a);
      }
      any |= flag_row(n, x, lo, hi, blo_.data() + r.a, bhi_.data() + r.a, chi_.data() + r.a,
                      hit_.data() + r.a, fl_.data() + r.a);
    }
    return any;
  }

  // Row v of the mixed columns: the slots (integer images), then pixel by pixel the flagged
  // ones (every in-window one for float images) into the column's last segment, a segment's
  // minimum, a segment's too-close mark, or the exact kernel (between segments).
  void mixed_row(Eigen::Index v) {
    const T* src = rows_(v);
    const T lo = sw_.lo[v], hi = sw_.hi[v];
    bool any = !kSlots;
    if constexpr (kSlots) any = slot_pass(src, lo, hi);
    if (!any) return;
    cols_.clear();
    for (Eigen::Index u : mixed_) {
      const T x = src[u];
      if (kSlots ? fl_[u - ua_] == T(0) : !((x >= lo) & (x <= hi))) continue;
      const std::int64_t k = raw_key(x);
      if (k >= sw_.collo[u]) {
        if (k <= sw_.colhi[u]) acc_[u] = x < acc_[u] ? x : acc_[u];
        continue;
      }
      const bool close = k < sw_.tck[u];
      if (!close && ((k < sw_.rlo[u]) | (k > sw_.colhi[u]))) continue;
      const std::ptrdiff_t s = sw_.segment(u, k);
      if (s < 0)
        cols_.push_back(u);
      else if (close)
        segclose_[s] = 1;
      else
        segmin_[s] = x < segmin_[s] ? x : segmin_[s];
    }
    if (!cols_.empty()) exact_pixels(p_, v, src, cols_, bins_);
  }

  void emit_mixed() {
    for (Eigen::Index u : mixed_) {
      if (acc_[u] != none_) take(u, acc_[u], sw_.code[u]);
      for (std::size_t s = sw_.seg_off[u], j = 0; s < sw_.seg_off[u + 1]; ++s, ++j) {
        if (kSlots && smin_[j * span_ + (u - ua_)] != none_)
          take(u, smin_[j * span_ + (u - ua_)], sw_.seg_code[s]);
        if (segmin_[s] != none_) take(u, segmin_[s], sw_.seg_code[s]);
        if (p_.too_close && segclose_[s] && sw_.seg_code[s] >= 0)
          Binner<C>::keep_min(bins_, sw_.seg_code[s], kTooCloseValue);
      }
    }
  }

  const DepthPass<T>& p_;
  const SweepTablesT<T, C>& sw_;
  const DepthTablesT<C>& tab_;
  const Eigen::Index v0_, v1_, W_;
  float* bins_;
  RowSource<T> rows_;
  std::vector<T> acc_, accmax_;      // per column: the minimum and clipped maximum in-window value
  std::vector<Eigen::Index> mixed_;  // columns decided pixel by pixel
  std::vector<Eigen::Index> cols_;   // a row's pixels for the exact kernel
  Eigen::Index ua_ = 0, span_ = 0;
  std::vector<SlotRun> runs_;
  std::vector<T> slo_, shi_, smin_, blo_, bhi_, chi_, hit_, fl_;
  std::vector<T> segmin_;
  std::vector<unsigned char> segclose_;
};

}  // namespace

template <typename T>
void sweep_rows(const DepthPass<T>& p, Eigen::Index v0, Eigen::Index v1, float* bins) {
  ColumnSweep<T>(p, v0, v1, bins).run();
}

template void sweep_rows<std::uint16_t>(const DepthPass<std::uint16_t>&, Eigen::Index, Eigen::Index,
                                        float*);
template void sweep_rows<float>(const DepthPass<float>&, Eigen::Index, Eigen::Index, float*);
template void sweep_rows<double>(const DepthPass<double>&, Eigen::Index, Eigen::Index, float*);

}  // namespace hsr::detail
