#pragma once
// Boundary machinery shared by all binding files:
//  * array checks: float64 dtype, ndim and shape, with messages naming the argument and
//    saying what was expected; zero-copy Eigen maps over the numpy buffer;
//  * the GIL policy: long calls are bound with `release_gil` (py::call_guard), and anything
//    that calls back into Python goes through `progress_adapter`, which re-takes the GIL and
//    honours Ctrl-C (PyErr_CheckSignals).
//
// The core assumes validated input; nothing reaches it from Python without these checks.

#include <pybind11/eigen.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <memory>
#include <sstream>
#include <string>

#include "softkoop/common/callback.hpp"
#include "softkoop/common/errors.hpp"
#include "softkoop/common/types.hpp"

namespace softkoop::bindings {

namespace py = pybind11;

/// Bind a long-running call with this to release the GIL for its duration.
using release_gil = py::call_guard<py::gil_scoped_release>;

/// Run `fn` with the GIL released (after the arguments were checked and copied/mapped under
/// the GIL) and return its result. Use for every call that may take more than ~1 ms.
template <class F>
auto without_gil(F&& fn) -> decltype(fn()) {
  py::gil_scoped_release nogil;
  return fn();
}

inline std::string shape_str(const py::array& a) {
  std::ostringstream os;
  os << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) os << (i ? ", " : "") << a.shape(i);
  if (a.ndim() == 1) os << ",";
  os << ")";
  return os.str();
}

/// Check that `a` is a float64 array of the given ndim; -1 in `shape` means "any size".
inline void check_array(const py::array& a, const char* name,
                        std::initializer_list<py::ssize_t> shape) {
  // Compare by kind/size/byte order, not object identity: numpy and numba create distinct but
  // equal float64 dtype objects.
  const py::dtype dt = a.dtype();
  const bool is_f64 = dt.kind() == 'f' && dt.itemsize() == 8 && dt.attr("isnative").cast<bool>();
  if (!is_f64) {
    std::ostringstream os;
    os << name << ": expected a float64 array, got dtype " << std::string(py::str(a.dtype()))
       << "; convert with np.asarray(" << name << ", dtype=np.float64)";
    throw InvalidArgument(os.str());
  }
  if (a.ndim() != static_cast<py::ssize_t>(shape.size())) {
    std::ostringstream os;
    os << name << ": expected a " << shape.size() << "-D array, got " << a.ndim()
       << "-D with shape " << shape_str(a);
    throw InvalidArgument(os.str());
  }
  py::ssize_t i = 0;
  for (py::ssize_t want : shape) {
    if (want >= 0 && a.shape(i) != want) {
      std::ostringstream os;
      os << name << ": expected size " << want << " along axis " << i << ", got shape "
         << shape_str(a);
      throw InvalidArgument(os.str());
    }
    ++i;
  }
}

using StridedMap = Eigen::Map<const MatX, 0, Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;

/// Zero-copy view of a 2-D float64 numpy array as an Eigen matrix (any memory layout).
inline StridedMap as_matrix(const py::array& a, const char* name, py::ssize_t rows = -1,
                            py::ssize_t cols = -1) {
  check_array(a, name, {rows, cols});
  const auto item = static_cast<py::ssize_t>(sizeof(double));
  if (a.strides(0) % item || a.strides(1) % item)
    throw InvalidArgument(std::string(name) + ": array strides are not multiples of 8 bytes");
  return StridedMap(
      static_cast<const double*>(a.data()), a.shape(0), a.shape(1),
      Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>(a.strides(1) / item, a.strides(0) / item));
}

/// Zero-copy view of a 1-D float64 numpy array as an Eigen column vector.
inline Eigen::Map<const VecX, 0, Eigen::InnerStride<Eigen::Dynamic>> as_vector(
    const py::array& a, const char* name, py::ssize_t size = -1) {
  check_array(a, name, {size});
  const auto item = static_cast<py::ssize_t>(sizeof(double));
  return Eigen::Map<const VecX, 0, Eigen::InnerStride<Eigen::Dynamic>>(
      static_cast<const double*>(a.data()), a.shape(0),
      Eigen::InnerStride<Eigen::Dynamic>(a.strides(0) / item));
}

/// Owns a Python callable; drops its reference with the GIL held even when the owning
/// std::function is destroyed on a thread that released it.
class PyCallable {
 public:
  explicit PyCallable(py::object fn) : fn_(std::move(fn)) {}
  ~PyCallable() {
    py::gil_scoped_acquire gil;
    fn_ = py::object();
  }
  const py::object& get() const { return fn_; }

 private:
  py::object fn_;
};

/// Wrap an optional Python callable `fn(done, total) -> bool | None` as a core
/// ProgressCallback. Each call re-takes the GIL, raises KeyboardInterrupt on Ctrl-C, and
/// returns False from `fn` to request a stop. Python exceptions propagate out of the core
/// as py::error_already_set and are re-raised unchanged.
inline ProgressCallback progress_adapter(py::object fn) {
  auto holder = std::make_shared<PyCallable>(std::move(fn));
  return [holder](const Progress& p) -> bool {
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();
    if (holder->get().is_none()) return true;
    py::object r = holder->get()(p.done, p.total);
    return r.is_none() ? true : r.cast<bool>();
  };
}

}  // namespace softkoop::bindings
