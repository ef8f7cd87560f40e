// A float64 NumPy array owning a new buffer, for the kernels' results (selfcollision.cpp,
// task_rows.cpp).
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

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

}  // namespace smoothik
