#include "softkoop/koopman/dense_rows.hpp"

#include <algorithm>
#include <string>

namespace softkoop::koopman {

namespace {

constexpr Index kLanes = 8;  // doubles per vector; rows are padded to a multiple of it
using v8d = double __attribute__((vector_size(64)));

// always_inline throughout: these helpers are compiled inside each ISA wrapper below, with that
// wrapper's target, instead of once for the baseline ISA.
template <int V>
[[gnu::always_inline]] inline void add_column(v8d (&s)[V], const double* col, double x) {
  for (int v = 0; v < V; ++v) {
    v8d w;
    __builtin_memcpy(&w, col + kLanes * v, sizeof(v8d));
    s[v] += w * x;
  }
}

// s_q += sum over columns j = q (mod 4) of W[:, j] x_j, for the n columns of one segment.
// Four partial sums give four independent add chains, so the adds overlap.
template <int V>
[[gnu::always_inline]] inline void add_segment(v8d (&s)[4][V], const double* W, Index ld,
                                               const double* x, Index n) {
  Index j = 0;
  for (; j + 4 <= n; j += 4)
    for (int q = 0; q < 4; ++q) add_column<V>(s[q], W + (j + q) * ld, x[j + q]);
  // The tail with constant indices only: a run-time index into s would force the partial sums
  // out of registers onto the stack.
  if (j < n) add_column<V>(s[0], W + j * ld, x[j]);
  if (j + 1 < n) add_column<V>(s[1], W + (j + 1) * ld, x[j + 1]);
  if (j + 2 < n) add_column<V>(s[2], W + (j + 2) * ld, x[j + 2]);
}

// One block of V * 8 rows: W[:, :N] z (the z columns) plus W[:, N:] u, then the partial sums
// combined as (s0 + s1) + (s2 + s3).
template <int V>
[[gnu::always_inline]] inline void row_block(const DenseRows& d, Index r0, const double* z,
                                              const double* u, double* out) {
  v8d s[4][V] = {};
  const double* W = d.W.data() + r0;
  add_segment<V>(s, W, d.ld, z, d.N);
  add_segment<V>(s, W + d.N * d.ld, d.ld, u, d.m);
  double tmp[V * kLanes];
  for (int v = 0; v < V; ++v) {
    const v8d t = (s[0][v] + s[1][v]) + (s[2][v] + s[3][v]);
    __builtin_memcpy(tmp + kLanes * v, &t, sizeof(v8d));
  }
  std::copy(tmp, tmp + std::min<Index>(d.rows - r0, V * kLanes), out + r0);
}

[[gnu::always_inline]] inline void apply_all(const DenseRows& d, const double* z, const double* u,
                                             double* out) {
  Index r0 = 0;
  for (; r0 + 2 * kLanes <= d.ld; r0 += 2 * kLanes) row_block<2>(d, r0, z, u, out);
  if (r0 < d.ld) row_block<1>(d, r0, z, u, out);
}

__attribute__((target("avx512f"))) void apply_avx512(const DenseRows& d, const double* z,
                                                      const double* u, double* out) {
  apply_all(d, z, u, out);
}

__attribute__((target("avx2,fma"))) void apply_avx2(const DenseRows& d, const double* z,
                                                 const double* u, double* out) {
  apply_all(d, z, u, out);
}

void apply_baseline(const DenseRows& d, const double* z, const double* u, double* out) {
  apply_all(d, z, u, out);
}

using ApplyFn = void (*)(const DenseRows&, const double*, const double*, double*);

struct Kernel {
  const char* name;
  ApplyFn fn;
  bool (*runs_here)();
};

// Best first; the first one this CPU runs is the one DenseRows::apply uses.
constexpr Kernel kKernels[] = {
    {"avx512", apply_avx512, [] { return bool(__builtin_cpu_supports("avx512f")); }},
    {"avx2", apply_avx2,
     [] { return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"); }},
    {"baseline", apply_baseline, [] { return true; }},
};

const Kernel& chosen() {
  static const Kernel& k = [] () -> const Kernel& {
    __builtin_cpu_init();
    for (const Kernel& c : kKernels)
      if (c.runs_here()) return c;
    return kKernels[2];
  }();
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
  __builtin_cpu_init();
  for (const Kernel& c : kKernels)
    if (std::string(isa) == c.name) {
      if (!c.runs_here()) return false;
      if (d.rows > 0) c.fn(d, z, u, out);
      return true;
    }
  return false;
}

}  // namespace softkoop::koopman
