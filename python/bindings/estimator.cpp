// Bindings of the estimator strategies: one class and one config per method, sharing the base
// class's step. hsr.Estimator (python/hsr/estimator.py) is the façade that picks one by name.
#include "hsr/estimator.hpp"

#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include "common.hpp"
#include "hsr/estimator_map.hpp"
#include "hsr/estimator_memoryless.hpp"
#include "hsr/estimator_paper.hpp"
#include "hsr/estimator_reproject.hpp"

namespace hsr::py_bind {
namespace {

// A config field set through require_real / require_int, so that a wrong type or an int
// beyond a C++ int is a TypeError / ValueError naming the field.
template <typename C>
void real_field(py::class_<C>& cls, const char* name, double C::* field) {
  cls.def_property(
      name, [field](const C& c) { return c.*field; },
      [field, name](C& c, const py::handle& v) { c.*field = require_real(v, name); });
}

template <typename C>
void int_field(py::class_<C>& cls, const char* name, int C::* field) {
  cls.def_property(
      name, [field](const C& c) { return c.*field; },
      [field, name](C& c, const py::handle& v) {
        c.*field = static_cast<int>(require_int(v, name, 0, INT_MAX));
      });
}

}  // namespace

void init_estimator(py::module_& m) {
  py::enum_<Source>(m, "Source", "Where each output range came from.")
      .value("MEASURED", kMeasured)
      .value("GEOMETRIC", kGeometric)
      .value("BACK_VALUE", kBackValue)
      .value("INTERPOLATED", kInterpolated)
      .value("PRIOR", kPrior)
      .value("MAPPED", kMapped);

  py::class_<PaperConfig> paper_cfg(m, "PaperConfig", "Method 'paper': Algorithms 1-3.");
  paper_cfg.def(py::init<>()).def("validate", &PaperConfig::validate, py::arg("planner"));
  real_field(paper_cfg, "back_init", &PaperConfig::back_init);
  real_field(paper_cfg, "prior", &PaperConfig::prior);

  py::class_<ReprojectConfig> rep_cfg(m, "ReprojectConfig",
                                      "Method 'reproject': SE(2) reprojection of measured points.");
  rep_cfg.def(py::init<>()).def("validate", &ReprojectConfig::validate, py::arg("planner"));
  int_field(rep_cfg, "max_age", &ReprojectConfig::max_age);
  int_field(rep_cfg, "max_points", &ReprojectConfig::max_points);
  real_field(rep_cfg, "robot_radius", &ReprojectConfig::robot_radius);
  real_field(rep_cfg, "free_space_margin", &ReprojectConfig::free_space_margin);
  real_field(rep_cfg, "prior", &ReprojectConfig::prior);

  py::class_<NoneConfig>(m, "NoneConfig", "Method 'none': nothing to set.")
      .def(py::init<>())
      .def("validate", &NoneConfig::validate, py::arg("planner"));
  py::class_<InterpolateConfig> int_cfg(m, "InterpolateConfig",
                                        "Method 'interpolate': memoryless interpolation.");
  int_cfg.def(py::init<>()).def("validate", &InterpolateConfig::validate, py::arg("planner"));
  real_field(int_cfg, "prior", &InterpolateConfig::prior);

  py::class_<MapConfig> map_cfg(m, "MapConfig",
                                "Method 'map': ray casts in a rolling occupancy grid.");
  map_cfg.def(py::init<>()).def("validate", &MapConfig::validate, py::arg("planner"));
  real_field(map_cfg, "cell_size", &MapConfig::cell_size);
  real_field(map_cfg, "window", &MapConfig::window);
  int_field(map_cfg, "max_age", &MapConfig::max_age);
  real_field(map_cfg, "hit", &MapConfig::hit);
  real_field(map_cfg, "miss", &MapConfig::miss);
  real_field(map_cfg, "clamp", &MapConfig::clamp);
  real_field(map_cfg, "occupied", &MapConfig::occupied);
  real_field(map_cfg, "free", &MapConfig::free);
  real_field(map_cfg, "max_unknown", &MapConfig::max_unknown);
  real_field(map_cfg, "jump_distance", &MapConfig::jump_distance);
  real_field(map_cfg, "jump_angle", &MapConfig::jump_angle);
  real_field(map_cfg, "robot_radius", &MapConfig::robot_radius);
  real_field(map_cfg, "free_space_margin", &MapConfig::free_space_margin);
  real_field(map_cfg, "prior", &MapConfig::prior);

  py::class_<Estimator> base(m, "Estimator", "The shared intake, step and finish.");
  // "None" is a Python keyword: the value is None_.
  py::enum_<Estimator::Method>(base, "Method")
      .value("Paper", Estimator::Method::Paper)
      .value("Reproject", Estimator::Method::Reproject)
      .value("None_", Estimator::Method::None)
      .value("Interpolate", Estimator::Method::Interpolate)
      .value("Map", Estimator::Method::Map);
  base.def(
          "step",
          [](Estimator& e, const py::handle& y, const py::handle& dx, const py::handle& dy,
             const py::handle& dtheta) {
            const int n = e.layout().n_total();
            const py::array_t<float> a = require_ranges(y, "y", n);
            const double mx = require_real(dx, "dx"), my = require_real(dy, "dy");
            const double mt = require_real(dtheta, "dtheta");
            py::array_t<float> out(n);
            py::array_t<std::uint8_t> src(n);
            e.step(a.data(), mx, my, mt, out.mutable_data(), src.mutable_data());
            return py::make_tuple(out, src);
          },
          py::arg("y"), py::arg("dx"), py::arg("dy"), py::arg("dtheta"))
      .def("reset", &Estimator::reset)
      .def_property_readonly("layout", &Estimator::layout)
      .def_property_readonly("method", &Estimator::method)
      .def_property_readonly("prior", &Estimator::prior);

  py::class_<PaperEstimator, Estimator>(m, "PaperEstimator")
      .def(py::init<const Layout&, const PaperConfig&>(), py::arg("layout"),
           py::arg("config") = PaperConfig{})
      .def_property_readonly("config", &PaperEstimator::config)
      .def_property_readonly("back_slots", &PaperEstimator::back_slots);
  py::class_<ReprojectEstimator, Estimator>(m, "ReprojectEstimator")
      .def(py::init<const Layout&, const ReprojectConfig&>(), py::arg("layout"),
           py::arg("config") = ReprojectConfig{})
      .def_property_readonly("config", &ReprojectEstimator::config)
      .def_property_readonly("memory", [](const ReprojectEstimator& e) {
        Eigen::MatrixX2d pts(e.memory().size(), 2);
        for (size_t i = 0; i < e.memory().size(); ++i) pts.row(i) = e.memory()[i].transpose();
        return pts;
      });
  py::class_<NoneEstimator, Estimator>(m, "NoneEstimator")
      .def(py::init<const Layout&, const NoneConfig&>(), py::arg("layout"),
           py::arg("config") = NoneConfig{})
      .def_property_readonly("config", &NoneEstimator::config);
  py::class_<InterpolateEstimator, Estimator>(m, "InterpolateEstimator")
      .def(py::init<const Layout&, const InterpolateConfig&>(), py::arg("layout"),
           py::arg("config") = InterpolateConfig{})
      .def_property_readonly("config", &InterpolateEstimator::config);

  py::class_<MapEstimator, Estimator>(m, "MapEstimator")
      .def(py::init<const Layout&, const MapConfig&>(), py::arg("layout"),
           py::arg("config") = MapConfig{})
      .def_property_readonly("config", &MapEstimator::config)
      .def(
          "observe",
          [](MapEstimator& e, const py::handle& angles, const py::handle& ranges) {
            const py::array a = require_array(angles, "angles");
            const char kind = a.dtype().kind();
            if (kind != 'f' && kind != 'i' && kind != 'u')
              throw py::type_error("angles must be a real array, got " + dtype_str(a));
            if (a.ndim() != 1)
              throw py::value_error("angles must be 1-D, got shape " + shape_str(a));
            if (a.shape(0) > INT_MAX)
              throw py::value_error("angles: at most " + std::to_string(INT_MAX) + " beams");
            const auto ad =
                py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
            const py::array_t<float> r = require_ranges(ranges, "ranges", a.shape(0));
            e.observe(ad.data(), r.data(), static_cast<int>(a.shape(0)));
          },
          py::arg("angles"), py::arg("ranges"),
          "Beams of the current frame (robot frame): they update the map at the next step.")
      .def_property_readonly("confidence",
                             [](const MapEstimator& e) {
                               const auto& c = e.confidence();
                               py::array_t<float> out(static_cast<py::ssize_t>(c.size()));
                               std::copy(c.begin(), c.end(), out.mutable_data());
                               return out;
                             })
      .def_property_readonly("pose",
                             [](const MapEstimator& e) {
                               return py::make_tuple(e.pose_x(), e.pose_y(), e.pose_theta());
                             })
      .def_property_readonly("known_cells", [](const MapEstimator& e) {
        const auto cells = e.known_cells();
        Eigen::MatrixX3d out(cells.size(), 3);
        for (size_t i = 0; i < cells.size(); ++i)
          out.row(i) << cells[i].x, cells[i].y, cells[i].probability;
        return out;
      });

  m.def("back_slots", &back_slots, py::arg("layout"),
        "The slots Alg. 3 estimates: the (up to) four unknown slots nearest the back.");
  m.def(
      "motion_from_velocity",
      [](const py::handle& v, const py::handle& w, const py::handle& dt) {
        return motion_from_velocity(require_real(v, "v"), require_real(w, "w"),
                                    require_real(dt, "dt"));
      },
      py::arg("v"), py::arg("w"), py::arg("dt"),
      "(dx, dy, dtheta) of a unicycle holding (v, w) for dt, integrated exactly on the arc.");
  m.def(
      "interpolate_circular",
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
