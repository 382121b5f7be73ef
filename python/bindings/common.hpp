#pragma once
// Shared helpers of the binding files: numpy argument checks that name the argument.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <climits>
#include <cmath>
#include <string>

namespace hsr::py_bind {

namespace py = pybind11;

void init_scan_spec(py::module_& m);
void init_homogenize(py::module_& m, py::module_& bench);
void init_layout(py::module_& m);
void init_sync(py::module_& m);
void init_estimator(py::module_& m);
void init_bench(py::module_& bench);

// The argument as an ndarray, or TypeError naming it.
inline py::array require_array(const py::handle& obj, const char* name) {
  if (!py::isinstance<py::array>(obj))
    throw py::type_error(std::string(name) + " must be a numpy.ndarray, got " +
                         std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
  return py::reinterpret_borrow<py::array>(obj);
}

inline std::string type_name(const py::handle& obj) {
  return py::str(py::type::handle_of(obj).attr("__name__"));
}

// A scalar argument converted by hand, so that a wrong type or an out-of-range number is a
// TypeError or ValueError naming the argument, not pybind11's signature dump or a C++ overflow.
// An int in [lo, hi] (Python ints and numpy integers; bools refused).
inline long long require_int(const py::handle& obj, const char* name, long long lo = INT_MIN,
                             long long hi = INT_MAX) {
  if (PyBool_Check(obj.ptr()) || !PyIndex_Check(obj.ptr()) || PyFloat_Check(obj.ptr()))
    throw py::type_error(std::string(name) + " must be an int, got " + type_name(obj));
  const py::int_ v = py::reinterpret_steal<py::int_>(PyNumber_Index(obj.ptr()));
  if (!v) throw py::error_already_set();
  int overflow = 0;
  const long long x = PyLong_AsLongLongAndOverflow(v.ptr(), &overflow);
  if (overflow != 0 || x < lo || x > hi)
    throw py::value_error(std::string(name) + " must be in [" + std::to_string(lo) + ", " +
                          std::to_string(hi) + "], got " + std::string(py::str(v)));
  return x;
}

// A real number (Python or numpy ints and floats; bools and strings refused); may be inf/NaN.
inline double require_real(const py::handle& obj, const char* name) {
  if (PyBool_Check(obj.ptr()) || PyUnicode_Check(obj.ptr()) || PyBytes_Check(obj.ptr()) ||
      !(PyFloat_Check(obj.ptr()) || PyIndex_Check(obj.ptr()) ||
        PyObject_HasAttrString(obj.ptr(), "__float__")) ||
      PyComplex_Check(obj.ptr()))
    throw py::type_error(std::string(name) + " must be a real number, got " + type_name(obj));
  const double v = PyFloat_AsDouble(obj.ptr());
  if (v == -1.0 && PyErr_Occurred()) {
    if (PyErr_ExceptionMatches(PyExc_OverflowError)) {
      PyErr_Clear();
      throw py::value_error(std::string(name) + " is too large for a float");
    }
    PyErr_Clear();
    throw py::type_error(std::string(name) + " must be a real number, got " + type_name(obj));
  }
  return v;
}

// require_real, and finite.
inline double require_finite(const py::handle& obj, const char* name) {
  const double v = require_real(obj, name);
  if (!std::isfinite(v))
    throw py::value_error(std::string(name) + " must be finite, got " + std::string(py::str(obj)));
  return v;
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
