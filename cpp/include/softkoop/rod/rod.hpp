#pragma once
// One discrete Cosserat rod: constant model data, dynamic state and a preallocated workspace
// (docs/theory/rod.md §1–§4, PyElastica 1.0.0 `CosseratRod`).
//
// Units SI. Layouts (structure of arrays, PyElastica's own): vector fields are `Field3`, 3 x N
// row-major, i.e. component c of item k at data()[c·N + k] (numpy (3, N) C-order); directors are
// a `Field9`, row 3i + j holding Q_ij of every element (numpy (3, 3, N) C-order), where the rows
// d1, d2, d3 of Q_k are in lab components. The hot kernels then load W consecutive elements of a
// component with one instruction (no transposes). Positions, velocities, forces: nodes, lab
// frame. Directors, ω, torques: elements, ω and torques in
// the *local* frame. Curvature/couples: Voronoi points (interior nodes), local frame.
//
// Nothing in the per-step functions allocates: every temporary is a member of Rod.

#include <vector>

#include "softkoop/common/types.hpp"
#include "softkoop/rod/director.hpp"
#include "softkoop/detail/rod_kernel_view.hpp"
#include "softkoop/detail/rod_rotation_kernels.hpp"

namespace softkoop::rod {

/// 3 x N vector field, structure of arrays: data()[c·N + k] = component c of node/element k.
using Field3 = Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>;
/// 9 x N director field: data()[(3i + j)·N + k] = Q_k(i, j) (PyElastica's (3, 3, N) layout).
using Field9 = Eigen::Matrix<double, 9, Eigen::Dynamic, Eigen::RowMajor>;
/// One director block Q_k seen in place inside a Field9 (row stride 3N, column stride N).
using DirectorRef = Eigen::Map<Mat3R, 0, Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;
using DirectorCRef = Eigen::Map<const Mat3R, 0, Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;

/// Everything needed to build a rod from explicit arrays (the PyElastica front end compiles a
/// `CosseratRod` into this). Shapes: positions 3 x n_n, directors n_e blocks, radius/density
/// n_e, rest_sigma 3 x n_e, rest_kappa 3 x n_v; optional shear (n_e) / bend (n_v) matrices
/// replace the ones derived from the moduli (S and B, §2) when non-empty.
struct RodSpec {
  Mat3X positions;
  std::vector<Mat3R> directors;
  VecX radius;
  VecX density;
  double youngs_modulus = 0.0;      ///< E [Pa]
  double shear_modulus = 0.0;       ///< G [Pa]
  double alpha_c = 27.0 / 28.0;     ///< shear correction factor of S11, S22
  Mat3X rest_sigma;                 ///< empty: zero
  Mat3X rest_kappa;                 ///< empty: zero [1/m]
  std::vector<Mat3R> shear_matrix;  ///< empty: α_c G A, α_c G A, E A
  std::vector<Mat3R> bend_matrix;   ///< empty: Voronoi average of E I1, E I2, G I3
};

/// Build the positions and directors of a straight rod (§2) and validate them.
/// direction must be a unit vector, normal a unit vector ⟂ direction; n_elements >= 2.
RodSpec straight_rod_spec(int n_elements, const Vec3& start, const Vec3& direction,
                          const Vec3& normal, double base_length, const VecX& radius,
                          const VecX& density, double youngs_modulus, double shear_modulus,
                          double alpha_c);

/// Validate a RodSpec (shapes, positivity, orthonormal right-handed directors with d3 = t).
/// Throws InvalidArgument naming `rod_name` and the offending field.
void validate_spec(const RodSpec& spec, const std::string& rod_name);

/// The rod. Members are public so that forcings/joints/BCs can read and accumulate directly.
struct Rod {
  explicit Rod(const RodSpec& spec);

  int n_elems = 0;
  int n_nodes() const { return n_elems + 1; }
  int n_voronoi() const { return n_elems - 1; }

