#include <pybind11/eigen.h>
#include <pybind11/operators.h>

#include <sstream>

#include "common.hpp"
#include "hsr/scan_spec.hpp"

namespace hsr::py_bind {

void init_scan_spec(py::module_& m) {
  using hsr::ScanSpec;
  py::class_<ScanSpec>(m, "ScanSpec", R"doc(
The angular and range layout of a LaserScan-like array.

Beam i is centred at angle_min + i*angle_increment (radians, counter-clockwise, 0 = front)
and covers [a_i - inc/2, a_i + inc/2). Ranges are in metres.
)doc")
      .def(py::init<double, double, double, double, double>(), py::arg("angle_min"),
           py::arg("angle_max"), py::arg("angle_increment"), py::arg("range_min") = 0.12,
           py::arg("range_max") = 3.5)
      .def_static("from_fov", &ScanSpec::from_fov, py::arg("fov_deg"), py::arg("range_min") = 0.12,
                  py::arg("range_max") = 3.5,
                  "The paper's equations (2)-(7) for a camera of horizontal field of view fov_deg.")
      .def_static("laser", &ScanSpec::laser, py::arg("n_beams") = 24, py::arg("range_min") = 0.12,
                  py::arg("range_max") = 3.5,
                  "A full-circle laser: beam 0 at angle 0, counter-clockwise.")
      .def_property_readonly("angle_min", &ScanSpec::angle_min)
      .def_property_readonly("angle_max", &ScanSpec::angle_max)
      .def_property_readonly("angle_increment", &ScanSpec::angle_increment)
      .def_property_readonly("range_min", &ScanSpec::range_min)
      .def_property_readonly("range_max", &ScanSpec::range_max)
      .def_property_readonly("n_beams", &ScanSpec::n_beams)
      .def_property_readonly("full_circle", &ScanSpec::full_circle,
                             "True when the beams tile the whole circle.")
      .def("angles", &ScanSpec::angles, "(n_beams,) float64 beam angles in radians.")
      .def("beam_index", &ScanSpec::beam_index, py::arg("angle"),
           "Beam index of a direction (radians), or -1 outside every beam.")
      .def(py::self == py::self)
      .def(py::self != py::self)
      .def("__hash__",
           [](const ScanSpec& s) {
             return py::hash(py::make_tuple(s.angle_min(), s.angle_max(), s.angle_increment(),
                                            s.range_min(), s.range_max()));
           })
      .def("__repr__",
           [](const ScanSpec& s) {
             std::ostringstream os;
             os.precision(17);
             os << "ScanSpec(angle_min=" << s.angle_min() << ", angle_max=" << s.angle_max()
                << ", angle_increment=" << s.angle_increment() << ", range_min=" << s.range_min()
                << ", range_max=" << s.range_max() << ")";
             return os.str();
           })
      .def(py::pickle(
          [](const ScanSpec& s) {
            return py::make_tuple(s.angle_min(), s.angle_max(), s.angle_increment(),
                                  s.range_min(), s.range_max());
          },
          [](const py::tuple& t) {
            if (t.size() != 5) throw std::invalid_argument("ScanSpec pickle: expected 5 fields");
            return ScanSpec(t[0].cast<double>(), t[1].cast<double>(), t[2].cast<double>(),
                            t[3].cast<double>(), t[4].cast<double>());
          }));
}

}  // namespace hsr::py_bind
