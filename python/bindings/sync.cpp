#include "common.hpp"
#include "hsr/sync.hpp"

namespace hsr::py_bind {
void init_sync(py::module_&) {}
}  // namespace hsr::py_bind
