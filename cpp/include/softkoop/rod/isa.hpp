#pragma once
// Run-time choice of the kernels the rod engine's hot loops use.
//
// The element loops of the rod (Rodrigues update, strains/stresses/torques, curvature log map,
// damper, kick) are compiled once more per wider ISA (cpp/src/rod/rod_kernels_avx2.cpp,
// rod_kernels_avx512.cpp) and vectorised *across elements* (4 / 8 elements per instruction).
// The scalar path (rod.cpp, damper.cpp) is the reference. The vector kernels perform the same
// IEEE operations in the same order per element, fused multiply-adds exactly where the scalar
// path has them (series::fmadd, softkoop/detail/rod_series.hpp) and no implicit contraction, so
// every choice gives bit-identical trajectories (checked by cpp/tests/test_rod_isa.cpp).
//
// The ISA itself is chosen as for every kernel family (softkoop/common/isa.hpp:
// common::active_isa(KernelFamily::Rod), capped by SOFTKOOP_ISA or its rod alias
// SOFTKOOP_ROD_ISA). What the rod adds is a policy on top of it, RodIsa: one ISA for every rod,
// or Auto (the default), which runs the AVX-512 kernels on rods of at least
// kAutoAvx512MinElements elements and the AVX2 kernels on shorter ones, both within the cap.
// With the structure-of-arrays layout AVX-512 is fastest from 10 elements up
// (benchmarks/results/rod.md); below 8 elements every 8-wide block would be a partial
// (lane-by-lane) one, so those rods keep the 4-wide kernels.

#include <string>

#include "softkoop/common/isa.hpp"

namespace softkoop::rod {

/// The rod kernels' policy: Scalar, Avx2 and Avx512 are the common::Isa of the same value
/// (Scalar = Isa::Baseline: the scalar reference path) for every rod; Auto picks per rod size.
enum class RodIsa { Scalar = 0, Avx2 = 1, Avx512 = 2, Auto = 3 };

/// Rods with at least this many elements use the AVX-512 kernels under RodIsa::Auto.
constexpr int kAutoAvx512MinElements = 8;

/// The policy the rod kernels currently use (initially Auto, or Scalar if the cap is baseline).
RodIsa rod_isa();
/// Switch policy for the whole process (for tests and benchmarks; the environment cap does not
/// apply). Throws InvalidArgument if the CPU does not support it. Not meant to be called while
/// other threads step rods.
void set_rod_isa(RodIsa isa);
/// True if this CPU (and this build) can run `isa`.
bool rod_isa_supported(RodIsa isa);
/// "scalar", "avx2", "avx512" or "auto".
std::string rod_isa_name(RodIsa isa);
/// The ISA whose kernels step a rod of `n_elems` elements under the current policy.
common::Isa rod_kernel_isa(int n_elems);

}  // namespace softkoop::rod
