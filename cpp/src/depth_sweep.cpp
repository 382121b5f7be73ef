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

// The mixed columns' passes over one row of an integer image (see ColumnSweep), shaped like
// sweep_row for the auto-vectorizer (bit masks, 16 uint16 lanes per AVX2 instruction).
// window_row: w = the value where it lies in the row's window [lo, hi], else raw_top (which no
// slot, band or too-close bound holds), and hit cleared. slot_row, per slot: the minimum of w
// inside the column's slot [slo, shi] into mn, and hit set to all ones where w was in the slot.
// flag_row: fl set to all ones where w is in no slot but in the range band [blo, bhi] or too
// close (<= chi), and whether any is. An empty slot or band is [raw_top, 0].
template <typename T>
void window_row(Eigen::Index W, const T* __restrict x, T lo, T hi, T* __restrict w,
                T* __restrict hit) {
  static_assert(std::is_unsigned<T>::value, "none must be all ones");
  for (Eigen::Index u = 0; u < W; ++u) {
    const T v = x[u];
    const T m = static_cast<T>(-static_cast<T>((v >= lo) & (v <= hi)));
    w[u] = static_cast<T>(v | static_cast<T>(~m));
    hit[u] = 0;
  }
}

template <typename T>
void slot_row(Eigen::Index W, const T* __restrict w, const T* __restrict slo,
              const T* __restrict shi, T* __restrict mn, T* __restrict hit) {
  for (Eigen::Index u = 0; u < W; ++u) {
    const T v = w[u];
    const T m = static_cast<T>(-static_cast<T>((v >= slo[u]) & (v <= shi[u])));
    mn[u] = std::min(static_cast<T>(v | static_cast<T>(~m)), mn[u]);
    hit[u] = static_cast<T>(hit[u] | m);
  }
}

template <typename T>
bool flag_row(Eigen::Index W, const T* __restrict w, const T* __restrict blo,
              const T* __restrict bhi, const T* __restrict chi, const T* __restrict hit,
              T* __restrict fl) {
  T any = 0;  // an OR of masks: vectorizes as the selects do
  for (Eigen::Index u = 0; u < W; ++u) {
    const T v = w[u];
    const T m = static_cast<T>(-static_cast<T>(((v >= blo[u]) & (v <= bhi[u])) | (v <= chi[u])));
    fl[u] = static_cast<T>(m & static_cast<T>(~hit[u]));
    any = static_cast<T>(any | fl[u]);
  }
  return any != 0;
}

// A run of mixed columns for slot_row and flag_row: columns [a, b) of the span, and the most
// slots (groups of joined segments) a column of it has.
struct SlotRun {
  Eigen::Index a, b;
  std::size_t slots;
};

