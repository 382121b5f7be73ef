#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include "common.hpp"
#include "hsr/estimator.hpp"

namespace hsr::py_bind {

void init_estimator(py::module_& m) {
  py::class_<EstimatorConfig>(m, "EstimatorConfig")
      .def(py::init<>())
      .def_readwrite("back_init", &EstimatorConfig::back_init)
      .def_readwrite("prior", &EstimatorConfig::prior)
      .def_readwrite("max_age", &EstimatorConfig::max_age)
      .def_readwrite("max_points", &EstimatorConfig::max_points)
      .def_readwrite("robot_radius", &EstimatorConfig::robot_radius)
      .def_readwrite("free_space_margin", &EstimatorConfig::free_space_margin);

  py::class_<Estimator> cls(m, "Estimator");
  py::enum_<Estimator::Method>(cls, "Method")
      .value("Paper", Estimator::Method::Paper)
      .value("Reproject", Estimator::Method::Reproject);
  cls.def(py::init<const Layout&, Estimator::Method, const EstimatorConfig&>(), py::arg("layout"),
          py::arg("method"), py::arg("config"))
      .def("step",
           [](Estimator& e, const py::handle& y, double dx, double dy, double dtheta) {
             const int n = e.layout().n_total();
             const py::array_t<float> a = require_ranges(y, "y", n);
             py::array_t<float> out(n);
             py::array_t<std::uint8_t> src(n);
             e.step(a.data(), dx, dy, dtheta, out.mutable_data(), src.mutable_data());
             return py::make_tuple(out, src);
           },
           py::arg("y"), py::arg("dx"), py::arg("dy"), py::arg("dtheta"))
      .def("reset", &Estimator::reset)
      .def_property_readonly("layout", &Estimator::layout)
      .def_property_readonly("method", &Estimator::method)
      .def_property_readonly("config", &Estimator::config)
      .def_property_readonly("back_slots", &Estimator::back_slots)
      .def_property_readonly("memory", [](const Estimator& e) {
        Eigen::MatrixX2d pts(e.memory().size(), 2);
        for (size_t i = 0; i < e.memory().size(); ++i) pts.row(i) = e.memory()[i].transpose();
        return pts;
      });
  m.def("motion_from_velocity", &motion_from_velocity, py::arg("v"), py::arg("w"), py::arg("dt"),
        "(dx, dy, dtheta) of a unicycle holding (v, w) for dt, integrated exactly on the arc.");
  m.def("interpolate_circular",
        [](const Eigen::VectorXd& angles, const py::handle& values, float prior) {
          const py::array_t<float> a = require_ranges(values, "values", angles.size());
          py::array_t<float> out(angles.size());
          py::array_t<std::uint8_t> src(angles.size());
          std::copy(a.data(), a.data() + angles.size(), out.mutable_data());
          for (py::ssize_t i = 0; i < angles.size(); ++i) src.mutable_data()[i] = kMeasured;
          interpolate_circular(angles, out.mutable_data(), src.mutable_data(), prior);
          return py::make_tuple(out, src);
        },
        py::arg("angles"), py::arg("values"), py::arg("prior"));
}

}  // namespace hsr::py_bind
