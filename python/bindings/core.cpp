// hsr._core: the pybind11 module. One binding file per topic; this one only assembles them.
#include "common.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "hsr C++ core: homogenization of point clouds into laser scans";
  hsr::py_bind::init_scan_spec(m);
  hsr::py_bind::init_homogenize(m);
  hsr::py_bind::init_layout(m);
  hsr::py_bind::init_sync(m);
  hsr::py_bind::init_estimator(m);
}
