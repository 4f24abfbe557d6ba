#pragma once
// Plain-pointer view of one Rod for the ISA-specific kernel units (rod_kernels_*.cpp).
//
// Why a view: those units are compiled with `#pragma GCC target("avx2")` etc. and must not
// instantiate any inline/template code (Eigen, the standard library) that the linker could
// merge with the portable instantiations used elsewhere; so they see raw arrays only, laid
// out as in rod.hpp: structure of arrays, component c of node i at p[c·(ne+1) + i], of element
// k at p[c·ne + k], of Voronoi point j at p[c·(ne−1) + j]; director entry Q_k(a, b) at
// Q[(3a + b)·ne + k]. So W consecutive items of one component are one contiguous load.
//
// `soa` is a scratch (Rod::soa_scratch, or one buffer a RodSystem shares among its rods):
// kSoaArrays arrays of `soa_stride` doubles each, stride >= n_elems + 8, so that 8-wide loads and
// stores at any element index < n_elems stay inside the buffer. Entries past n_elems are only
// ever read into lanes that are discarded (and masked out of every branch decision).

namespace softkoop::rod::kernels {

/// Scratch arrays: Qᵀn/e (3), m/ε³ (3), (κ×m)D̂/ε³ (3), shear+lagrangian+unsteady torque (3).
enum SoaArray { kSe = 0, kSv = 3, kSv3 = 6, kTp = 9, kSoaArrays = 12 };
/// Extra elements of padding after n_elems in every scratch array.
constexpr int kSoaPad = 16;

struct RodKernelView {
  int ne = 0;
  // state
  double* x = nullptr;  ///< positions 3 x (ne+1)
  double* v = nullptr;  ///< velocities 3 x (ne+1)
  double* w = nullptr;  ///< ω (local) 3 x ne
  double* Q = nullptr;  ///< directors 9 x ne
  // constants
  const double* irl = nullptr;  ///< 1/l̂, ne
  const double* rl = nullptr;   ///< l̂, ne
  const double* irv = nullptr;  ///< 1/D̂, ne-1
  const double* rv = nullptr;   ///< D̂, ne-1
  const double* S = nullptr;    ///< diag S, 3 x ne
  const double* B = nullptr;    ///< diag B, 3 x (ne-1)
  const double* J = nullptr;    ///< diag J, 3 x ne
  const double* Jinv = nullptr; ///< diag J⁻¹, 3 x ne
  const double* s0 = nullptr;   ///< σ⁰, 3 x ne
  const double* k0 = nullptr;   ///< κ⁰, 3 x (ne-1)
  const double* inv_mass = nullptr;  ///< 1/m, ne+1
  // outputs / workspace
  double *len = nullptr, *dil = nullptr, *vdil = nullptr, *drate = nullptr;
  double *tan = nullptr, *qt = nullptr, *sig = nullptr, *kap = nullptr, *nst = nullptr, *mc = nullptr;
  double *F = nullptr, *T = nullptr;  ///< internal forces 3 x (ne+1), torques 3 x ne
  double *Fext = nullptr, *Text = nullptr, *acc = nullptr, *alpha = nullptr;
  double* soa = nullptr;
  int soa_stride = 0;
  /// Scalar reference Rodrigues update of one element (rod.cpp): Q(a, b) at q[(3a + b)·stride],
  /// ω component c at w[c·stride]; used for elements whose rotation angle is not small.
  void (*rotate_scalar)(double* q, int stride, double scale, const double* w) = nullptr;
};

/// One ISA's kernels (all null for the scalar reference path).
struct KernelTable {
  const char* name;
  /// §3–§4 for diagonal S, B, J: geometry, strains, stresses, internal forces and torques.
  void (*internal_forces)(const RodKernelView& r);
  /// §5: x ← x + prefac·v, Q ← R(prefac·ω)·Q.
  void (*kinematics)(const RodKernelView& r, double prefac);
  /// §5 step 6 for diagonal J: a, α stored; v += dt·a, ω += dt·α.
  void (*dynamics)(const RodKernelView& r, double dt);
  /// Damper (§4.3): ω_ck ← ω_ck·c_ck^{e_k}, c given with log c; 3 x ne arrays (rows of ne).
  void (*dampen_omega)(double* w, const double* c, const double* log_c, const double* e, int ne);
};

const KernelTable* avx2_table();
const KernelTable* avx512_table();
/// Table of the ISA currently selected for a rod of n_elems elements (nullptr: scalar path).
const KernelTable* active_table(int n_elems);

}  // namespace softkoop::rod::kernels
