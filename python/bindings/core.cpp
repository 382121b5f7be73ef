// hsr._core: the pybind11 module. One binding file per topic; this one only assembles them.
#include "common.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "hsr C++ core: homogenization of point clouds into laser scans";
  hsr::py_bind::init_scan_spec(m);
  // benchmark baselines, not public API (tools/bench_homogenize.py, tools/bench_train.py)
  pybind11::module_ bench = m.def_submodule("_bench", "Benchmark baselines (not public API).");
  hsr::py_bind::init_homogenize(m, bench);
  hsr::py_bind::init_layout(m);
  hsr::py_bind::init_sync(m);
  hsr::py_bind::init_estimator(m);
  hsr::py_bind::init_bench(bench);
}
