#pragma once
// Plain-pointer view of one Rod for the vectorised kernels (cpp/src/rod/rod_kernels_*.cpp), cached
// in the Rod (Rod::kernel_view) so that a step does not rebuild it for every kernel call.
//
// Layout as in rod.hpp: structure of arrays, component c of node i at p[c·(ne+1) + i], of element
// k at p[c·ne + k], of Voronoi point j at p[c·(ne−1) + j]; director entry Q_k(a, b) at
// Q[(3a + b)·ne + k]. So W consecutive items of one component are one contiguous load.
//
// `soa` is a scratch (Rod::soa_scratch, or one buffer a RodSystem shares among its rods):
// kSoaArrays arrays of `soa_stride` doubles each, stride >= n_elems + 8, so that 8-wide loads and
// stores at any element index < n_elems stay inside the buffer. Entries past n_elems are only
// ever read into lanes that are discarded (and masked out of every branch decision).
//
// Pure pointers and ints: the ISA units include this header and must not instantiate any
// Eigen/standard-library code (see rod_kernels_avx2.cpp).

namespace softkoop::rod::kernels {

/// Scratch arrays: Qᵀn/e (3), m/ε³ (3), (κ×m)D̂/ε³ (3), shear+lagrangian+unsteady torque (3),
/// the damped kick's ω factors c^e of rows 0/1 and of row 2 (2, KickDamping::shared01).
enum SoaArray { kSe = 0, kSv = 3, kSv3 = 6, kTp = 9, kDf = 12, kSoaArrays = 14 };
/// Extra elements of padding after n_elems in every scratch array.
constexpr int kSoaPad = 16;

/// An AnalyticalLinearDamper (theory/rod.md §4.2) folded into the kick: v ← v·f_i (f = v_node, or v_uniform
/// when v_node is null) and ω_ck ← ω_ck·c_ck^{e_k} (c, log c: 3 x ne rows), applied as the kick
/// stores v and ω. Valid only where the rod's rate constraints commute with this scaling.
struct KickDamping {
  const double* v_node = nullptr;
  double v_uniform = 1.0;
  const double* c = nullptr;
  const double* log_c = nullptr;
  /// Rows 0 and 1 of c and log c are bit-identical (a rod with I1 = I2): c^e is evaluated once
  /// for ω_1 and ω_2 (the same factor either way).
  bool shared01 = false;
};

struct RodKernelView {
  int ne = 0;
  // state
  double* x = nullptr;  ///< positions 3 x (ne+1)
  double* v = nullptr;  ///< velocities 3 x (ne+1)
  double* w = nullptr;  ///< ω (local) 3 x ne
  double* Q = nullptr;  ///< directors 9 x ne
  // constants
  const double* irl = nullptr;       ///< 1/l̂, ne
  const double* rl = nullptr;        ///< l̂, ne
  const double* irv = nullptr;       ///< 1/D̂, ne-1
  const double* rv = nullptr;        ///< D̂, ne-1
  const double* S = nullptr;         ///< diag S, 3 x ne
  const double* B = nullptr;         ///< diag B, 3 x (ne-1)
  const double* J = nullptr;         ///< diag J, 3 x ne
  const double* Jinv = nullptr;      ///< diag J⁻¹, 3 x ne
  const double* s0 = nullptr;        ///< σ⁰, 3 x ne
  const double* k0 = nullptr;        ///< κ⁰, 3 x (ne-1)
  const double* inv_mass = nullptr;  ///< 1/m, ne+1
  const double* mass = nullptr;      ///< m, ne+1
  // outputs / workspace
  double *len = nullptr, *dil = nullptr, *vdil = nullptr, *drate = nullptr;
  double *tan = nullptr, *qt = nullptr, *sig = nullptr, *kap = nullptr, *nst = nullptr,
         *mc = nullptr;
  double *F = nullptr, *T = nullptr;  ///< internal forces 3 x (ne+1), torques 3 x ne
  double *Fext = nullptr, *Text = nullptr, *acc = nullptr, *alpha = nullptr;
  double* soa = nullptr;
  int soa_stride = 0;
  /// Non-null: the element sweep also writes the radius √(V/l/π) here (workspace steps of a rod
  /// whose radius is read, Rod::update_radius), from V = vol (ne) and its fresh lengths.
  double* radius = nullptr;
  const double* vol = nullptr;
  /// false: the vector kernels skip the stores of the workspace arrays that nothing inside a
  /// step reads (tangents, Qt, σ, n, κ, m_c, ė, Voronoi dilatation, a, α) because a later force
  /// evaluation overwrites them before anyone can look (RodSystem::step's `workspace`). Lengths and
  /// dilatation are always stored (the kick, the damper and joints read them), F_int and τ_int
  /// unless stencils_deferred.
  bool workspace = true;
  /// true: F_ext is all zero and stays so (Rod::external_forces_idle); the kick neither reads
  /// nor re-zeroes it.
  bool fext_idle = false;
  /// Non-null: the rod's one force-writing interaction is GravityForces with this g (3 values,
  /// m/s²), folded into the kick (Rod::update_dynamics `gravity`): F_ext + m·g is formed per
  /// node as the kick reads F_ext, GravityForces::apply's operations; with fext_idle it is
  /// 0 + m·g and the F_ext array is neither read nor re-zeroed.
  const double* gravity = nullptr;
  /// true (Rod::compute_internal_forces_and_torques with defer_stencils): internal_forces left
  /// F_int = Δʰ[Qᵀn/e] and τ_int's Δʰ/𝒜ʰ stencils to the kick, which forms them from the
  /// scratch rows as it reads them (F and T are not written). Saves two sweeps and six stores
  /// per block; needs the scratch untouched between the two (one rod per scratch) and nothing
  /// reading F_int/τ_int in between (no workspace step, no legacy damping).
  bool stencils_deferred = false;
  /// Scalar reference Rodrigues update of one element (rod.cpp): Q(a, b) at q[(3a + b)·stride],
  /// ω component c at w[c·stride]; used for elements whose rotation angle is not small.
  void (*rotate_scalar)(double* q, int stride, double scale, const double* w) = nullptr;
};

}  // namespace softkoop::rod::kernels
