#pragma once
// The raw arrays of a rod-plane contact evaluation and the table of the AVX2 unit's passes
// (contact_plane.cpp, contact_plane_avx2.cpp). Declarations only: the AVX2 unit includes this
// before its ISA region.

namespace softkoop::rod {

/// Raw views of the arrays the contact reads and writes. Rod fields and the contact's work
/// arrays are structure of arrays (component c of element k at c·ne + k, of node k at
/// c·(ne + 1) + k), the directors Q_k(i, j) at (3i + j)·ne + k.
struct PlaneContactArrays {
  int ne;
  const double *nh, *origin;  // plane normal and origin (3)
  double k, nu, surface_tol;
  double tol, slip_far, kf, kb, ks, sf, sb, ss;  // slip_far: slip_far_bound(tol)
  const double *position, *velocity, *mass, *F_int;
  double* F_ext;
  const double *tangents, *omega, *Q, *radius, *T_int;
  double *f_elem, *v_elem, *N;
  double* T_ext;
  char* contact;
  double *axial, *rolling, *slip_axial, *slip_rolling;
  // Element forces of the passes: normal response; axial friction (kinetic, then static);
  // rolling friction (kinetic, then static).
  double *f_normal, *f_stage, *f_rolling;
};

/// The per-element passes over all elements, four at a time (AVX2 unit; null when this
/// compiler cannot build it). Same results as the baseline passes, bit for bit. With friction
/// the passes run fused: the normal response and the kinetic friction (which reads no force),
/// then the two static frictions (which read the same element totals).
struct PlaneContactPasses {
  void (*element_total_forces)(const PlaneContactArrays&);
  void (*elements_to_nodes)(const PlaneContactArrays&, const double* f);
  void (*normal_response)(const PlaneContactArrays&);
  void (*normal_and_kinetic_friction)(const PlaneContactArrays&);
  void (*static_friction)(const PlaneContactArrays&);
};
const PlaneContactPasses* plane_contact_avx2();

}  // namespace softkoop::rod
