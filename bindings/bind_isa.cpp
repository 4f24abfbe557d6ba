// softkoop._core.isa / cpu_isa: which instruction set the compiled kernels run on
// (softkoop/common/isa.hpp).
#include <string>

#include "common.hpp"
#include "registry.hpp"
#include "softkoop/common/isa.hpp"

namespace py = pybind11;
using namespace softkoop;

namespace {

common::KernelFamily family_named(const std::string& name) {
  if (name == "rod") return common::KernelFamily::Rod;
  if (name == "deep") return common::KernelFamily::Deep;
  if (name == "gram") return common::KernelFamily::Gram;
  if (name == "rollout") return common::KernelFamily::Rollout;
  throw InvalidArgument("family: expected 'rod', 'deep', 'gram' or 'rollout', got '" + name + "'");
}

void bind_isa(py::module_& m) {
  m.def(
      "cpu_isa", [] { return std::string(common::isa_name(common::cpu_isa())); },
      "Widest instruction set of this CPU the kernels are built for: 'baseline', 'avx2' "
      "(AVX2 + FMA) or 'avx512' (AVX-512 F/DQ/VL/BW).");
  m.def(
      "isa",
      [](const std::string& family) {
        return std::string(common::isa_name(common::active_isa(family_named(family))));
      },
      py::arg("family") = "rollout",
      "Instruction set a kernel family ('rod', 'deep', 'gram' or 'rollout') runs on: the CPU's, "
      "capped by the environment variable SOFTKOOP_ISA (baseline | avx2 | avx512 | auto) and, "
      "for 'rod' and 'deep', by their aliases SOFTKOOP_ROD_ISA / SOFTKOOP_DEEP_ISA. The rod "
      "engine may use a narrower build on short rods (softkoop/rod/isa.hpp).");
}

}  // namespace

SOFTKOOP_BINDINGS(0, bind_isa);
