#include "common.hpp"
#include "hsr/layout.hpp"

namespace hsr::py_bind {
void init_layout(py::module_&) {}
}  // namespace hsr::py_bind
