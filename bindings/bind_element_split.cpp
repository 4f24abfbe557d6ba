// softkoop._core.rod.element_split / set_element_split: one long rod's step over two threads
// (softkoop/rod/element_split.hpp).
#include <optional>
#include <string>

#include "common.hpp"
#include "registry.hpp"
#include "softkoop/common/errors.hpp"
#include "softkoop/rod/element_split.hpp"

namespace py = pybind11;
using namespace softkoop;
using namespace softkoop::rod;

namespace {

ElementSplit split_named(const std::string& name) {
  if (name == "off") return ElementSplit::Off;
  if (name == "on") return ElementSplit::On;
  if (name == "auto") return ElementSplit::Auto;
  throw InvalidArgument("mode: expected 'off', 'on' or 'auto', got '" + name + "'");
}

void bind_element_split(py::module_& root) {
  py::module_ m = root.attr("rod").cast<py::module_>();
  m.def(
      "element_split", [] { return std::string(element_split_name(element_split())); },
      "The policy for splitting one rod's explicit step over two threads by element ranges: "
      "'off' (the default), 'auto' (rods of at least element_split_min_elements() elements, "
      "when the machine has two hardware threads and timing says the split is faster) or 'on' "
      "(every rod of at least 32 elements). "
      "The initial value comes from the environment variable SOFTKOOP_ROD_SPLIT. Results are "
      "bit-identical either way; simulate_batch's worker threads never split.");
  m.def(
      "set_element_split",
      [](const std::string& mode, std::optional<int> min_elements) {
        const ElementSplit s = split_named(mode);
        if (min_elements) set_element_split_min_elements(*min_elements);
        set_element_split(s);
      },
      py::arg("mode"), py::arg("min_elements") = py::none(),
      "Set the split policy for the whole process (see element_split). mode: 'off', 'on' or "
      "'auto'; min_elements (optional, >= 32): the rod size from which 'auto' splits. Not meant "
      "to be called while other threads step rods.");
  m.def("element_split_min_elements", &element_split_min_elements,
        "The rod size [elements] from which the 'auto' policy splits a rod's step.");
  m.def(
      "element_split_stats",
      [] {
        const ElementSplitStats s = element_split_stats();
        py::dict d;
        d["jobs"] = s.jobs;
        d["chunks"] = s.chunks;
        d["worker_chunks"] = s.worker_chunks;
        return d;
      },
      "Counters since the process started: split kernel calls ('jobs'), their chunks (one "
      "element range of one phase each) and how many of those the worker thread ran "
      "('worker_chunks'; the rest ran on the stepping thread while the worker was not running).");
  m.def("element_split_active", &element_split_active, py::arg("n_elements"),
        "True if a rod of n_elements elements stepped on this thread now would be split.");
}

}  // namespace

SOFTKOOP_BINDINGS(11, bind_element_split);
