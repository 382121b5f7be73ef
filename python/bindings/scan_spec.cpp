#include "hsr/scan_spec.hpp"

#include <pybind11/eigen.h>
#include <pybind11/operators.h>

#include <sstream>

#include "common.hpp"

namespace hsr::py_bind {

void init_scan_spec(py::module_& m) {
  using hsr::ScanSpec;
  const PlannerSpec d;
  py::class_<PlannerSpec>(m, "PlannerSpec", R"doc(
The scan the planner expects: n_total slots round the circle and the range band
[range_min, range_max] in metres (nearer readings read range_min, no return reads range_max).
The defaults (24, 0.12, 3.5: the paper's TurtleBot3 LDS-01) are defined in the C++ core only.
Immutable; a Layout holds one and builds its ScanSpec with its band.
)doc")
      .def(py::init([](const py::handle& n, const py::handle& lo, const py::handle& hi) {
             PlannerSpec p{static_cast<int>(require_int(n, "n_total")),
                           require_real(lo, "range_min"), require_real(hi, "range_max")};
             p.validate();
             return p;
           }),
           py::arg("n_total") = d.n_total, py::arg("range_min") = d.range_min,
           py::arg("range_max") = d.range_max)
      .def_readonly("n_total", &PlannerSpec::n_total)
      .def_readonly("range_min", &PlannerSpec::range_min)
      .def_readonly("range_max", &PlannerSpec::range_max)
      .def(py::self == py::self)
      .def(py::self != py::self)
      .def("__hash__",
           [](const PlannerSpec& p) {
             return py::hash(py::make_tuple(p.n_total, p.range_min, p.range_max));
           })
      .def("__repr__", [](const PlannerSpec& p) {
        std::ostringstream os;
        os.precision(17);
        os << "PlannerSpec(n_total=" << p.n_total << ", range_min=" << p.range_min
           << ", range_max=" << p.range_max << ")";
        return os.str();
      });
  py::class_<ScanSpec>(m, "ScanSpec", R"doc(
The angular and range layout of a LaserScan-like array.

Beam i is centred at angle_min + i*angle_increment (radians, counter-clockwise, 0 = front)
and covers [a_i - inc/2, a_i + inc/2). Ranges are in metres.
)doc")
      .def(py::init([](const py::handle& amin, const py::handle& amax, const py::handle& inc,
                       const py::handle& lo, const py::handle& hi) {
             return ScanSpec(require_real(amin, "angle_min"), require_real(amax, "angle_max"),
                             require_real(inc, "angle_increment"), require_real(lo, "range_min"),
                             require_real(hi, "range_max"));
           }),
           py::arg("angle_min"), py::arg("angle_max"), py::arg("angle_increment"),
           py::arg("range_min") = d.range_min, py::arg("range_max") = d.range_max)
      .def_static(
          "from_fov",
          [](const py::handle& fov, const py::handle& lo, const py::handle& hi) {
            return ScanSpec::from_fov(require_real(fov, "fov_deg"), require_real(lo, "range_min"),
                                      require_real(hi, "range_max"));
          },
          py::arg("fov_deg"), py::arg("range_min") = d.range_min,
          py::arg("range_max") = d.range_max,
          "The paper's equations (2)-(7) for a camera of horizontal field of view fov_deg.")
      .def_static(
          "laser",
          [](const py::handle& n, const py::handle& lo, const py::handle& hi) {
            return ScanSpec::laser(static_cast<int>(require_int(n, "n_beams", 1, 10000000)),
                                   require_real(lo, "range_min"), require_real(hi, "range_max"));
          },
          py::arg("n_beams") = d.n_total, py::arg("range_min") = d.range_min,
          py::arg("range_max") = d.range_max,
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
      .def(
          "beam_index",
          [](const ScanSpec& s, const py::handle& a) {
            return s.beam_index(require_real(a, "angle"));
          },
          py::arg("angle"), "Beam index of a direction (radians), or -1 outside every beam.")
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
            return py::make_tuple(s.angle_min(), s.angle_max(), s.angle_increment(), s.range_min(),
                                  s.range_max());
          },
          [](const py::tuple& t) {
            if (t.size() != 5) throw std::invalid_argument("ScanSpec pickle: expected 5 fields");
            return ScanSpec(t[0].cast<double>(), t[1].cast<double>(), t[2].cast<double>(),
                            t[3].cast<double>(), t[4].cast<double>());
          }));
}

}  // namespace hsr::py_bind
