#include "softkoop/detail/koopman_dense_rows.hpp"

#include <algorithm>

#include "softkoop/common/isa.hpp"

namespace softkoop::koopman {

namespace {

// Vectors of doubles: 8 lanes (AVX-512), 4 (AVX2), 2 (baseline SSE2). Each kernel uses its
// ISA's native width. Generic vectors wider than the ISA's registers are lowered by GCC
// lane-group by lane-group, and their scalar broadcasts (x · w) go through the stack, which
// stalls on store forwarding (AMD Zen 1 in particular).
using v8d = double __attribute__((vector_size(64)));
using v4d = double __attribute__((vector_size(32)));
using v2d = double __attribute__((vector_size(16)));
constexpr Index kLanes = 8;  // rows are padded to a multiple of the widest vector

template <class Vec>
constexpr int lanes_of = static_cast<int>(sizeof(Vec) / sizeof(double));

// always_inline throughout: these helpers are compiled inside each ISA wrapper below, with that
// wrapper's target, instead of once for the baseline ISA.
// *x in every lane. Read through the pointer and written as *x − 0 (exact for every x, −0 and NaN
// included) so that GCC emits one vbroadcastsd from memory; a lane-by-lane fill of a register
// became two shuffles per broadcast.
template <class Vec>
[[gnu::always_inline]] inline void splat(Vec& v,
                                         const double* x) {  // out-parameter: no vector return ABI
  v = *x - Vec{};
}

template <class Vec, int V>
[[gnu::always_inline]] inline void add_column(Vec (&s)[V], const double* col, const double* x) {
  Vec xv;
  splat(xv, x);
  for (int v = 0; v < V; ++v) {
    Vec w;
    __builtin_memcpy(&w, col + lanes_of<Vec> * v, sizeof(Vec));
    s[v] += w * xv;
  }
}

// s_q += sum over columns j = q (mod 4) of W[:, j] x_j, for the n columns of one segment.
// Four partial sums give four independent add chains, so the adds overlap.
template <class Vec, int V>
[[gnu::always_inline]] inline void add_segment(Vec (&s)[4][V], const double* W, Index ld,
                                               const double* x, Index n) {
  Index j = 0;
  for (; j + 4 <= n; j += 4)
    for (int q = 0; q < 4; ++q) add_column<Vec, V>(s[q], W + (j + q) * ld, x + j + q);
  // The tail with constant indices only: a run-time index into s would force the partial sums
  // out of registers onto the stack.
  if (j < n) add_column<Vec, V>(s[0], W + j * ld, x + j);
  if (j + 1 < n) add_column<Vec, V>(s[1], W + (j + 1) * ld, x + j + 1);
  if (j + 2 < n) add_column<Vec, V>(s[2], W + (j + 2) * ld, x + j + 2);
}

// One block of V vectors of rows: W[:, :N] z (the z columns) plus W[:, N:] u, then the partial
// sums combined as (s0 + s1) + (s2 + s3). Every row's arithmetic is the same whatever the
// vector width and block size, so kernels with the same FMA use give the same bits.
template <class Vec, int V>
[[gnu::always_inline]] inline void row_block(const DenseRows& d, Index r0, const double* z,
                                             const double* u, double* out) {
  constexpr int L = lanes_of<Vec>;
  Vec s[4][V] = {};
  const double* W = d.W.data() + r0;
  add_segment<Vec, V>(s, W, d.ld, z, d.N);
  add_segment<Vec, V>(s, W + d.N * d.ld, d.ld, u, d.m);
  double tmp[V * L];
  for (int v = 0; v < V; ++v) {
    const Vec t = (s[0][v] + s[1][v]) + (s[2][v] + s[3][v]);
    __builtin_memcpy(tmp + L * v, &t, sizeof(Vec));
  }
  std::copy(tmp, tmp + std::min<Index>(d.rows - r0, V * L), out + r0);
}

// Blocks of 2 vectors, then one: four partial sums of two vectors are 8 registers, which leaves
// room for the loaded columns in AVX2's and SSE2's 16 (AVX-512 has 32).
template <class Vec>
[[gnu::always_inline]] inline void apply_all(const DenseRows& d, const double* z, const double* u,
                                             double* out) {
  constexpr Index L = lanes_of<Vec>;
  // Blocks stop at the last real row; a block may read the zero padding up to ld, never past it
  // (ld is a multiple of 8, so of L and 2L's remainder L).
  Index r0 = 0;
  while (r0 < d.rows) {
    if (r0 + 2 * L <= d.ld) {
      row_block<Vec, 2>(d, r0, z, u, out);
      r0 += 2 * L;
    } else {
      row_block<Vec, 1>(d, r0, z, u, out);
      r0 += L;
    }
  }
}

__attribute__((target("avx512f"))) void apply_avx512(const DenseRows& d, const double* z,
                                                     const double* u, double* out) {
  apply_all<v8d>(d, z, u, out);
}

__attribute__((target("avx2,fma"))) void apply_avx2(const DenseRows& d, const double* z,
                                                    const double* u, double* out) {
  apply_all<v4d>(d, z, u, out);
}

void apply_baseline(const DenseRows& d, const double* z, const double* u, double* out) {
  apply_all<v2d>(d, z, u, out);
}

using ApplyFn = void (*)(const DenseRows&, const double*, const double*, double*);

struct Kernel {
  const char* name;
  ApplyFn fn;
};

// One kernel per common::Isa. The vector ones are single functions with a target attribute
// rather than ISA units (common/isa_begin.hpp): they use no Eigen, the always_inline helpers
// above are compiled into each of them, and the standard-library templates they call keep the
// baseline target of their own definitions.
const Kernel& table_for(common::Isa isa) {
  static constexpr Kernel kBaseline{"baseline", apply_baseline};
  static constexpr Kernel kAvx2{"avx2", apply_avx2};
  static constexpr Kernel kAvx512{"avx512", apply_avx512};
  switch (isa) {
    case common::Isa::Avx512: return kAvx512;
    case common::Isa::Avx2: return kAvx2;
    case common::Isa::Baseline: break;
  }
  return kBaseline;
}

const Kernel& chosen() {
  static const Kernel& k = table_for(common::active_isa(common::KernelFamily::Rollout));
  return k;
}

}  // namespace

void DenseRows::apply(const double* z, const double* u, double* out) const {
  if (rows > 0) chosen().fn(*this, z, u, out);
}

DenseRows pack_dense_rows(const MatX& Ad, const MatX& Bd) {
  DenseRows d;
  d.rows = Ad.rows();
  d.N = Ad.cols();
  d.m = Bd.cols();
  d.ld = (d.rows + kLanes - 1) / kLanes * kLanes;
  d.W.assign(static_cast<size_t>(d.ld * (d.N + d.m)), 0.0);
  for (Index j = 0; j < d.N + d.m; ++j)
    for (Index r = 0; r < d.rows; ++r)
      d.W[static_cast<size_t>(j * d.ld + r)] = j < d.N ? Ad(r, j) : Bd(r, j - d.N);
  return d;
}

const char* dense_rows_isa() { return chosen().name; }

bool apply_dense_rows_on(const char* isa, const DenseRows& d, const double* z, const double* u,
                         double* out) {
  const common::Isa want = common::parse_isa(isa, "kernel name");
  if (!common::cpu_runs(want)) return false;
  if (d.rows > 0) table_for(want).fn(d, z, u, out);
  return true;
}

}  // namespace softkoop::koopman
