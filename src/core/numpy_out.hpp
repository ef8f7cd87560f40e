// A float64 NumPy array owning a new buffer, for the kernels' results (selfcollision.cpp,
// task_rows.cpp).
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstdint>
#include <initializer_list>

namespace smoothik {

using NumpyOut = nanobind::ndarray<nanobind::numpy, double>;

// A new (shape...) array; `data` points at its buffer.
inline NumpyOut new_array(std::initializer_list<size_t> shape, double*& data) {
  size_t n = 1;
  for (size_t s : shape) n *= s;
  data = new double[n ? n : 1];
  nanobind::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return NumpyOut(data, shape.size(), shape.begin(), owner);
}

// A new (shape...) int64 array (indices); `data` points at its buffer.
using IndexOut = nanobind::ndarray<nanobind::numpy, int64_t>;
inline IndexOut new_index_array(std::initializer_list<size_t> shape, int64_t*& data) {
  size_t n = 1;
  for (size_t s : shape) n *= s;
  data = new int64_t[n ? n : 1];
  nanobind::capsule owner(data, [](void* p) noexcept { delete[] static_cast<int64_t*>(p); });
  return IndexOut(data, shape.size(), shape.begin(), owner);
}

}  // namespace smoothik
