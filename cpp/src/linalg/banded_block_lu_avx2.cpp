// AVX2 + FMA build of BandedBlockLU's solve sweeps (banded_block_solve_impl.hpp): the block
// columns are 12 doubles, three 4-wide registers. Selected at run time (banded_block_lu.cpp)
// when common::active_isa() allows AVX2. FMA contraction is allowed here: the solve has no
// bit-identity contract with the baseline build, only the accuracy of a backward-stable solve.
#define SOFTKOOP_ISA_UNIT 1
#include "common/isa_begin.hpp"
#if SOFTKOOP_ISA_COMPILED
#include "banded_block_solve_impl.hpp"
#endif
#include "common/isa_end.hpp"

namespace softkoop::linalg::block_solve {
#if SOFTKOOP_ISA_COMPILED
SolveFn avx2_solve() { return &solve_blocks; }
#else
SolveFn avx2_solve() { return nullptr; }
#endif
}  // namespace softkoop::linalg::block_solve
