// softkoop._core: the compiled core. Binding groups register themselves (registry.hpp);
// this file owns the exception mapping and the module metadata.
#include <pybind11/gil_safe_call_once.h>

#include <algorithm>
#include <cstring>

#include "common.hpp"
#include "registry.hpp"

namespace py = pybind11;
using namespace softkoop;

namespace {

// Exception types created once per interpreter (pybind11's recommended pattern).
PYBIND11_CONSTINIT py::gil_safe_call_once_and_store<py::object> diverged_type;
PYBIND11_CONSTINIT py::gil_safe_call_once_and_store<py::object> solver_error_type;
PYBIND11_CONSTINIT py::gil_safe_call_once_and_store<py::object> not_pd_type;
PYBIND11_CONSTINIT py::gil_safe_call_once_and_store<py::object> interrupted_type;

py::object new_exception(py::module_& m, const char* name, PyObject* base, const char* doc) {
  std::string qual = std::string("softkoop._core.") + name;
  py::object t = py::reinterpret_steal<py::object>(
      PyErr_NewExceptionWithDoc(qual.c_str(), doc, base, nullptr));
  m.attr(name) = t;
  return t;
}

void register_exceptions(py::module_& m) {
  diverged_type.call_once_and_store_result([&] {
    return new_exception(m, "SimulationDiverged", PyExc_RuntimeError,
                         "The simulation produced non-finite state. Attributes: step, time, rod.");
  });
  solver_error_type.call_once_and_store_result([&] {
    return new_exception(m, "SolverError", PyExc_RuntimeError,
                         "A numerical solver failed (factorisation breakdown, no convergence).");
  });
  not_pd_type.call_once_and_store_result([&] {
    return new_exception(m, "NotPositiveDefiniteError", PyExc_ValueError,
                         "A matrix that must be symmetric positive definite is not.");
  });
  interrupted_type.call_once_and_store_result([&] {
    return new_exception(m, "Interrupted", PyExc_RuntimeError,
                         "A long computation was stopped by its callback.");
  });
  // Translators run most-recently-registered first; project types are matched before the
  // generic std:: mapping that pybind11 provides (invalid_argument -> ValueError, ...).
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const SimulationDiverged& e) {
      py::object inst = diverged_type.get_stored()(e.what());
      inst.attr("step") = e.step();
      inst.attr("time") = e.time();
      inst.attr("rod") = e.rod();
      PyErr_SetObject(diverged_type.get_stored().ptr(), inst.ptr());
    } catch (const NotPositiveDefinite& e) {
      PyErr_SetString(not_pd_type.get_stored().ptr(), e.what());
    } catch (const SolverError& e) {
      PyErr_SetString(solver_error_type.get_stored().ptr(), e.what());
    } catch (const Interrupted& e) {
      PyErr_SetString(interrupted_type.get_stored().ptr(), e.what());
    } catch (const NotImplemented& e) {
      PyErr_SetString(PyExc_NotImplementedError, e.what());
    }
  });
}

// pybind11 marks a method's `self` "not None" only when the method also names its arguments
// (py::arg, detail::append_self_arg_if_needed); for the others None converts to a null `self`,
// so `RodSystem.n_rods(None)` or `SomeClass.prop.fget(None)` dereferenced null. Give every
// method, property accessor and overload of the module's classes that record, as pybind11 does
// itself when py::arg is present (the positional-only calling convention stays as it was).
void refuse_none_self(py::handle fn) {
  py::handle f = py::detail::get_function(fn);
  if (!f || !PyCFunction_Check(f.ptr())) return;
  PyObject* self = PyCFunction_GET_SELF(f.ptr());
  if (!self || Py_TYPE(self) != py::detail::get_function_record_PyTypeObject()) return;
  for (auto* rec = py::detail::function_record_ptr_from_PyObject(self); rec; rec = rec->next)
    if (rec->is_method && rec->args.empty())
      // The name is heap-allocated: pybind11 frees every argument name with the record.
      rec->args.emplace_back(strdup("self"), nullptr, py::handle(), /*convert=*/true,
                             /*none=*/false);
}

void refuse_none_self_in(py::handle scope, int depth) {
  py::dict d = scope.attr("__dict__");
  for (auto item : d) {
    py::handle v = item.second;
    if (PyModule_Check(v.ptr()) && depth < 2) {
      refuse_none_self_in(v, depth + 1);
    } else if (PyType_Check(v.ptr())) {
      py::dict members =
          py::reinterpret_borrow<py::dict>(reinterpret_cast<PyTypeObject*>(v.ptr())->tp_dict);
      for (auto member : members) {
        py::handle x = member.second;
        if (PyObject_TypeCheck(x.ptr(), &PyProperty_Type)) {
          for (const char* acc : {"fget", "fset"}) {
            py::object a = py::reinterpret_borrow<py::object>(x).attr(acc);
            if (!a.is_none()) refuse_none_self(a);
          }
        } else {
          refuse_none_self(x);
        }
      }
    }
  }
}

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "softkoop compiled core: Cosserat rods, Koopman identification, dense-form MPC.";
  m.attr("__version__") = SOFTKOOP_VERSION;
  register_exceptions(m);
  auto& binders = softkoop::bindings::binder_registry();
  std::stable_sort(binders.begin(), binders.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& entry : binders) entry.second(m);
  refuse_none_self_in(m, 0);
}
