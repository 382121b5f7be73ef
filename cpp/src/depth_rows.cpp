#include <cmath>
#include <type_traits>

#include "hsr/depth_pass.hpp"

namespace hsr::detail {
namespace {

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

}  // namespace

// The fast pass over every column of each row (complex columns' values are ignored): valid
// pixels beyond dsafe fold into their column's minimum of x^2 + y^2; the others are flagged and
// go through the exact kernel with the complex columns. A column's minimum goes to its beam.
template <typename T>
void scan_rows(const DepthPass<T>& p, Eigen::Index v0, Eigen::Index v1, float* bins) {
  using C = Compute<T>;
  constexpr C kInfC = std::numeric_limits<C>::infinity();
  const DepthTablesT<C>& tab = p.tab;
  const Eigen::Index W = tab.W;
  const bool too_close = p.too_close;
  std::vector<C> colmin(W, kInfC), exc(W);
  std::vector<C> tcd(too_close ? W : 0);
  for (Eigen::Index u = 0; too_close && u < W; ++u)
    tcd[u] = tab.beam[u] == kExact ? -kInfC : p.md;  // complex columns go the exact way
  std::vector<Eigen::Index> cols;
  cols.reserve(W);
  RowSource<T> rows(p.D);
  run_dispatched([&](auto) {
    for (Eigen::Index v = v0; v < v1; ++v) {
      const T* src = rows(v);
      const C dlo = tab.windows ? tab.dlo[v] : C(0), dhi = tab.windows ? tab.dhi[v] : C(0);
      auto fast = [&](auto close, auto window) {
        return fast_row<C, decltype(close)::value, decltype(window)::value>(
            W, src, p.scale, tab.colx.data(), tab.coly.data(), tab.colz.data(), tab.dsafe.data(),
            too_close ? tcd.data() : nullptr, tab.rowx[v], tab.rowy[v], tab.rowz[v], p.tx, p.ty,
            p.tz, p.bin.zmin, p.bin.zmax, p.r2lo, p.r2hi, dlo, dhi, colmin.data(), exc.data());
      };
      using Yes = std::true_type;
      using No = std::false_type;
      const bool any = too_close ? (tab.windows ? fast(Yes{}, Yes{}) : fast(Yes{}, No{}))
                                 : (tab.windows ? fast(No{}, Yes{}) : fast(No{}, No{}));
      cols.assign(tab.complex_cols.begin(), tab.complex_cols.end());
      if (any) {
        if (too_close) {
          for (Eigen::Index u = 0; u < W; ++u)
            if (exc[u] != C(0)) cols.push_back(u);
        } else {
          for (Eigen::Index u : tab.risky_cols)
            if (exc[u] != C(0)) cols.push_back(u);
        }
      }
      if (!cols.empty()) exact_pixels(p, v, src, cols, bins);
    }
  });
  for (Eigen::Index u = 0; u < W; ++u)
    if (tab.beam[u] >= 0 && colmin[u] < kInfC)
      Binner<C>::keep_min(bins, tab.beam[u], std::sqrt(colmin[u]));
}

template void scan_rows<std::uint16_t>(const DepthPass<std::uint16_t>&, Eigen::Index, Eigen::Index,
                                       float*);
template void scan_rows<float>(const DepthPass<float>&, Eigen::Index, Eigen::Index, float*);
template void scan_rows<double>(const DepthPass<double>&, Eigen::Index, Eigen::Index, float*);

}  // namespace hsr::detail
