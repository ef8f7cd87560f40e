// NumPy arrays in and out of the compiled kernels: the input types (float64 or int64, on the
// CPU; any strides unless C-contiguous is asked) and float64 / int64 arrays owning a new buffer
// for the kernels' results.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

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

template <class T>
using ArrayOut = nanobind::ndarray<nanobind::numpy, T>;
using NumpyOut = ArrayOut<double>;
using IndexOut = ArrayOut<int64_t>;

// A new (shape...) array of T; `data` points at its buffer.
template <class T>
ArrayOut<T> new_array_of(std::initializer_list<size_t> shape, T*& data) {
  size_t n = 1;
  for (size_t s : shape) n *= s;
  data = new T[n ? n : 1];
  nanobind::capsule owner(data, [](void* p) noexcept { delete[] static_cast<T*>(p); });
  return ArrayOut<T>(data, shape.size(), shape.begin(), owner);
}

inline NumpyOut new_array(std::initializer_list<size_t> shape, double*& data) {
  return new_array_of<double>(shape, data);
}

inline IndexOut new_index_array(std::initializer_list<size_t> shape, int64_t*& data) {
  return new_array_of<int64_t>(shape, data);
}

}  // namespace smoothik
