// Frame placements read by the kernels: straight from a Pinocchio data's oMf storage through a
// placement view (smoothik.robot.PlacementView, its layout checked when the view is made), or,
// for any other sequence of SE3 (a data of the user's own), through Python
// (oMf[frame].homogeneous).  A Python read costs about a microsecond a frame, on each of the
// dozen frames an update reads several times.
#pragma once

#include <nanobind/nanobind.h>

#include <cstddef>
#include <cstdint>

#include "numpy_out.hpp"

namespace smoothik {

// smoothik.robot.PlacementView, registered at import (register_placement_view): a tuple
// (data, base, n_frames, stride) of n_frames SE3 laid out every `stride` bytes from the
// address `base`, each a column-major 3x3 rotation followed by the translation (Pinocchio's
// SE3), the data holding them kept alive by the tuple.  Only that exact type is read as
// addresses.
PyTypeObject*& placement_view_type();

class PlacementSource {
 public:
  explicit PlacementSource(nanobind::handle placements) : seq_(placements) {
    PyObject* p = placements.ptr();
    if (placement_view_type() == nullptr || Py_TYPE(p) != placement_view_type() ||
        PyTuple_GET_SIZE(p) != 4) {
      return;
    }
    base_ = static_cast<uintptr_t>(PyLong_AsSize_t(PyTuple_GET_ITEM(p, 1)));
    n_frames_ = PyLong_AsSize_t(PyTuple_GET_ITEM(p, 2));
    stride_ = PyLong_AsSize_t(PyTuple_GET_ITEM(p, 3));
    if (PyErr_Occurred()) throw nanobind::python_error();
    direct_ = true;
  }

  // Rotation R[i][j] and translation t[i] [m] of frame `frame`.
  void read(int64_t frame, double R[3][3], double t[3]) const {
    if (direct_) {
      if (frame < 0 || static_cast<size_t>(frame) >= n_frames_) {
        throw nanobind::index_error("a frame index is outside the placements");
      }
      const double* p =
          reinterpret_cast<const double*>(base_ + static_cast<size_t>(frame) * stride_);
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) R[i][j] = p[i + 3 * j];
        t[i] = p[9 + i];
      }
      return;
    }
    In2 h = nanobind::cast<In2>(seq_[frame].attr("homogeneous"));
    if (h.shape(0) != 4 || h.shape(1) != 4) throw nanobind::value_error("placements must be SE3");
    const double* d = h.data();
    const int64_t h0 = h.stride(0), h1 = h.stride(1);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) R[i][j] = d[i * h0 + j * h1];
      t[i] = d[i * h0 + 3 * h1];
    }
  }

 private:
  nanobind::handle seq_;
  bool direct_ = false;
  uintptr_t base_ = 0;
  size_t n_frames_ = 0;
  size_t stride_ = 0;
};

}  // namespace smoothik
