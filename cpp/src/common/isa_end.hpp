// Closes the region isa_begin.hpp opened: the target pragma, the diagnostics it silenced and
// the ISA macros it defined. The unit's code after this point is compiled for the baseline ISA
// again (the kernel-table accessors that portable code calls). Eigen must not be included
// after it (its include guard would keep the renamed copy).

#if !defined(SOFTKOOP_ISA_UNIT_NAME)
#error "isa_end.hpp without isa_begin.hpp"
#endif

#if defined(SOFTKOOP_ISA_UNIT_EIGEN)
#undef Eigen
#endif

#ifdef SOFTKOOP_ISA_DEFINED_AVX
#undef __AVX__
#undef SOFTKOOP_ISA_DEFINED_AVX
#endif
#ifdef SOFTKOOP_ISA_DEFINED_AVX2
#undef __AVX2__
#undef SOFTKOOP_ISA_DEFINED_AVX2
#endif
#ifdef SOFTKOOP_ISA_DEFINED_FMA
#undef __FMA__
#undef SOFTKOOP_ISA_DEFINED_FMA
#endif
#ifdef SOFTKOOP_ISA_DEFINED_SSE3
#undef __SSE3__
#undef SOFTKOOP_ISA_DEFINED_SSE3
#endif
#ifdef SOFTKOOP_ISA_DEFINED_SSSE3
#undef __SSSE3__
#undef SOFTKOOP_ISA_DEFINED_SSSE3
#endif
#ifdef SOFTKOOP_ISA_DEFINED_SSE4_1
#undef __SSE4_1__
#undef SOFTKOOP_ISA_DEFINED_SSE4_1
#endif
#ifdef SOFTKOOP_ISA_DEFINED_SSE4_2
#undef __SSE4_2__
#undef SOFTKOOP_ISA_DEFINED_SSE4_2
#endif
#ifdef SOFTKOOP_ISA_DEFINED_AVX512F
#undef __AVX512F__
#undef SOFTKOOP_ISA_DEFINED_AVX512F
#endif
#ifdef SOFTKOOP_ISA_DEFINED_AVX512DQ
#undef __AVX512DQ__
#undef SOFTKOOP_ISA_DEFINED_AVX512DQ
#endif
#ifdef SOFTKOOP_ISA_DEFINED_AVX512VL
#undef __AVX512VL__
#undef SOFTKOOP_ISA_DEFINED_AVX512VL
#endif
#ifdef SOFTKOOP_ISA_DEFINED_AVX512BW
#undef __AVX512BW__
#undef SOFTKOOP_ISA_DEFINED_AVX512BW
#endif

#if defined(SOFTKOOP_ISA_PUSHED)
#pragma GCC diagnostic pop
#pragma GCC pop_options
#undef SOFTKOOP_ISA_PUSHED
#endif
