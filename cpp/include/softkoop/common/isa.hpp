#pragma once
// The instruction sets the core's hot kernels are compiled for, and the one run-time choice
// among them that every kernel family (rod, deep, EDMD Gram, Koopman rollout) follows.
//
// The library is built portable (no -march), so each family compiles its kernels once per ISA
// (units that open with cpp/src/common/isa_begin.hpp) and picks a build at run time with its own
// `table_for(Isa)`. What it passes is `active_isa(family)` = min(cpu_isa(), cap), where the cap
// comes from the environment, read once per process:
//
//   SOFTKOOP_ISA      = baseline | avx2 | avx512 | auto   (all families; default auto = no cap)
//   SOFTKOOP_ROD_ISA  = scalar | avx2 | avx512 | auto     (rod family only; deprecated alias)
//   SOFTKOOP_DEEP_ISA = generic | avx2 | avx512 | auto    (deep family only; deprecated alias)
//
// "sse2", "scalar" and "generic" are accepted as names of the baseline. When both SOFTKOOP_ISA
// and a family alias are set, the lower of the two caps applies. Any other value is rejected
// with InvalidArgument (raised by the first kernel selection, i.e. at import of the bindings).

#include <string>

namespace softkoop::common {

/// Instruction sets, in increasing order. Baseline: x86-64 SSE2 (or whatever the compiler
/// targets on other architectures). Avx2: AVX2 + FMA. Avx512: AVX-512 F, DQ, VL and BW.
enum class Isa { Baseline = 0, Avx2 = 1, Avx512 = 2 };

/// The kernel families that select an ISA (each may carry its own legacy environment alias).
enum class KernelFamily { Rod, Deep, Gram, Rollout };

/// Widest ISA this CPU runs, detected once (the only CPU-feature query in the core).
Isa cpu_isa();
/// The cap the environment sets for `family` (Isa::Avx512 when nothing caps it). Read once;
/// throws InvalidArgument naming the variable if a value is not an ISA name.
Isa isa_cap(KernelFamily family);
/// min(cpu_isa(), isa_cap(family)): the ISA `family` runs its kernels on.
Isa active_isa(KernelFamily family);
/// min(cpu_isa(), SOFTKOOP_ISA's cap): the ISA every family without an alias runs on.
Isa active_isa();
/// True if this CPU can run code compiled for `isa`.
bool cpu_runs(Isa isa);

/// "baseline", "avx2" or "avx512".
const char* isa_name(Isa isa);
/// Inverse of isa_name; also accepts "sse2", "scalar" and "generic" for the baseline. Throws
/// InvalidArgument (message names `what`) for anything else.
Isa parse_isa(const std::string& name, const std::string& what = "ISA name");

}  // namespace softkoop::common
