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

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <type_traits>

namespace smoothik {

// A read-only view of a Dim-dimensional array of T (float64 or int64), C-contiguous when
// CContig: the kernels' inputs.  A NumPy array of that dtype (aligned, native byte order) is
// read through NumPy's C API; anything else through nanobind's ndarray caster, which converts
// as nanobind does.  (nanobind 3 imports every array through __dlpack__: a Python method call
// and a capsule, about 1,500 instructions an array, on the hundred arrays an update passes.)
// The same interface as nanobind's ndarray where the kernels use it: data(), shape(i),
// stride(i) in elements, ndim(), size(), operator()(i, ...).
template <class T, int Dim, bool CContig>
class ArrayIn {
 public:
  using Nd = std::conditional_t<
      CContig, nanobind::ndarray<const T, nanobind::ndim<Dim>, nanobind::c_contig,
                                 nanobind::device::cpu>,
      nanobind::ndarray<const T, nanobind::ndim<Dim>, nanobind::device::cpu>>;

  const T* data() const { return data_; }
  size_t shape(size_t i) const { return shape_[i]; }
  int64_t stride(size_t i) const { return stride_[i]; }
  size_t ndim() const { return Dim; }
  size_t size() const {
    size_t n = 1;
    for (int i = 0; i < Dim; ++i) n *= shape_[i];
    return n;
  }
  template <class... Index>
  const T& operator()(Index... index) const {
    static_assert(sizeof...(Index) == Dim, "one index a dimension");
    const int64_t at[] = {static_cast<int64_t>(index)...};
    int64_t offset = 0;
    for (int i = 0; i < Dim; ++i) offset += at[i] * stride_[i];
    return data_[offset];
  }

  // From a NumPy array of the exact kind; false leaves the view as it was.
  bool read_numpy(PyObject* o) {
    if (!PyArray_Check(o)) return false;
    PyArrayObject* a = reinterpret_cast<PyArrayObject*>(o);
    if (PyArray_NDIM(a) != Dim || PyArray_ITEMSIZE(a) != static_cast<npy_intp>(sizeof(T)) ||
        !PyArray_ISBEHAVED_RO(a) || (CContig && !PyArray_IS_C_CONTIGUOUS(a))) {
      return false;
    }
    const int type = PyArray_TYPE(a);
    if constexpr (std::is_same_v<T, double>) {
      if (type != NPY_DOUBLE) return false;
    } else {
      if (type != NPY_LONG && type != NPY_LONGLONG) return false;
    }
    const npy_intp* dims = PyArray_DIMS(a);
    const npy_intp* strides = PyArray_STRIDES(a);
    for (int i = 0; i < Dim; ++i) {
      if (strides[i] % static_cast<npy_intp>(sizeof(T)) != 0) return false;
    }
    for (int i = 0; i < Dim; ++i) {
      shape_[i] = static_cast<size_t>(dims[i]);
      stride_[i] = static_cast<int64_t>(strides[i] / static_cast<npy_intp>(sizeof(T)));
    }
    data_ = static_cast<const T*>(PyArray_DATA(a));
    owner_ = nanobind::borrow(o);  // alive as long as the view (nb::cast of a temporary)
    nd_ = Nd();
    return true;
  }

  // From nanobind's ndarray (any other input it accepts).
  void read_ndarray(const Nd& nd) {
    nd_ = nd;
    owner_ = nanobind::object();
    data_ = nd_.data();
    for (int i = 0; i < Dim; ++i) {
      shape_[i] = nd_.shape(i);
      stride_[i] = nd_.stride(i);
    }
  }

 private:
  const T* data_ = nullptr;
  size_t shape_[Dim] = {};
  int64_t stride_[Dim] = {};
  nanobind::object owner_;
  Nd nd_;
};

// Inputs of any strides (Pinocchio's arrays come column-major, a user's either way).
using In1 = ArrayIn<double, 1, false>;
using In2 = ArrayIn<double, 2, false>;
using In3 = ArrayIn<double, 3, false>;
using IndexIn = ArrayIn<int64_t, 1, false>;
// C-contiguous inputs, read without copies.
using CArr1 = ArrayIn<double, 1, true>;
using CArr2 = ArrayIn<double, 2, true>;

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

// The buffer of `o`, a writable C-contiguous float64 NumPy array of exactly `shape` (the
// kernels filling arrays a caller made); throws ValueError otherwise.
inline double* writable_array(nanobind::handle o, std::initializer_list<size_t> shape,
                              const char* what) {
  PyObject* p = o.ptr();
  bool ok = PyArray_Check(p);
  PyArrayObject* a = reinterpret_cast<PyArrayObject*>(p);
  ok = ok && PyArray_TYPE(a) == NPY_DOUBLE && PyArray_ISCARRAY(a) &&
       PyArray_NDIM(a) == static_cast<int>(shape.size());
  int i = 0;
  for (size_t s : shape) {
    ok = ok && static_cast<size_t>(PyArray_DIM(a, i++)) == s;
  }
  if (!ok) throw nanobind::value_error(what);
  return static_cast<double*>(PyArray_DATA(a));
}

}  // namespace smoothik

namespace nanobind::detail {

template <class T, int Dim, bool CContig>
struct type_caster<smoothik::ArrayIn<T, Dim, CContig>> {
  using View = smoothik::ArrayIn<T, Dim, CContig>;
  NB_TYPE_CASTER(View, const_name("numpy.ndarray"))

  bool from_python(handle src, uint32_t flags, cleanup_list* cleanup) noexcept {
    if (value.read_numpy(src.ptr())) return true;
    make_caster<typename View::Nd> inner;
    if (!inner.from_python(src, flags, cleanup)) return false;
    value.read_ndarray(inner.value);
    return true;
  }

  static handle from_cpp(const View&, rv_policy, cleanup_list*) noexcept = delete;
};

}  // namespace nanobind::detail
