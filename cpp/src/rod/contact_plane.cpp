// Rod–plane contact (Gazzola et al. 2018, eq. 4.8). Every sum, product and branch follows the
// order of elastica/_contact_functions.py and elastica/contact_utils.py (1.0.0) so that the
// trajectories match PyElastica to rounding: the contact switches on thresholds, and a
// different rounding can flip an element's contact state and move the rod visibly.
#include "softkoop/rod/contact_plane.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "contact_plane_kernels.hpp"
#include "softkoop/common/checks.hpp"
#include "softkoop/rod/isa.hpp"

namespace softkoop::rod {
namespace {

/// The AVX2 passes when the rod kernels run wider than the baseline for a rod of n elements
/// (rod_kernel_isa: the same ISA policy and cap) and this build has them.
const PlaneContactPasses* wide_passes(int n) {
  return rod_kernel_isa(n) == common::Isa::Baseline ? nullptr : plane_contact_avx2();
}

}  // namespace

RodPlaneContact::RodPlaneContact(int rod, int n_elems, const Plane& plane, double k, double nu)
    : rod_(rod), plane_(plane), k_(k), nu_(nu) {
  require(n_elems >= 1, "n_elems: must be >= 1");
  require(std::isfinite(k) && k >= 0.0, "k: the contact stiffness must be finite and >= 0");
  require(std::isfinite(nu) && nu >= 0.0, "nu: the contact damping must be finite and >= 0");
  require(plane.origin.allFinite(), "plane_origin: must be finite");
  require(plane.normal.allFinite() && std::fabs(plane.normal.norm() - 1.0) <= 1e-8,
          "plane_normal: must be a unit vector");
  response_mag_.resize(n_elems);
  contact_.assign(static_cast<size_t>(n_elems), 0);
  v_elem_.resize(3, n_elems);
  f_elem_.resize(3, n_elems);
  f_normal_.resize(3, n_elems);
  f_stage_.resize(3, n_elems);
}

RodPlaneContact::RodPlaneContact(int rod, int n_elems, const Plane& plane, double k, double nu,
                                 const AnisotropicFriction& friction)
    : RodPlaneContact(rod, n_elems, plane, k, nu) {
  require(std::isfinite(friction.slip_velocity_tol) && friction.slip_velocity_tol > 0.0,
          "slip_velocity_tol: must be finite and > 0");
  require(friction.static_mu.allFinite() && (friction.static_mu.array() >= 0.0).all(),
          "static_mu_array: the coefficients must be finite and >= 0");
  require(friction.kinetic_mu.allFinite() && (friction.kinetic_mu.array() >= 0.0).all(),
          "kinetic_mu_array: the coefficients must be finite and >= 0");
  has_friction_ = true;
  mu_ = friction;
  axial_.resize(3, n_elems);
  rolling_.resize(3, n_elems);
  f_rolling_.resize(3, n_elems);
  slip_axial_.resize(n_elems);
  slip_rolling_.resize(n_elems);
}

void RodPlaneContact::apply(std::vector<Rod>& rods, double) {
  Rod& r = rods[rod_];
  if (r.n_elems != response_mag_.size())  // the work arrays were sized for another rod
    throw InvalidArgument(name() + ": built for " + std::to_string(response_mag_.size()) +
                          " elements, rod " + std::to_string(rod_) + " has " +
                          std::to_string(r.n_elems));
  r.update_radius();  // PyElastica's radius of this stage
  const int n = r.n_elems;
  const PlaneContactArrays a = arrays(r);
  const PlaneContactPasses* wide = wide_passes(n);
  const auto totals = wide ? wide->element_total_forces : element_total_forces;
  const auto to_nodes = wide ? wide->elements_to_nodes : elements_to_nodes;
  totals(a);
  if (!has_friction_) {
    if (wide)
      wide->normal_response(a);
    else
      for_elements(n, [&](auto t, int k) { normal_response<decltype(t)>(a, k); });
    to_nodes(a, a.f_normal);
    return;
  }
  // The normal response, then the kinetic friction, axial then rolling (each added to F_ext
  // before the next is formed), and the rolling friction's torque.
  if (wide)
    wide->normal_and_kinetic_friction(a);
  else
    for_elements(n, [&](auto t, int k) { normal_and_kinetic_friction<decltype(t)>(a, k); });
  to_nodes(a, a.f_normal);
  to_nodes(a, a.f_stage);
  to_nodes(a, a.f_rolling);
  // Static friction: the element totals now include the kinetic friction. The rolling static
  // friction uses the totals formed before the axial static friction.
  totals(a);
  if (wide)
    wide->static_friction(a);
  else
    for_elements(n, [&](auto t, int k) { static_friction<decltype(t)>(a, k); });
  to_nodes(a, a.f_stage);
  to_nodes(a, a.f_rolling);
}

PlaneContactArrays RodPlaneContact::arrays(Rod& r) {
  PlaneContactArrays a{};
  a.ne = r.n_elems;
  a.nh = plane_.normal.data();
  a.origin = plane_.origin.data();
  a.k = k_, a.nu = nu_, a.surface_tol = kSurfaceTol;
  a.tol = mu_.slip_velocity_tol;
  a.slip_far = slip_far_bound(a.tol);
  a.kf = mu_.kinetic_mu[0], a.kb = mu_.kinetic_mu[1], a.ks = mu_.kinetic_mu[2];
  a.sf = mu_.static_mu[0], a.sb = mu_.static_mu[1], a.ss = mu_.static_mu[2];
  a.position = r.position.data();
  a.velocity = r.velocity.data();
  a.mass = r.mass.data();
  a.F_int = r.internal_forces.data();
  a.F_ext = r.external_forces.data();
  a.tangents = r.tangents.data();
  a.omega = r.omega.data();
  a.Q = r.director.data();
  a.radius = r.radius.data();
  a.T_int = r.internal_torques.data();
  a.T_ext = r.external_torques.data();
  a.v_elem = v_elem_.data();
  a.f_elem = f_elem_.data();
  a.N = response_mag_.data();
  a.contact = contact_.data();
  a.axial = axial_.data();
  a.rolling = rolling_.data();
  a.slip_axial = slip_axial_.data();
  a.slip_rolling = slip_rolling_.data();
  a.f_normal = f_normal_.data();
  a.f_stage = f_stage_.data();
  a.f_rolling = f_rolling_.data();
  return a;
}

}  // namespace softkoop::rod
