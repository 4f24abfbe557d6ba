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
  const double *position, *velocity, *mass;
  const double *tangents, *omega, *Q, *radius, *T_int, *f_elem;
  double *v_elem, *N;
  double* T_ext;
  char* contact;
  double *axial, *rolling, *slip_axial, *slip_rolling, *f_stage, *f_rolling;
};

/// The four per-element passes over all elements, four at a time (AVX2 unit; null when this
/// compiler cannot build it). Same results as the baseline passes, bit for bit.
struct PlaneContactPasses {
  void (*normal_response)(const PlaneContactArrays&);
  void (*kinetic_friction)(const PlaneContactArrays&);
  void (*static_axial_friction)(const PlaneContactArrays&);
  void (*static_rolling_friction)(const PlaneContactArrays&);
};
const PlaneContactPasses* plane_contact_avx2();

}  // namespace softkoop::rod
