#include "common.hpp"
#include "hsr/estimator.hpp"

namespace hsr::py_bind {
void init_estimator(py::module_&) {}
}  // namespace hsr::py_bind
