// No include guard: include it once, right after an ISA unit's `#pragma GCC target(...)` that
// enables at least AVX2 and FMA, and before <Eigen/Core> (renamed, see deep/kernels_avx2.cpp).
// Eigen picks its packets from these predefined ISA macros, which the target pragma does not
// define; the AVX-512 unit adds its own on top.
#define __AVX__ 1
#define __AVX2__ 1
#define __FMA__ 1
#define __SSE3__ 1
#define __SSSE3__ 1
#define __SSE4_1__ 1
#define __SSE4_2__ 1
