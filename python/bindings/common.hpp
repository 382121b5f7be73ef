#pragma once
// Shared helpers of the binding files: numpy argument checks that name the argument.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>

namespace hsr::py_bind {

namespace py = pybind11;

void init_scan_spec(py::module_& m);
void init_homogenize(py::module_& m);
void init_layout(py::module_& m);
void init_sync(py::module_& m);
void init_estimator(py::module_& m);

// The argument as an ndarray, or TypeError naming it.
inline py::array require_array(const py::handle& obj, const char* name) {
  if (!py::isinstance<py::array>(obj))
    throw py::type_error(std::string(name) + " must be a numpy.ndarray, got " +
                         std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
  return py::reinterpret_borrow<py::array>(obj);
}

inline std::string shape_str(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

inline std::string dtype_str(const py::array& a) { return py::str(a.dtype()); }

// A native-byte-order copy where the dtype matches T in kind and size but not in byte order,
// and a contiguous copy where a stride is not a whole number of elements; else `a` itself.
template <typename T>
py::array native_elements(const py::array& a) {
  bool ok = a.dtype().is(py::dtype::of<T>());
  for (py::ssize_t i = 0; ok && i < a.ndim(); ++i)
    ok = a.strides(i) % static_cast<py::ssize_t>(sizeof(T)) == 0;
  if (ok) return a;
  return py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(a);
}

// A 1-D float array of length n as float32 (copied only if it is not already one); TypeError
// or ValueError naming `name` otherwise. Defined in layout.cpp.
py::array_t<float> require_ranges(const py::handle& obj, const char* name, py::ssize_t n);

// Elementwise strides of an array already made native by native_elements<T>.
template <typename T>
py::ssize_t elem_stride(const py::array& a, py::ssize_t dim) {
  return a.strides(dim) / static_cast<py::ssize_t>(sizeof(T));
}

}  // namespace hsr::py_bind
