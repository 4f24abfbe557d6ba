#pragma once
// Kernel table of the ISA-specific units (rod_kernels_*.cpp), which see a rod only through the
// plain-pointer RodKernelView (softkoop/detail/rod_kernel_view.hpp).
//
// Why a view: those units are compiled in an ISA region (common/isa_begin.hpp) and must not
// instantiate any inline/template code (Eigen, the standard library) that the linker could
// merge with the portable instantiations used elsewhere; so they see raw arrays only.

#include "softkoop/detail/rod_kernel_view.hpp"

namespace softkoop::common {
enum class Isa;  // softkoop/common/isa.hpp (not included: ISA units include this header)
}  // namespace softkoop::common

namespace softkoop::rod::kernels {

/// One ISA's kernels (all null for the scalar reference path).
struct KernelTable {
  const char* name;
  /// theory/rod.md §3–§4.1 for diagonal S, B, J: geometry, strains, stresses, internal forces and torques.
  void (*internal_forces)(const RodKernelView& r);
  /// §5: x ← x + prefac·v, Q ← R(prefac·ω)·Q.
  void (*kinematics)(const RodKernelView& r, double prefac);
  /// kinematics, returning whether the sum of the new x, of v and of ω is finite (no NaN/inf;
  /// false may also mean an overflowing sum: then the exact test decides).
  bool (*kinematics_checked)(const RodKernelView& r, double prefac);
  /// kinematics_checked for x, and Q ← R(prefac·ω)²·Q: the directors get this drift and the
  /// next one (same ω, same R) in one pass, bit-identical to two (Rod::begin_drift_pair).
  bool (*drift_pair_begin)(const RodKernelView& r, double prefac);
  /// x ← x + prefac·v only (Rod::finish_drift_pair).
  void (*drift_positions)(const RodKernelView& r, double prefac);
  /// §5 step 5 for diagonal J: a, α stored; v += dt·a, ω += dt·α. With `consume_external`
  /// the external forces/torques are zeroed once read (PositionVerlet's end-of-step zeroing).
  /// `damp` (may be null): a damper folded into the kick (KickDamping).
  void (*dynamics)(const RodKernelView& r, double dt, bool consume_external,
                   const KickDamping* damp);
  /// Damper (§4.2): ω_ck ← ω_ck·c_ck^{e_k}, c given with log c; 3 x ne arrays (rows of ne).
  void (*dampen_omega)(double* w, const double* c, const double* log_c, const double* e, int ne);
  /// True if the sum of all positions, velocities and ω is finite (Rod::is_finite's fast test).
  bool (*state_sum_finite)(const RodKernelView& r);
  /// Damper (§4.2): v ← v·f per node (f: n_nodes factors) or v ← v·uniform (f = nullptr).
  void (*scale_velocity)(const RodKernelView& r, const double* f, double uniform);

  // The element-range parts of internal_forces, the drifts and dynamics, for one rod's step
  // split over threads (element_split.cpp): each restricted to the elements [b, e) and their nodes
  // (node ne with e = ne), ranges of at least 8 elements; the same values as the whole pass.
  /// phase 0: lengths; 1: element and Voronoi sweeps (after phase 0 of the neighbours);
  /// 2: the stencils of F_int, τ_int (after phase 1 of the neighbours; not when deferred).
  void (*forces_part)(const RodKernelView& r, int phase, int b, int e);
  /// times = 0: drift_positions, 1: kinematics (`sum`: kinematics_checked), 2: drift_pair_begin.
  bool (*kinematics_part)(const RodKernelView& r, double prefac, int times, bool sum, int b,
                          int e);
  /// dynamics (reads the scratch of the neighbours when the stencils are deferred).
  void (*dynamics_part)(const RodKernelView& r, double dt, bool consume_external,
                        const KickDamping* damp, int b, int e);
};

/// The builds of the ISA units (nullptr if this compiler did not produce one).
const KernelTable* avx2_table();
const KernelTable* avx512_table();
/// The widest build at or below `isa` (nullptr: the scalar reference path).
const KernelTable* table_for(common::Isa isa);
/// Table of the policy currently selected for a rod of n_elems elements (nullptr: scalar path).
const KernelTable* active_table(int n_elems);

}  // namespace softkoop::rod::kernels
