#pragma once
// Self-registration of binding groups. Each bind_*.cpp defines a function that adds its
// classes/functions to the module and registers it with SOFTKOOP_BINDINGS(order, fn); module.cpp
// runs them in ascending `order` (a group that uses types bound by another needs a larger
// order). This keeps module.cpp free of a list that every new feature would have to edit.

#include <pybind11/pybind11.h>

#include <functional>
#include <utility>
#include <vector>

namespace softkoop::bindings {

using Binder = void (*)(pybind11::module_&);

inline std::vector<std::pair<int, Binder>>& binder_registry() {
  static std::vector<std::pair<int, Binder>> registry;  // function-local: no init-order issues
  return registry;
}

struct BinderRegistration {
  BinderRegistration(int order, Binder fn) { binder_registry().emplace_back(order, fn); }
};

}  // namespace softkoop::bindings

#define SOFTKOOP_BINDINGS_CAT2(a, b) a##b
#define SOFTKOOP_BINDINGS_CAT(a, b) SOFTKOOP_BINDINGS_CAT2(a, b)
/// Register `fn(py::module_&)` to run at import time, ordered by `order`.
#define SOFTKOOP_BINDINGS(order, fn)                                                            \
  static const ::softkoop::bindings::BinderRegistration SOFTKOOP_BINDINGS_CAT(softkoop_binder_, \
                                                                              __LINE__)(order, fn)
