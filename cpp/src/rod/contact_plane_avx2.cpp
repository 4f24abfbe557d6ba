// AVX2 build of the rod-plane contact's per-element passes (contact_plane_kernels.hpp), four
// elements per instruction. Selected by RodPlaneContact when the rod kernels run wider than the
// baseline (rod_kernel_isa). The ISA region (common/isa_begin.hpp) enables the instructions for
// this unit's formulas only; they have internal linkage and the unit instantiates no Eigen or
// standard-library templates inside it. No FMA: the results stay bit-identical to the baseline
// passes (each lane does the scalar formula's IEEE operations in their order).
#include <cmath>
#include <cstdint>
#include <immintrin.h>

#include "contact_plane_arrays.hpp"

#define SOFTKOOP_ISA_UNIT 1
#include "common/isa_begin.hpp"
#if SOFTKOOP_ISA_COMPILED
// GCC contracts a*b + c into FMA whenever the target has it, which would change the bits.
#pragma GCC optimize("fp-contract=off")
// The formulas are defined inside the region (after both pragmas), so their instantiations
// take its target and no contraction.
#include "contact_plane_kernels.hpp"

namespace softkoop::rod {
namespace {
namespace lanes {

typedef double Lane4 __attribute__((vector_size(32)));
typedef std::int64_t Mask4 __attribute__((vector_size(32)));

template <>
struct Lanes<Lane4> {
  using Mask = Mask4;
  static constexpr int W = 4;
  static Lane4 splat(double c) { return Lane4{c, c, c, c}; }
  static Lane4 load(const double* p, int s, int k) {
    if (s == 1) return (Lane4)_mm256_loadu_pd(p + k);
    return Lane4{p[k * s], p[(k + 1) * s], p[(k + 2) * s], p[(k + 3) * s]};
  }
  static void store(double* p, int s, int k, Lane4 a) {
    if (s == 1) {
      _mm256_storeu_pd(p + k, (__m256d)a);
      return;
    }
    for (int i = 0; i < 4; ++i) p[(k + i) * s] = a[i];
  }
  static Mask flag(const char* c, int k) {
    return Mask{c[k] != 0 ? -1 : 0, c[k + 1] != 0 ? -1 : 0, c[k + 2] != 0 ? -1 : 0,
                c[k + 3] != 0 ? -1 : 0};
  }
  static void store_flag(char* c, int k, Mask m) {
    for (int i = 0; i < 4; ++i) c[k + i] = m[i] != 0;
  }
  static Lane4 sqrt(Lane4 a) { return (Lane4)_mm256_sqrt_pd((__m256d)a); }
  static Lane4 abs(Lane4 a) {  // clears the sign bit, as fabs
    return (Lane4)((Mask4)a & Mask4{INT64_MAX, INT64_MAX, INT64_MAX, INT64_MAX});
  }
  static Lane4 select(Mask m, Lane4 a, Lane4 b) { return m ? a : b; }
  static bool all(Mask m) { return _mm256_movemask_pd((__m256d)m) == 0xF; }
};

}  // namespace lanes

void normal_response_all(const PlaneContactArrays& a) {
  for_elements<lanes::Lane4>(a.ne, [&](auto t, int k) { normal_response<decltype(t)>(a, k); });
}
void normal_and_kinetic_friction_all(const PlaneContactArrays& a) {
  for_elements<lanes::Lane4>(
      a.ne, [&](auto t, int k) { normal_and_kinetic_friction<decltype(t)>(a, k); });
}
void static_friction_all(const PlaneContactArrays& a) {
  for_elements<lanes::Lane4>(a.ne, [&](auto t, int k) { static_friction<decltype(t)>(a, k); });
}

constexpr PlaneContactPasses kAvx2Passes{element_total_forces, elements_to_nodes,
                                         normal_response_all, normal_and_kinetic_friction_all,
                                         static_friction_all};

}  // namespace
}  // namespace softkoop::rod

#endif  // SOFTKOOP_ISA_COMPILED
#include "common/isa_end.hpp"

namespace softkoop::rod {
#if SOFTKOOP_ISA_COMPILED
const PlaneContactPasses* plane_contact_avx2() { return &kAvx2Passes; }
#else
const PlaneContactPasses* plane_contact_avx2() { return nullptr; }
#endif
}  // namespace softkoop::rod
