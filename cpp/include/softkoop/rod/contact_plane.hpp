#pragma once
// Rod–plane contact (Gazzola et al., R. Soc. open sci. 2018, eq. 4.8), with the semantics and
// floating-point order of PyElastica 1.0.0's `RodPlaneContact` and
// `RodPlaneContactWithAnisotropicFriction` (elastica/_contact_functions.py).
//
// Per element k, with element centre x̄_k, radius r_k = sqrt(V_k / l_k / π) (the rod's radius
// array, brought up to date as PyElastica does in every force evaluation) and the plane
// (origin o, unit normal n̂):
//   * response: minus the normal part of the element's total (internal + external) force when
//     that pushes into the plane, plus a spring −k·min(n̂·(x̄_k − o) − r_k, 0)·n̂ and a damper
//     −ν·(n̂·v̄_k)·n̂ (v̄_k the mass-weighted element velocity); zero when
//     n̂·(x̄_k − o) − r_k > 1e-4 m (no contact). Added half to each node of the element.
//   * anisotropic friction (optional): kinetic and static Coulomb friction along the in-plane
//     axial direction (forward/backward coefficients) and the rolling direction (sideways),
//     with a smooth slip function of the slip velocity; the rolling friction also adds the
//     torque of the force at the contact point −r_k·n̂.
// The contact reads the rods' internal forces, internal torques and tangents, so it requests
// the full workspace at every stage (Interaction::reads_workspace).

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

/// A static infinite plane: origin [m] and unit normal (the side the rod stays on).
struct Plane {
  Vec3 origin;
  Vec3 normal;
};

/// Coulomb friction coefficients of a rod on a plane, PyElastica's order
/// [forward, backward, sideways] for both arrays; slip_velocity_tol [m/s] > 0.
struct AnisotropicFriction {
  double slip_velocity_tol = 0.0;
  Vec3 static_mu = Vec3::Zero();
  Vec3 kinetic_mu = Vec3::Zero();
};

/// Rod–plane contact on one rod; with `friction`, RodPlaneContactWithAnisotropicFriction.
/// k [N/m] >= 0 contact stiffness, nu [N·s/m] >= 0 contact damping.
struct PlaneContactArrays;  // cpp/src/rod/contact_plane_arrays.hpp

class RodPlaneContact final : public Interaction {
 public:
  RodPlaneContact(int rod, int n_elems, const Plane& plane, double k, double nu);
  RodPlaneContact(int rod, int n_elems, const Plane& plane, double k, double nu,
                  const AnisotropicFriction& friction);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<RodPlaneContact>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override {
    return has_friction_ ? "RodPlaneContactWithAnisotropicFriction" : "RodPlaneContact";
  }
  bool reads_workspace() const override { return true; }

  /// PyElastica's fixed contact tolerance: elements farther than this from the plane [m].
  static constexpr double kSurfaceTol = 1.0e-4;

 private:
  /// Raw views of r's fields and the work arrays for the per-element kernels.
  PlaneContactArrays arrays(Rod& r);

  int rod_;
  Plane plane_;
  double k_, nu_;
  bool has_friction_ = false;
  AnisotropicFriction mu_;
  // Per-element work arrays (sized at construction; apply() does not allocate), in the rod's
  // layout (one contiguous row per component) so the passes load and store whole lanes.
  VecX response_mag_;
  std::vector<char> contact_;
  Field3 v_elem_, f_elem_, axial_, rolling_, f_normal_, f_stage_, f_rolling_;
  VecX slip_axial_, slip_rolling_;
};

}  // namespace softkoop::rod