// The column sweep (build_sweep) of one task's rows [v0, v1): every row folds into per-column
// minima and maxima of the in-window raw values (reduce); a column whose pixels one group of
// joined segments decides goes to its beams from its nearest pixel (decide: the segment's beam,
// or the footprint splat of that pixel); the others ("mixed") are read again: down each column
// when they are few (mixed_columns), else row by row, per group's slot in vector lanes for
// integer images (slot_row, flag_row) and one by one for the flagged pixels and for float
// images (mixed_row); the pixels between segments go through the exact kernel, the slots' and
// segments' minima to their beams at the end (emit_mixed).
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
  // Up to this many mixed columns are read column by column (a load and a few compares per
  // pixel), not by the row passes (a vector pass per slot over a run of at least kGap columns,
  // per row).
  static constexpr std::size_t kFewColumns = 4;

 public:
  ColumnSweep(const DepthPass<T>& p, Eigen::Index v0, Eigen::Index v1, float* bins)
      : p_(p), sw_(p.sw), tab_(p.tab), v0_(v0), v1_(v1), W_(p.tab.W), bins_(bins), rows_(p.D) {}

  void run() {
    run_dispatched([&](auto) { reduce(); });
    decide();
    if (mixed_.empty()) return;
    segmin_.assign(sw_.seg_klo.size(), none_);
    segclose_.assign(p_.too_close ? sw_.seg_klo.size() : 0, none_);
    if (mixed_.size() <= kFewColumns) {
      mixed_columns();
    } else {
      if constexpr (kSlots) prepare_slots();
      run_dispatched([&](auto) {
        for (Eigen::Index v = v0_; v < v1_; ++v) mixed_row(v);
      });
    }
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

  // The pixel of raw value x in column u through the exact kernel's footprint splat: its point
  // as the exact kernel computes it (every row alike: footprint_segments).
  void splat(Eigen::Index u, T x, bool close) const {
    const C d = p_.depth(x);
    const C X = d * (tab_.colx[u] + tab_.rowx[0]) + p_.tx;
    const C Y = d * (tab_.coly[u] + tab_.rowy[0]) + p_.ty;
    const C r = close ? C(kTooCloseValue) : std::sqrt(X * X + Y * Y);
    splat_pixel(p_, u, p_.row_ray(0), X, Y, r, d, close, bins_);
  }

  // The nearest valid pixel x of segment s of column u (s < 0: none): into the segment's beam,
  // or splatted.
  void emit(Eigen::Index u, T x, std::ptrdiff_t s) const {
    if (s < 0) return;
    if (sw_.seg_splat[s])
      splat(u, x, false);
    else
      take(u, x, sw_.seg_code[s]);
  }

  // The nearest pixel x of column u's tail.
  void emit_tail(Eigen::Index u, T x) const {
    if (sw_.code[u] != kSplat)
      take(u, x, sw_.code[u]);
    else
      emit(u, x, sw_.tail_segment(u, raw_key(x)));
  }

  // A too-close pixel x of segment s of column u: the segment's beam too close, or splatted.
  void emit_close(Eigen::Index u, T x, std::ptrdiff_t s) const {
    if (sw_.seg_splat[s])
      splat(u, x, true);
    else if (sw_.seg_code[s] >= 0)
      Binner<C>::keep_min(bins_, sw_.seg_code[s], kTooCloseValue);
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
      if (k >= sw_.collo[u]) {  // every pixel in the tail, or beyond range_max
        if (k <= sw_.colhi[u]) emit_tail(u, acc_[u]);
        continue;
      }
      // The column's keys lie in [k, kx] (kx below the cap: not clipped). If that interval is
      // on one side of min_depth and range_min and inside one group of joined segments, its
      // pixels are decided by the nearest, as the pixel-by-pixel pass would decide them.
      const std::int64_t kx = raw_key(accmax_[u]);
      if (kx < sw_.colhi[u]) {
        const std::ptrdiff_t s = sw_.segment(u, k);
        const bool one = s >= 0 && kx <= sw_.seg_khi[group_end(u, s)];
        if (one && kx < sw_.tck[u]) {  // all too close
          emit_close(u, acc_[u], s);
          continue;
        }
        if (k >= sw_.tck[u] && kx < sw_.rlo[u]) continue;  // all nearer than range_min
        if (one && k >= sw_.tck[u] && k >= sw_.rlo[u]) {
          emit(u, acc_[u], s);
          continue;
        }
      }
      mixed_.push_back(u);
      acc_[u] = none_;
    }
  }

  // Per group of joined segments of a mixed column, its slot: the group's keys inside the range
  // band and at or beyond min_depth, over the span [ua_, W) of columns from the first mixed
  // one; the band and the too-close keys of the columns for flag_row; and the runs.
  void prepare_slots() {
    ua_ = mixed_.front(), span_ = W_ - ua_;
    std::size_t J = 0;
    for (Eigen::Index u : mixed_) J = std::max(J, groups(u));
    slo_.assign(J * span_, none_), shi_.assign(J * span_, T(0)), smin_.assign(J * span_, none_);
    blo_.assign(span_, none_), bhi_.assign(span_, T(0)), chi_.assign(span_, T(0));
    hit_.assign(span_, T(0)), fl_.assign(span_, T(0)), win_.assign(span_, none_);
    for (Eigen::Index u : mixed_) {
      const Eigen::Index c = u - ua_;
      const std::int64_t bl = std::max(sw_.rlo[u], sw_.tck[u]), bh = sw_.colhi[u];
      std::size_t j = 0;  // the slot: one per group of joined segments
      for (std::size_t i = sw_.seg_off[u]; i < sw_.seg_off[u + 1]; ++j) {
        const std::int64_t a = std::max(sw_.seg_klo[i], bl);
        i = group_end(u, static_cast<std::ptrdiff_t>(i));
        const std::int64_t b = std::min(sw_.seg_khi[i++], bh);
        if (a > b) continue;
        slo_[j * span_ + c] = raw_val<T>(a), shi_[j * span_ + c] = raw_val<T>(b);
      }
      if (sw_.rlo[u] <= bh) blo_[c] = raw_val<T>(sw_.rlo[u]), bhi_[c] = raw_val<T>(bh);
      // raw_top, never in a window, stays out of the too-close bound
      if (sw_.tck[u] > 0) chi_[c] = raw_val<T>(std::min(sw_.tck[u] - 1, raw_top<T>() - 1));
      if (!runs_.empty() && c - runs_.back().b < kGap) {
        runs_.back().b = c + 1, runs_.back().slots = std::max(runs_.back().slots, j);
      } else {
        runs_.push_back({c, c + 1, j});
      }
    }
    for (SlotRun& r : runs_)  // the padding columns have empty slots and bands
      r.b = std::min(r.a + (r.b - r.a + kGap - 1) / kGap * kGap, span_);
  }

  // The last segment of the group of joined segments that holds segment s of column u.
  std::size_t group_end(Eigen::Index u, std::ptrdiff_t s) const {
    auto e = static_cast<std::size_t>(s);
    while (e + 1 < sw_.seg_off[u + 1] && sw_.seg_joined[e + 1]) ++e;
    return e;
  }

  // Column u's groups of joined segments: each group's pixels are decided by its nearest one.
  std::size_t groups(Eigen::Index u) const {
    std::size_t m = 0;
    for (std::size_t i = sw_.seg_off[u]; i < sw_.seg_off[u + 1]; ++i) m += !sw_.seg_joined[i];
    return m;
  }

  // The slots' minima of row v's in-window values (integer images); true if a pixel is flagged.
  bool slot_pass(const T* src, T lo, T hi) {
    bool any = false;
    for (const SlotRun& r : runs_) {
      const Eigen::Index n = r.b - r.a;
      T* w = win_.data() + r.a;
      window_row(n, src + ua_ + r.a, lo, hi, w, hit_.data() + r.a);
      for (std::size_t j = 0; j < r.slots; ++j) {
        const std::size_t o = j * span_ + r.a;
        slot_row(n, w, slo_.data() + o, shi_.data() + o, smin_.data() + o, hit_.data() + r.a);
      }
      any |= flag_row(n, w, blo_.data() + r.a, bhi_.data() + r.a, chi_.data() + r.a,
                      hit_.data() + r.a, fl_.data() + r.a);
    }
    return any;
  }

  // One in-window pixel x of mixed column u: into the tail's minimum, its segment's minimum or
  // too-close mark; true if it lies between segments (the exact kernel's).
  bool fold(Eigen::Index u, T x) {
    const std::int64_t k = raw_key(x);
    if (k >= sw_.collo[u]) {
      if (k <= sw_.colhi[u]) acc_[u] = x < acc_[u] ? x : acc_[u];
      return false;
    }
    const bool close = k < sw_.tck[u];
    if (!close && ((k < sw_.rlo[u]) | (k > sw_.colhi[u]))) return false;
    const std::ptrdiff_t s = sw_.segment(u, k);
    if (s < 0) return true;
    if (close)
      segclose_[s] = x < segclose_[s] ? x : segclose_[s];
    else
      segmin_[s] = x < segmin_[s] ? x : segmin_[s];
    return false;
  }

  // Row v of the mixed columns: the slots (integer images), then pixel by pixel the flagged
  // ones (every in-window one for float images) through fold.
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
      if (fold(u, x)) cols_.push_back(u);
    }
    if (!cols_.empty()) exact_pixels(p_, v, src, cols_, bins_);
  }

  // The few mixed columns, each down its rows through fold; then the pixels between segments
  // through the exact kernel, row by row.
  void mixed_columns() {
    const DepthView<T>& D = p_.D;
    std::vector<std::pair<Eigen::Index, Eigen::Index>> exact;  // (row, column)
    for (Eigen::Index u : mixed_) {
      const T* col = D.data + u * D.col_stride;
      for (Eigen::Index v = v0_; v < v1_; ++v) {
        const T x = col[v * D.row_stride];
        if (((x >= sw_.lo[v]) & (x <= sw_.hi[v])) && fold(u, x)) exact.emplace_back(v, u);
      }
    }
    std::sort(exact.begin(), exact.end());
    for (std::size_t i = 0; i < exact.size();) {
      const Eigen::Index v = exact[i].first;
      cols_.clear();
      for (; i < exact.size() && exact[i].first == v; ++i) cols_.push_back(exact[i].second);
      exact_pixels(p_, v, rows_(v), cols_, bins_);
    }
  }

  void emit_mixed() {
    for (Eigen::Index u : mixed_) {
      if (acc_[u] != none_) emit_tail(u, acc_[u]);
      for (std::size_t i = sw_.seg_off[u], j = 0; !smin_.empty() && i < sw_.seg_off[u + 1]; ++j) {
        std::size_t s = i;  // the group's first segment
        while (++i < sw_.seg_off[u + 1] && sw_.seg_joined[i]) {
        }
        const T x = smin_[j * span_ + (u - ua_)];
        if (x == none_) continue;
        while (raw_key(x) > sw_.seg_khi[s]) ++s;  // the segment of the group holding x
        emit(u, x, static_cast<std::ptrdiff_t>(s));
      }
      for (std::size_t s = sw_.seg_off[u]; s < sw_.seg_off[u + 1]; ++s) {
        const auto seg = static_cast<std::ptrdiff_t>(s);
        if (segmin_[s] != none_) emit(u, segmin_[s], seg);
        if (p_.too_close && segclose_[s] != none_) emit_close(u, segclose_[s], seg);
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
  std::vector<T> slo_, shi_, smin_, blo_, bhi_, chi_, hit_, fl_, win_;
  std::vector<T> segmin_, segclose_;  // per segment: the nearest valid and too-close pixels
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
