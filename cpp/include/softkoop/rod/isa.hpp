#pragma once
// Run-time choice of the instruction set used by the rod engine's hot kernels.
//
// The library is built portable (no -march), so the element loops of the rod (Rodrigues
// update, strains/stresses/torques, curvature log map, damper, kick) are compiled a second and
// third time with AVX2 and AVX-512 code generation (cpp/src/rod/rod_kernels_avx2.cpp,
// rod_kernels_avx512.cpp) and vectorised *across elements* (4 / 8 elements per instruction).
// The scalar path (rod.cpp, damper.cpp) is the reference. The vector kernels perform the same
// IEEE operations in the same order per element, without FMA contraction, so every ISA gives
// bit-identical trajectories (checked by cpp/tests/test_rod_isa.cpp).
//
// Selection: "auto" (default) runs the AVX-512 kernels on rods of at least
// kAutoAvx512MinElements elements and the AVX2 kernels on shorter ones, falling back to what the
// CPU supports. With the structure-of-arrays layout AVX-512 is the faster build for rods of 10
// elements and more (grids, arm, cantilever; benchmarks/results/rod.md); below 8 elements every
// 8-wide block would be a partial (lane-by-lane) one, so those rods keep the 4-wide kernels.
// The environment variable SOFTKOOP_ROD_ISA (read once, at first use) = "scalar", "avx2", "avx512" or "auto" forces a choice (an ISA the CPU lacks falls back to
// the best one below it).

#include <string>

namespace softkoop::rod {

enum class RodIsa { Scalar = 0, Avx2 = 1, Avx512 = 2, Auto = 3 };

/// Rods with at least this many elements use the AVX-512 kernels under RodIsa::Auto.
constexpr int kAutoAvx512MinElements = 8;

/// The ISA the rod kernels currently use.
RodIsa rod_isa();
/// Switch ISA for the whole process (for tests and benchmarks). Throws InvalidArgument if the
/// CPU does not support it. Not meant to be called while other threads step rods.
void set_rod_isa(RodIsa isa);
/// True if this CPU (and this build) can run `isa`.
bool rod_isa_supported(RodIsa isa);
/// "scalar", "avx2", "avx512" or "auto".
std::string rod_isa_name(RodIsa isa);

}  // namespace softkoop::rod
