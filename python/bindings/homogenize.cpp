#include "hsr/homogenize.hpp"

#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <thread>
#include <vector>

#include "common.hpp"
#include "hsr/thread_pool.hpp"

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
py::array_t<float> run_depth(const Homogenizer& h, const py::array& arr, const PinholeIntrinsics& K,
                             double scale, bool footprint) {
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

// The benchmark's baseline, pointcloud_to_laserscan's per-point loop (transform, NaN check,
// height filter, hypot, atan2, bin, min) in plain scalar C++, on h's configuration; bins as
// hsr's (centred on the beam angles). Not public API: tools/bench_homogenize.py only.
py::array_t<float> classic_loop(const Homogenizer& h,
                                const py::array_t<float, py::array::c_style>& points) {
  if (points.ndim() != 2 || points.shape(1) != 3)
    throw py::value_error("points must have shape (P, 3), got " + shape_str(points));
  const ScanSpec& s = h.spec();
  const int n = s.n_beams();
  py::array_t<float> out(n);
  float* ranges = out.mutable_data();
  const float* p = points.data();
  const py::ssize_t count = points.shape(0);
  float R[9], t[3];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R[3 * i + j] = static_cast<float>(h.extrinsic()(i, j));
    t[i] = static_cast<float>(h.extrinsic()(i, 3));
  }
  const double zmin = h.min_height(), zmax = h.max_height();
  const double inc = s.angle_increment(), start = s.angle_min() - 0.5 * inc;
  const double rmin = s.range_min(), rmax = s.range_max();
  {
    py::gil_scoped_release release;
    for (int i = 0; i < n; ++i) ranges[i] = std::numeric_limits<float>::infinity();
    for (py::ssize_t i = 0; i < count; ++i) {
      const float* q = p + 3 * i;
      const float x = R[0] * q[0] + R[1] * q[1] + R[2] * q[2] + t[0];
      const float y = R[3] * q[0] + R[4] * q[1] + R[5] * q[2] + t[1];
      const float z = R[6] * q[0] + R[7] * q[1] + R[8] * q[2] + t[2];
      if (std::isnan(x) || std::isnan(y) || std::isnan(z)) continue;
      if (z > zmax || z < zmin) continue;
      const double range = std::hypot(static_cast<double>(x), static_cast<double>(y));
      if (range < rmin || range > rmax) continue;
      double a = std::atan2(static_cast<double>(y), static_cast<double>(x)) - start;
      if (a < 0) a += kTwoPi;
      const int index = static_cast<int>(a / inc);
      if (index >= n) continue;
      if (range < ranges[index]) ranges[index] = static_cast<float>(range);
    }
  }
  return out;
}

// Microseconds per call of waking the persistent pool for n tasks, and of starting and
// joining n - 1 threads per call (what the kernels did before the pool), over `calls` calls
// of empty tasks.
std::pair<double, double> pool_overhead(int n, int calls) {
  if (n < 2 || n > Homogenizer::kMaxThreads || calls < 1)
    throw py::value_error("n must be in [2, 256] and calls >= 1");
  py::gil_scoped_release release;
  std::atomic<int> sink{0};
  auto task = [&](int i) { sink += i; };
  hsr::parallel_for(n, task);  // start the workers
  const auto t0 = std::chrono::steady_clock::now();
  for (int c = 0; c < calls; ++c) hsr::parallel_for(n, task);
  const auto t1 = std::chrono::steady_clock::now();
  for (int c = 0; c < calls; ++c) {
    std::vector<std::thread> th;
    for (int i = 1; i < n; ++i) th.emplace_back(task, i);
    task(0);
    for (auto& t : th) t.join();
  }
  const auto t2 = std::chrono::steady_clock::now();
  const double us = 1e6 / calls;
  return {std::chrono::duration<double>(t1 - t0).count() * us,
          std::chrono::duration<double>(t2 - t1).count() * us};
}

}  // namespace

void init_homogenize(py::module_& m, py::module_& bench) {
  m.def(
      "check_intrinsics",
      [](double fx, double fy, double cx, double cy, double depth_scale) {
        check_intrinsics(PinholeIntrinsics{fx, fy, cx, cy}, depth_scale);
      },
      py::arg("fx"), py::arg("fy"), py::arg("cx"), py::arg("cy"), py::arg("depth_scale"),
      "Raise ValueError naming the first invalid pinhole parameter.");
  py::class_<Homogenizer>(m, "Homogenizer")
      .def(py::init([](const ScanSpec& spec, const Eigen::Matrix4d& extrinsic, double min_height,
                       double max_height, int n_threads, double aperture,
                       std::optional<double> min_depth, bool mark_unseen) {
             HomogenizerOptions o;
             o.aperture = aperture;
             o.min_depth = min_depth;
             o.mark_unseen = mark_unseen;
             return Homogenizer(spec, extrinsic, min_height, max_height, n_threads, o);
           }),
           py::arg("spec"), py::arg("extrinsic"), py::arg("min_height"), py::arg("max_height"),
           py::arg("n_threads"), py::arg("aperture"), py::arg("min_depth"), py::arg("mark_unseen"))
      .def_property_readonly("spec", &Homogenizer::spec)
      .def_property_readonly("extrinsic", &Homogenizer::extrinsic)
      .def_property_readonly("min_height", &Homogenizer::min_height)
      .def_property_readonly("max_height", &Homogenizer::max_height)
      .def_property_readonly("n_threads", &Homogenizer::n_threads)
      .def_property_readonly("aperture", [](const Homogenizer& h) { return h.options().aperture; })
      .def_property_readonly("min_depth",
                             [](const Homogenizer& h) { return h.options().min_depth; })
      .def_property_readonly("mark_unseen",
                             [](const Homogenizer& h) { return h.options().mark_unseen; })
      .def("beam_index", &Homogenizer::beam_index, py::arg("angle"))
      .def("homogenize", &homogenize_points, py::arg("points"))
      .def("from_depth", &homogenize_depth, py::arg("depth"), py::arg("fx"), py::arg("fy"),
           py::arg("cx"), py::arg("cy"), py::arg("depth_scale"), py::arg("footprint"));
  bench.def("classic_loop", &classic_loop, py::arg("homogenizer"), py::arg("points"));
  bench.def("pool_overhead", &pool_overhead, py::arg("n"), py::arg("calls"));
}

}  // namespace hsr::py_bind
