// NumPy arrays in and out of the compiled kernels: the input types (float64 or int64, on the
// CPU; any strides unless C-contiguous is asked) and float64 / int64 arrays owning a new buffer
// for the kernels' results.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

// NumPy's C API: one table, imported once by module.cpp (SMOOTHIK_NUMPY_IMPORT defined there).
#define PY_ARRAY_UNIQUE_SYMBOL smoothik_ARRAY_API
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#ifndef SMOOTHIK_NUMPY_IMPORT
#define NO_IMPORT_ARRAY
#endif
#include <numpy/arrayobject.h>

#include <cstdint>
#include <initializer_list>

namespace smoothik {

// Inputs of any strides (Pinocchio's arrays come column-major, a user's either way).
using In1 = nanobind::ndarray<const double, nanobind::ndim<1>, nanobind::device::cpu>;
using In2 = nanobind::ndarray<const double, nanobind::ndim<2>, nanobind::device::cpu>;
using In3 = nanobind::ndarray<const double, nanobind::ndim<3>, nanobind::device::cpu>;
using IndexIn = nanobind::ndarray<const int64_t, nanobind::ndim<1>, nanobind::device::cpu>;
// C-contiguous inputs, read without copies.
using CArr1 = nanobind::ndarray<const double, nanobind::ndim<1>, nanobind::c_contig,
                                nanobind::device::cpu>;
using CArr2 = nanobind::ndarray<const double, nanobind::ndim<2>, nanobind::c_contig,
                                nanobind::device::cpu>;

// The kernels' results are NumPy arrays made by NumPy's C API (PyArray_SimpleNew): nanobind's
// ndarray export goes through numpy.asarray and costs several times more, on each of the
// two dozen arrays an update returns.  module.cpp imports the API (SMOOTHIK_NUMPY_IMPORT).
template <class T>
struct NumpyType;
template <>
struct NumpyType<double> {
  static constexpr int value = NPY_FLOAT64;
};
template <>
struct NumpyType<int64_t> {
  static constexpr int value = NPY_INT64;
};

inline bool is_numpy_array(PyObject* o) { return PyArray_Check(o); }

// A new NumPy array of T owning its buffer (a Python object: returned, put in tuples, or cast
// back from one the kernels made).
template <class T>
class ArrayOut : public nanobind::object {
 public:
  NB_OBJECT_DEFAULT(ArrayOut, object, "numpy.ndarray", is_numpy_array)
  T* data() const { return static_cast<T*>(PyArray_DATA(array())); }
  size_t shape(int i) const { return static_cast<size_t>(PyArray_DIM(array(), i)); }

 private:
  PyArrayObject* array() const { return reinterpret_cast<PyArrayObject*>(m_ptr); }
};
using NumpyOut = ArrayOut<double>;
using IndexOut = ArrayOut<int64_t>;

// A new (shape...) C-contiguous array of T; `data` points at its buffer.
template <class T>
ArrayOut<T> new_array_of(std::initializer_list<size_t> shape, T*& data) {
  npy_intp dims[NPY_MAXDIMS];
  int nd = 0;
  for (size_t s : shape) dims[nd++] = static_cast<npy_intp>(s);
  PyObject* arr = PyArray_SimpleNew(nd, dims, NumpyType<T>::value);
  if (arr == nullptr) throw nanobind::python_error();
  data = static_cast<T*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(arr)));
  return nanobind::steal<ArrayOut<T>>(arr);
}

inline NumpyOut new_array(std::initializer_list<size_t> shape, double*& data) {
  return new_array_of<double>(shape, data);
}

inline IndexOut new_index_array(std::initializer_list<size_t> shape, int64_t*& data) {
  return new_array_of<int64_t>(shape, data);
}

}  // namespace smoothik