  // ---- model constants (§2) ----
  VecX rest_lengths, rest_voronoi_lengths, volume, mass, density;  // [m], [m], [m³], [kg]
  std::vector<Mat3R> mass_moi, inv_mass_moi;  // J = ρ l̂ diag(I1, I2, I3) [kg·m²]
  std::vector<Mat3R> shear_matrix;            // S [N], elements
  std::vector<Mat3R> bend_matrix;             // B [N·m²], Voronoi
  Field3 rest_sigma, rest_kappa;
  // Legacy per-length internal damping (§4.2): empty unless enabled. [kg/(m·s)] per element.
  VecX legacy_nu_force, legacy_nu_torque;

  VecX inv_rest_lengths, inv_rest_voronoi_lengths, inv_mass;  // reciprocals (hot path)
  Field3 S_diag, B_diag, J_diag, Jinv_diag;  // diagonals of S, B, J, J⁻¹ (hot path)
  bool diagonal_ = true;                     // all of S, B, J, J⁻¹ diagonal

  // ---- state ----
  Field3 position, velocity, omega;
  Field9 director;
  /// Q_k in place (assignable: `rod.director_at(k) = Q`).
  DirectorRef director_at(int k) {
    return DirectorRef(director.data() + k, 3, 3,
                       Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>(3 * n_elems, n_elems));
  }
  DirectorCRef director_at(int k) const {
    return DirectorCRef(director.data() + k, 3, 3,
                        Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>(3 * n_elems, n_elems));
  }

  // ---- workspace (recomputed every force evaluation) ----
  Field3 acceleration, alpha;
  VecX lengths, dilatation, voronoi_dilatation, dilatation_rate, radius;
  Field3 tangents, sigma, kappa, internal_stress, internal_couple;
  Field3 internal_forces, internal_torques, external_forces, external_torques;
  /// F_ext ≡ 0 for good: set by RodSystem::finalize when no interaction adds forces to this rod
  /// (Interaction::writes_forces) and external_forces was never handed out to Python; then the
  /// kick leaves F_ext out (F + 0 and the re-zeroing store add nothing but work). Cleared for
  /// good by expose_external_forces(), which every binding that returns a view of it calls.
  bool external_forces_idle = false;
  /// F_ext ≡ 0 apart from a GravityForces that RodSystem folds into the kick (Rod::update_dynamics
  /// `gravity`): with the fold running nothing writes F_ext, and the kick neither reads nor
  /// re-zeroes it. Set by RodSystem::finalize, cleared for good as external_forces_idle.
  bool external_forces_gravity_only = false;
  void expose_external_forces() {
    external_forces_exposed_ = true;
    external_forces_idle = false;
    external_forces_gravity_only = false;
  }
  bool external_forces_exposed() const { return external_forces_exposed_; }
  Field3 Qt;                                // Q·t (local tangent), elements
  Field3 scratch_e, scratch_v, scratch_v3;  // element / Voronoi temporaries
  // Scratch of the vectorised kernels (softkoop/detail/rod_kernel_view.hpp): kSoaArrays arrays of
  // soa_stride doubles, stride = n_elems + padding.
  std::vector<double> soa_scratch;
  int soa_stride = 0;

