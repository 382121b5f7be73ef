#include "hsr/layout.hpp"

#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include "common.hpp"

namespace hsr::py_bind {

// A 1-D float array of length n as float32 (copied only if it is not already one).
py::array_t<float> require_ranges(const py::handle& obj, const char* name, py::ssize_t n) {
  const py::array a = require_array(obj, name);
  const char kind = a.dtype().kind();
  if (kind != 'f')
    throw py::type_error(std::string(name) + " must be a float array, got " + dtype_str(a));
  if (a.ndim() != 1 || a.shape(0) != n)
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(n) +
                          ",), got " + shape_str(a));
  return py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
}

void init_layout(py::module_& m) {
  py::class_<Layout> cls(m, "Layout");
  py::enum_<Layout::Kind>(cls, "Kind")
      .value("Paper", Layout::Kind::Paper)
      .value("Aligned", Layout::Kind::Aligned);
  cls.def_static(
         "paper",
         [](const py::handle& fov, const PlannerSpec& p) {
           return Layout::paper(require_real(fov, "fov_deg"), p);
         },
         py::arg("fov_deg"), py::arg("planner") = PlannerSpec{})
      .def_static(
          "aligned",
          [](const py::handle& fov, const PlannerSpec& p) {
            return Layout::aligned(require_real(fov, "fov_deg"), p);
          },
          py::arg("fov_deg"), py::arg("planner") = PlannerSpec{})
      .def_property_readonly("kind", &Layout::kind)
      .def_property_readonly("planner", &Layout::planner)
      .def_property_readonly("fov_deg", &Layout::fov_deg)
      .def_property_readonly("scan_spec", &Layout::scan_spec)
      .def_property_readonly("n_total", &Layout::n_total)
      .def_property_readonly("slot_angles", &Layout::slot_angles)
      .def_property_readonly("known_slots", &Layout::known_slots)
      .def_property_readonly("unknown_slots", &Layout::unknown_slots)
      .def_property_readonly("slot_of_beam", &Layout::slot_of_beam)
      .def_property_readonly("c_x", &Layout::c_x)
      .def_property_readonly("n_unknown", &Layout::n_unknown)
      .def_property_readonly("gamma", &Layout::gamma)
      .def_property_readonly("xi", &Layout::xi)
      .def(
          "sort",
          [](const Layout& L, const py::handle& x) {
            const py::array_t<float> a = require_ranges(x, "ranges", L.scan_spec().n_beams());
            py::array_t<float> out(L.n_total());
            L.sort(a.data(), out.mutable_data());
            return out;
          },
          py::arg("ranges"));
  m.def(
      "wrap_angle", [](const py::handle& a) { return wrap_angle(require_real(a, "angle")); },
      py::arg("angle"), "Wrap an angle to (-pi, pi].");
}

}  // namespace hsr::py_bind
