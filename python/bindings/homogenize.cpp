#include <pybind11/eigen.h>

#include <cstdint>

#include "common.hpp"
#include "hsr/homogenize.hpp"

namespace hsr::py_bind {
namespace {

template <typename T>
py::array_t<float> run_points(const Homogenizer& h, const py::array& arr) {
  const py::array a = native_elements<T>(arr);
  PointsView<T> v;
  v.data = static_cast<const T*>(a.data());
  if (a.ndim() == 2) {
    v.rows = 1;
    v.cols = a.shape(0);
    v.col_stride = elem_stride<T>(a, 0);
    v.coord_stride = elem_stride<T>(a, 1);
  } else {
    v.rows = a.shape(0);
    v.cols = a.shape(1);
    v.row_stride = elem_stride<T>(a, 0);
    v.col_stride = elem_stride<T>(a, 1);
    v.coord_stride = elem_stride<T>(a, 2);
  }
  py::array_t<float> out(h.spec().n_beams());
  float* dst = out.mutable_data();
  {
    py::gil_scoped_release release;
    h.homogenize(v, dst);
  }
  return out;
}

py::array_t<float> homogenize_points(const Homogenizer& h, const py::handle& obj) {
  const py::array a = require_array(obj, "points");
  const bool shape_ok = (a.ndim() == 2 && a.shape(1) == 3) || (a.ndim() == 3 && a.shape(2) == 3);
  const char kind = a.dtype().kind();
  const auto size = a.dtype().itemsize();
  if (kind != 'f' || (size != 4 && size != 8))
    throw py::type_error("points must have dtype float32 or float64, got " + dtype_str(a));
  if (!shape_ok)
    throw py::value_error("points must have shape (P, 3) or (H, W, 3), got " + shape_str(a));
  return size == 4 ? run_points<float>(h, a) : run_points<double>(h, a);
}

template <typename T>
py::array_t<float> run_depth(const Homogenizer& h, const py::array& arr,
                             const PinholeIntrinsics& K, double scale, bool footprint) {
  const py::array a = native_elements<T>(arr);
  DepthView<T> v;
  v.data = static_cast<const T*>(a.data());
  v.rows = a.shape(0);
  v.cols = a.shape(1);
  v.row_stride = elem_stride<T>(a, 0);
  v.col_stride = elem_stride<T>(a, 1);
  v.scale = scale;
  py::array_t<float> out(h.spec().n_beams());
  float* dst = out.mutable_data();
  {
    py::gil_scoped_release release;
    h.from_depth(v, K, footprint, dst);
  }
  return out;
}

py::array_t<float> homogenize_depth(const Homogenizer& h, const py::handle& obj, double fx,
                                    double fy, double cx, double cy, double depth_scale,
                                    bool footprint) {
  const py::array a = require_array(obj, "depth");
  const char kind = a.dtype().kind();
  const auto size = a.dtype().itemsize();
  const bool is_float = kind == 'f' && (size == 4 || size == 8);
  const bool is_u16 = kind == 'u' && size == 2;
  if (!is_float && !is_u16)
    throw py::type_error("depth must have dtype float32, float64 or uint16, got " + dtype_str(a));
  if (a.ndim() != 2) throw py::value_error("depth must have shape (H, W), got " + shape_str(a));
  const PinholeIntrinsics K{fx, fy, cx, cy};
  check_intrinsics(K, depth_scale);
  if (is_u16) return run_depth<std::uint16_t>(h, a, K, depth_scale, footprint);
  return size == 4 ? run_depth<float>(h, a, K, depth_scale, footprint)
                   : run_depth<double>(h, a, K, depth_scale, footprint);
}

}  // namespace

void init_homogenize(py::module_& m) {
  m.def(
      "check_intrinsics",
      [](double fx, double fy, double cx, double cy, double depth_scale) {
        check_intrinsics(PinholeIntrinsics{fx, fy, cx, cy}, depth_scale);
      },
      py::arg("fx"), py::arg("fy"), py::arg("cx"), py::arg("cy"), py::arg("depth_scale"),
      "Raise ValueError naming the first invalid pinhole parameter.");
  py::class_<Homogenizer>(m, "Homogenizer")
      .def(py::init<const ScanSpec&, const Eigen::Matrix4d&, double, double, int>(),
           py::arg("spec"), py::arg("extrinsic"), py::arg("min_height"), py::arg("max_height"),
           py::arg("n_threads"))
      .def_property_readonly("spec", &Homogenizer::spec)
      .def_property_readonly("extrinsic", &Homogenizer::extrinsic)
      .def_property_readonly("min_height", &Homogenizer::min_height)
      .def_property_readonly("max_height", &Homogenizer::max_height)
      .def_property_readonly("n_threads", &Homogenizer::n_threads)
      .def("homogenize", &homogenize_points, py::arg("points"))
      .def("from_depth", &homogenize_depth, py::arg("depth"), py::arg("fx"), py::arg("fy"),
           py::arg("cx"), py::arg("cy"), py::arg("depth_scale"), py::arg("footprint"));
}

}  // namespace hsr::py_bind
