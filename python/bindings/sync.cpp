// Bindings of hsr::ApproximateTimeSync. The Python class hsr.ApproximateTimeSync (python/hsr/
// sync.py) wraps this one: it keeps the payloads and hands integer ids to the C++ core.
#include "hsr/sync.hpp"

#include <pybind11/stl.h>

#include <vector>

#include "common.hpp"

namespace hsr::py_bind {
namespace {

py::tuple counts(const ApproximateTimeSync& s) {
  py::tuple t(s.n_sources());
  for (int i = 0; i < s.n_sources(); ++i) t[i] = py::int_(s.dropped()[static_cast<std::size_t>(i)]);
  return t;
}

py::tuple pending(const ApproximateTimeSync& s) {
  py::tuple t(s.n_sources());
  for (int i = 0; i < s.n_sources(); ++i) t[i] = py::int_(s.pending(i));
  return t;
}

// Returns (sets, dropped_ids): sets is a list of tuples of (stamp, id), one per source, oldest
// set first; dropped_ids lists the ids discarded during this call.
py::tuple push(ApproximateTimeSync& s, int source, double stamp, std::uint64_t id) {
  std::vector<SyncDropped> dropped;
  const std::vector<SyncSet> sets = s.push(source, stamp, id, &dropped);
  py::list out_sets;
  for (const SyncSet& set : sets) {
    py::tuple t(set.size());
    for (std::size_t i = 0; i < set.size(); ++i) t[i] = py::make_tuple(set[i].stamp, set[i].id);
    out_sets.append(std::move(t));
  }
  py::list out_dropped;
  for (const SyncDropped& d : dropped) out_dropped.append(d.message.id);
  return py::make_tuple(std::move(out_sets), std::move(out_dropped));
}

}  // namespace

void init_sync(py::module_& m) {
  py::class_<ApproximateTimeSync>(m, "ApproximateTimeSync")
      .def(py::init<int, int, double, double, std::vector<double>>(), py::arg("n_sources"),
           py::arg("queue_size"), py::arg("max_interval"), py::arg("age_penalty"),
           py::arg("inter_message_lower_bound"))
      .def("push", &push, py::arg("source"), py::arg("stamp"), py::arg("id"),
           "Add a message; returns (sets of (stamp, id) per source, ids dropped by this call).")
      .def("reset", &ApproximateTimeSync::reset)
      .def_property_readonly("n_sources", &ApproximateTimeSync::n_sources)
      .def_property_readonly("queue_size", &ApproximateTimeSync::queue_size)
      .def_property_readonly("max_interval", &ApproximateTimeSync::max_interval)
      .def_property_readonly("age_penalty", &ApproximateTimeSync::age_penalty)
      .def_property_readonly("inter_message_lower_bound",
                             [](const ApproximateTimeSync& s) {
                               return py::tuple(py::cast(s.inter_message_lower_bound()));
                             })
      .def_property_readonly("dropped", &counts)
      .def_property_readonly("published", &ApproximateTimeSync::published)
      .def_property_readonly("pending", &pending);
}

}  // namespace hsr::py_bind