  /// §5 steps 1 and 7: x ← x + prefac·v, Q ← R(prefac·ω)·Q.
  void update_kinematics(double prefac);
  /// update_kinematics that also tells whether the state it leaves (new x, v, ω) is certainly
  /// finite: true only if the vector drift's running sum is finite; false means "unknown, run
  /// is_finite()" (scalar path, or a non-finite/overflowing sum).
  bool update_kinematics_checked(double prefac);
  /// The drift that ends a PositionVerlet step and the one that starts the next (same prefac,
  /// same ω), for RodSystem::steps: begin_drift_pair is update_kinematics_checked, except that
  /// the directors also get the second drift in the same pass (bit-identical to two passes:
  /// same rotation, same operations); finish_drift_pair, after the constraints' values, gives
  /// x its second drift. The scalar path runs the two drifts unfused.
  bool begin_drift_pair(double prefac);
  void finish_drift_pair(double prefac);
  /// §3–§4.1: geometry, strains, stresses, internal forces and torques (uses current v, ω).
  /// `shared_soa`: optional scratch used instead of soa_scratch by the vector kernels, at least
  /// soa_scratch.size() doubles (RodSystem passes one buffer for all its rods, so that the
  /// scratch of many small rods does not crowd the cache; its contents do not matter).
  /// `workspace` = false lets the vector kernels skip the diagnostic workspace arrays
  /// (RodKernelView::workspace); the scalar path always writes them.
  /// `defer_stencils`: the vector path may leave F_int and τ_int's stencils to the next
  /// update_dynamics (RodKernelView::stencils_deferred), which must then follow with the same
  /// scratch untouched; ignored by the scalar path and under legacy damping.
  void compute_internal_forces_and_torques(double* shared_soa = nullptr, bool workspace = true,
                                           bool defer_stencils = false);
  /// §5 step 5: a = (F_int + F_ext)/m, α = e·J⁻¹(τ_int + C_ext); v += dt a, ω += dt α.
  /// `consume_external`: zero F_ext and C_ext once read (what zero_external() would do at the
  /// end of a PositionVerlet step, fused into this sweep).
  /// `damp`: a damper folded into the kick (detail/rod_kernel_view.hpp KickDamping); only the vector
  /// kernels apply it. Returns true if it was applied (else the caller must run the damper).
  /// `workspace` = false: the vector kick does not store a and α (RodKernelView::workspace).
  /// `gravity` (3 values [m/s²], or null): GravityForces folded into the kick, for a rod whose
  /// F_ext is zero apart from it (RodSystem::finalize); the result is that of applying
  /// GravityForces (F_ext += m·g) right before this call, without the F_ext array in between.
  bool update_dynamics(double dt, bool consume_external = false,
                       const kernels::KickDamping* damp = nullptr, bool workspace = true,
                       const double* gravity = nullptr);
  /// Zero F_ext and C_ext (end of each step).
  void zero_external();
  /// Geometry + strains only (used at construction so σ, κ are valid before the first step).
  void compute_geometry_and_strains();
  /// radius r_k = sqrt(V_k/(π l_k)) from the current lengths (diagnostic only, §2). Once called,
  /// the vector kernels' workspace force evaluations write the radius with the lengths, and
  /// this call returns at once while the radius is that of the current lengths.
  void update_radius();
  /// True when every position and velocity entry is finite.
  bool is_finite() const;

  /// Energies (for tests): translational, rotational, bending, shear [J].
  double translational_energy() const;
  double rotational_energy() const;
  double bending_energy() const;
  double shear_energy() const;

  /// Raw-pointer view of this rod for the vector kernels (detail/rod_kernel_view.hpp), built on
  /// first use and cached; a copied or moved rod starts without one. (No array of a Rod is
  /// reallocated after construction, so the cached pointers stay valid.)
  kernels::RodKernelView& kernel_view() {
    if (view_cache_.v.x != position.data()) rebuild_kernel_view();
    return view_cache_.v;
  }

 private:
  bool radius_in_sweep_ = false;  // update_radius was called: the sweep writes the radius too
  bool radius_current_ = false;   // radius matches the current lengths
  void compute_radius();
  void rebuild_kernel_view();
  struct ViewCache {  // not carried over by copies/moves: the copy's arrays live elsewhere
    kernels::RodKernelView v;
    ViewCache() = default;
    ViewCache(const ViewCache&) {}
    ViewCache& operator=(const ViewCache&) {
      v = kernels::RodKernelView{};
      return *this;
    }
  };
  ViewCache view_cache_;
  bool external_forces_exposed_ = false;
};

}  // namespace softkoop::rod
