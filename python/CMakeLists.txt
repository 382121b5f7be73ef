find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

pybind11_add_module(_core MODULE
  bindings/core.cpp
  bindings/scan_spec.cpp
  bindings/homogenize.cpp
  bindings/layout.cpp
  bindings/sync.cpp
  bindings/estimator.cpp
  bindings/bench.cpp
)
target_link_libraries(_core PRIVATE hsr::core)
install(TARGETS _core LIBRARY DESTINATION hsr)
