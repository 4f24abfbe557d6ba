// Opens the region of an ISA unit: the translation units that compile a kernel family once more
// for a wider instruction set (rod_kernels_avx2.cpp, deep/kernels_avx512.cpp, ...). Closed by
// isa_end.hpp. No include guard: each unit includes the pair exactly once.
//
// Before including, the unit defines
//   SOFTKOOP_ISA_UNIT        1 (AVX2 + FMA) or 2 (AVX-512 F, DQ, VL, BW), the common::Isa value;
//   SOFTKOOP_ISA_UNIT_EIGEN  (optional) if the region includes Eigen.
// and gets
//   SOFTKOOP_ISA_COMPILED    1 if the region is compiled for that ISA, 0 if this compiler can't
//                            (then the unit builds its baseline code, or no table at all);
//   SOFTKOOP_ISA_UNIT_NAME   "avx2" / "avx512".
//
// Why a pragma and not per-file -mavx2 flags: everything the region instantiates with inline or
// template linkage (the standard library, Eigen) could be merged by the linker with the portable
// copies other units use, and a portable caller would then run AVX2 code. The pragma applies to
// the region only: the standard headers are included before it (isa_baseline_std.hpp), Eigen's
// namespace is renamed per ISA inside it so that none of its symbols is shared with the portable
// Eigen, and the unit's own kernels have internal linkage. Eigen selects its packets from the
// compiler's ISA macros (__AVX2__, ...), which a target pragma does not define, so the region
// defines the missing ones and isa_end.hpp removes them again.

#if !defined(SOFTKOOP_ISA_UNIT) || (SOFTKOOP_ISA_UNIT != 1 && SOFTKOOP_ISA_UNIT != 2)
#error "define SOFTKOOP_ISA_UNIT to 1 (AVX2) or 2 (AVX-512) before including isa_begin.hpp"
#endif

#if defined(SOFTKOOP_ISA_UNIT_EIGEN)
#include "common/isa_baseline_std.hpp"
#endif

#if SOFTKOOP_ISA_UNIT == 1
#define SOFTKOOP_ISA_UNIT_NAME "avx2"
#else
#define SOFTKOOP_ISA_UNIT_NAME "avx512"
#endif

#if SOFTKOOP_ISA_UNIT == 1 && defined(__AVX2__) && defined(__FMA__)
#define SOFTKOOP_ISA_COMPILED 1  // the whole build targets it already (e.g. SOFTKOOP_NATIVE)
#elif SOFTKOOP_ISA_UNIT == 2 && defined(__AVX512F__) && defined(__AVX512DQ__) && \
    defined(__AVX512VL__) && defined(__AVX512BW__)
#define SOFTKOOP_ISA_COMPILED 1
#elif defined(__GNUC__) && !defined(__clang__) && (defined(__x86_64__) || defined(__i386__))
#define SOFTKOOP_ISA_COMPILED 1
#define SOFTKOOP_ISA_PUSHED 1
#pragma GCC push_options
#pragma GCC diagnostic push
#if SOFTKOOP_ISA_UNIT == 1
#pragma GCC target("avx,avx2,fma,sse3,ssse3,sse4.1,sse4.2,popcnt")
#else
#pragma GCC target( \
    "avx,avx2,fma,sse3,ssse3,sse4.1,sse4.2,popcnt,avx512f,avx512dq,avx512vl,avx512bw")
// GCC 12 reports false positives inside its own avx512fintrin.h (_mm512_extractf64x4_pd, and
// the _mm512_undefined_pd() pass-through operand of min/max/roundscale).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
// Vectors returned by value between functions of the region only (never across a unit's
// interface, which takes and returns scalars and pointers): the ABI note does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"

#if defined(SOFTKOOP_ISA_UNIT_EIGEN)
// The macros Eigen keys its packets on; each one defined here is undefined by isa_end.hpp.
#ifndef __AVX__
#define __AVX__ 1
#define SOFTKOOP_ISA_DEFINED_AVX
#endif
#ifndef __AVX2__
#define __AVX2__ 1
#define SOFTKOOP_ISA_DEFINED_AVX2
#endif
#ifndef __FMA__
#define __FMA__ 1
#define SOFTKOOP_ISA_DEFINED_FMA
#endif
#ifndef __SSE3__
#define __SSE3__ 1
#define SOFTKOOP_ISA_DEFINED_SSE3
#endif
#ifndef __SSSE3__
#define __SSSE3__ 1
#define SOFTKOOP_ISA_DEFINED_SSSE3
#endif
#ifndef __SSE4_1__
#define __SSE4_1__ 1
#define SOFTKOOP_ISA_DEFINED_SSE4_1
#endif
#ifndef __SSE4_2__
#define __SSE4_2__ 1
#define SOFTKOOP_ISA_DEFINED_SSE4_2
#endif
#if SOFTKOOP_ISA_UNIT == 2
#ifndef __AVX512F__
#define __AVX512F__ 1
#define SOFTKOOP_ISA_DEFINED_AVX512F
#endif
#ifndef __AVX512DQ__
#define __AVX512DQ__ 1
#define SOFTKOOP_ISA_DEFINED_AVX512DQ
#endif
#ifndef __AVX512VL__
#define __AVX512VL__ 1
#define SOFTKOOP_ISA_DEFINED_AVX512VL
#endif
#ifndef __AVX512BW__
#define __AVX512BW__ 1
#define SOFTKOOP_ISA_DEFINED_AVX512BW
#endif
#endif  // SOFTKOOP_ISA_UNIT == 2
#endif  // SOFTKOOP_ISA_UNIT_EIGEN

#else
#define SOFTKOOP_ISA_COMPILED 0  // not GCC on x86: the unit falls back to its baseline code
#endif

#if defined(SOFTKOOP_ISA_UNIT_EIGEN)
// One Eigen per ISA (shared by the units of that ISA, which all run only when it is active).
#if SOFTKOOP_ISA_UNIT == 1
#define Eigen softkoop_eigen_avx2
#else
#define Eigen softkoop_eigen_avx512
#endif
#endif
