// Discrete Cosserat rod (docs/theory/rod.md): construction (§2), kinematics/strains (§3),
// internal forces (§4).
// Operation order follows PyElastica 1.0.0 (rod/factory_function.py, rod/cosserat_rod.py), with
// fused multiply-adds (series::fmadd) at the places the vector kernels fuse them.
#include "softkoop/rod/rod.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "element_split_parts.hpp"
#include "rod_kernel_table.hpp"
#include "softkoop/common/checks.hpp"
#include "softkoop/detail/rod_series.hpp"

// Products are fused only where written (series::fmadd, as the vector kernels): see
// SOFTKOOP_SCALAR_FMA_CLONES.
#pragma GCC optimize("fp-contract=off")

namespace softkoop::rod {

using series::fmadd;

namespace {

constexpr double kPi = 3.14159265358979323846;

static_assert(sizeof(Mat3R) == 9 * sizeof(double), "director blocks must be 9 contiguous doubles");

// Scalar Rodrigues update of element k in the structure-of-arrays layout: q = &Q(0,0) of the
// element, entries `stride` apart (detail/rod_kernel_view.hpp); the same operations as the
// contiguous rotate_in_place.
SOFTKOOP_SCALAR_FMA_CLONES void rotate_block_scalar(double* q, int stride, double scale,
                                                    const double* w) {
  double b[9];
  for (int j = 0; j < 9; ++j) b[j] = q[j * stride];
  const double wk[3] = {w[0], w[stride], w[2 * stride]};
  rotate_in_place(b, scale, wk);
  for (int j = 0; j < 9; ++j) q[j * stride] = b[j];
}

// rotate_block_scalar over all elements (the scalar path's drift of the directors).
SOFTKOOP_SCALAR_FMA_CLONES void rotate_all_scalar(double* Q, int ne, double scale,
                                                  const double* w) {
  for (int k = 0; k < ne; ++k) rotate_block_scalar(Q + k, ne, scale, w + k);
}

std::string fmt_vec(const Vec3& v) {
  std::ostringstream os;
  os << "[" << v[0] << ", " << v[1] << ", " << v[2] << "]";
  return os.str();
}

}  // namespace

RodSpec straight_rod_spec(int n_elements, const Vec3& start, const Vec3& direction,
                          const Vec3& normal, double base_length, const VecX& radius,
                          const VecX& density, double youngs_modulus, double shear_modulus,
                          double alpha_c) {
  require(n_elements >= 2,
          "n_elements: a rod needs at least 2 elements, got " + std::to_string(n_elements));
  require(start.allFinite(), "start: must be finite, got " + fmt_vec(start));
  require(direction.allFinite() && std::abs(direction.norm() - 1.0) < 1e-8,
          "direction: must be a unit vector (PyElastica does not normalise it), got " +
              fmt_vec(direction) + "; pass direction / np.linalg.norm(direction)");
  require(normal.allFinite() && normal.norm() > 1e-12,
          "normal: must be a non-zero finite vector, got " + fmt_vec(normal));
  require(std::isfinite(base_length) && base_length > 0,
          "base_length: must be finite and > 0, got " + std::to_string(base_length));
  const Vec3 nrm = normal / normal.norm();
  require(std::abs(nrm.dot(direction)) < 1e-8,
          "normal: must be perpendicular to direction (normal·direction = " +
              std::to_string(nrm.dot(direction)) + "); project it out first");
  RodSpec s;
  const int nn = n_elements + 1;
  s.positions.resize(3, nn);
  const Vec3 end = start + direction * base_length;
  for (int c = 0; c < 3; ++c) {  // numpy.linspace: i*step + start, last point exactly `end`
    const double step = (end[c] - start[c]) / n_elements;
    for (int i = 0; i < nn; ++i) s.positions(c, i) = i * step + start[c];
    s.positions(c, nn - 1) = end[c];
  }
  s.directors.resize(n_elements);
  for (int k = 0; k < n_elements; ++k) {
    Vec3 d = s.positions.col(k + 1) - s.positions.col(k);
    const double l = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    const Vec3 t = d / l;
    const Vec3 d2 = cross(t, nrm);
    s.directors[k].row(0) = nrm.transpose();
    s.directors[k].row(1) = d2.transpose();
    s.directors[k].row(2) = t.transpose();
  }
  s.radius = radius.size() == 1 ? VecX::Constant(n_elements, radius[0]) : radius;
  s.density = density.size() == 1 ? VecX::Constant(n_elements, density[0]) : density;
  s.youngs_modulus = youngs_modulus;
  s.shear_modulus = shear_modulus;
  s.alpha_c = alpha_c;
  return s;
}

void validate_spec(const RodSpec& s, const std::string& rod) {
  const Index ne = static_cast<Index>(s.directors.size());
  require(ne >= 2,
          rod + ": a rod needs at least 2 elements (n_elements >= 2), got " + std::to_string(ne));
  require_shape(s.positions, 3, ne + 1, rod + ".positions (3 x n_nodes)");
  require_finite(s.positions, rod + ".positions");
  require(s.radius.size() == ne, rod + ".radius: expected " + std::to_string(ne) + " values");
  require(s.density.size() == ne, rod + ".density: expected " + std::to_string(ne) + " values");
  for (Index k = 0; k < ne; ++k) {
    require(std::isfinite(s.radius[k]) && s.radius[k] > 0,
            rod + ".radius: must be > 0 and finite (element " + std::to_string(k) + ")");
    require(std::isfinite(s.density[k]) && s.density[k] > 0,
            rod + ".density: must be > 0 and finite (element " + std::to_string(k) + ")");
  }
  if (s.shear_matrix.empty() || s.bend_matrix.empty()) {
    require(std::isfinite(s.youngs_modulus) && s.youngs_modulus > 0,
            rod + ".youngs_modulus: must be > 0, got " + std::to_string(s.youngs_modulus));
    require(std::isfinite(s.shear_modulus) && s.shear_modulus > 0,
            rod + ".shear_modulus: must be > 0, got " + std::to_string(s.shear_modulus));
    require(std::isfinite(s.alpha_c) && s.alpha_c > 0,
            rod + ".alpha_c: must be > 0, got " + std::to_string(s.alpha_c));
  }
  if (!s.shear_matrix.empty())
    require(static_cast<Index>(s.shear_matrix.size()) == ne,
            rod + ".shear_matrix: expected n_elements matrices");
  if (!s.bend_matrix.empty())
    require(static_cast<Index>(s.bend_matrix.size()) == ne - 1,
            rod + ".bend_matrix: expected n_elements - 1 matrices");
  if (s.rest_sigma.size()) require_shape(s.rest_sigma, 3, ne, rod + ".rest_sigma (3 x n_elements)");
  if (s.rest_kappa.size())
    require_shape(s.rest_kappa, 3, ne - 1, rod + ".rest_kappa (3 x n_voronoi)");
  for (Index k = 0; k < ne; ++k) {
    const Mat3R& Q = s.directors[k];
    require(Q.allFinite(), rod + ".directors: element " + std::to_string(k) + " is not finite");
    const double orth = (Q * Q.transpose() - Mat3R::Identity()).cwiseAbs().maxCoeff();
    require(orth < 1e-8 && Q.determinant() > 0,
            rod + ".directors: element " + std::to_string(k) +
                " is not a right-handed orthonormal frame (rows d1, d2, d3 with d3 x d1 = d2)");
    Vec3 d = s.positions.col(k + 1) - s.positions.col(k);
    const double l = d.norm();
    require(l > 0, rod + ".positions: nodes " + std::to_string(k) + " and " +
                       std::to_string(k + 1) + " coincide (zero-length element)");
    require(
        (Q.row(2).transpose() - d / l).cwiseAbs().maxCoeff() < 1e-6,
        rod + ".directors: d3 of element " + std::to_string(k) + " must equal the element tangent");
  }
}

Rod::Rod(const RodSpec& s) {
  n_elems = static_cast<int>(s.directors.size());
  const int ne = n_elems, nn = ne + 1, nv = ne - 1;
  position = s.positions;
  director.resize(9, ne);
  for (int k = 0; k < ne; ++k) director_at(k) = s.directors[k];
  velocity = Field3::Zero(3, nn);
  omega = Field3::Zero(3, ne);
  density = s.density;

  rest_lengths.resize(ne);
  for (int k = 0; k < ne; ++k) {
    const Vec3 d = position.col(k + 1) - position.col(k);
    rest_lengths[k] = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  }
  mass_moi.assign(ne, Mat3R::Zero());
  inv_mass_moi.assign(ne, Mat3R::Zero());
  std::vector<Mat3R> bend_e(ne, Mat3R::Zero());
  shear_matrix.assign(ne, Mat3R::Zero());
  volume.resize(ne);
  for (int k = 0; k < ne; ++k) {
    const double r = s.radius[k];
    const double A0 = kPi * r * r;
    const double I1 = A0 * A0 / (4.0 * kPi), I3 = 2.0 * I1;
    const double rl = s.density[k] * rest_lengths[k];
    mass_moi[k].diagonal() << I1 * rl, I1 * rl, I3 * rl;
    inv_mass_moi[k].diagonal() << 1.0 / (I1 * rl), 1.0 / (I1 * rl), 1.0 / (I3 * rl);
    const double aG = s.alpha_c * s.shear_modulus;
    shear_matrix[k].diagonal() << aG * A0, aG * A0, s.youngs_modulus * A0;
    bend_e[k].diagonal() << s.youngs_modulus * I1, s.youngs_modulus * I1, s.shear_modulus * I3;
    volume[k] = kPi * (r * r) * rest_lengths[k];
  }
  if (!s.shear_matrix.empty()) shear_matrix = s.shear_matrix;
  if (!s.bend_matrix.empty()) {
    bend_matrix = s.bend_matrix;
  } else {
    bend_matrix.assign(nv, Mat3R::Zero());
    for (int j = 0; j < nv; ++j)
      bend_matrix[j] = (bend_e[j + 1] * rest_lengths[j + 1] + bend_e[j] * rest_lengths[j]) /
                       (rest_lengths[j + 1] + rest_lengths[j]);
  }
  mass = VecX::Zero(nn);
  for (int k = 0; k < ne; ++k) mass[k] += 0.5 * s.density[k] * volume[k];
  for (int k = 0; k < ne; ++k) mass[k + 1] += 0.5 * s.density[k] * volume[k];
  rest_voronoi_lengths.resize(nv);
  for (int j = 0; j < nv; ++j)
    rest_voronoi_lengths[j] = 0.5 * (rest_lengths[j + 1] + rest_lengths[j]);
  if (s.rest_sigma.size())
    rest_sigma = s.rest_sigma;
  else
    rest_sigma = Field3::Zero(3, ne);
  if (s.rest_kappa.size())
    rest_kappa = s.rest_kappa;
  else
    rest_kappa = Field3::Zero(3, nv);

  // Diagonal S, B, J (always, unless a front end passes full matrices): fast paths that give
  // bit-identical results to the full 3x3 products (x + 0·y = x).
  auto is_diag = [](const std::vector<Mat3R>& Ms) {
    for (const Mat3R& M : Ms)
      if (M(0, 1) != 0 || M(0, 2) != 0 || M(1, 0) != 0 || M(1, 2) != 0 || M(2, 0) != 0 ||
          M(2, 1) != 0)
        return false;
    return true;
  };
  diagonal_ =
      is_diag(shear_matrix) && is_diag(bend_matrix) && is_diag(mass_moi) && is_diag(inv_mass_moi);
  S_diag.resize(3, ne);
  J_diag.resize(3, ne);
  Jinv_diag.resize(3, ne);
  B_diag.resize(3, nv);
  for (int k = 0; k < ne; ++k) {
    S_diag.col(k) = shear_matrix[k].diagonal();
    J_diag.col(k) = mass_moi[k].diagonal();
    Jinv_diag.col(k) = inv_mass_moi[k].diagonal();
  }
  for (int j = 0; j < nv; ++j) B_diag.col(j) = bend_matrix[j].diagonal();
  inv_rest_lengths = rest_lengths.cwiseInverse();
  inv_rest_voronoi_lengths = rest_voronoi_lengths.cwiseInverse();
  inv_mass = mass.cwiseInverse();
  Qt = Field3::Zero(3, ne);
  scratch_v3 = Field3::Zero(3, nv);
  acceleration = Field3::Zero(3, nn);
  alpha = Field3::Zero(3, ne);
  lengths = VecX::Zero(ne);
  dilatation = VecX::Ones(ne);
  voronoi_dilatation = VecX::Ones(nv);
  dilatation_rate = VecX::Zero(ne);
  radius = s.radius;
  tangents = Field3::Zero(3, ne);
  sigma = Field3::Zero(3, ne);
  kappa = Field3::Zero(3, nv);
  internal_stress = Field3::Zero(3, ne);
  internal_couple = Field3::Zero(3, nv);
  internal_forces = Field3::Zero(3, nn);
  internal_torques = Field3::Zero(3, ne);
  external_forces = Field3::Zero(3, nn);
  external_torques = Field3::Zero(3, ne);
  scratch_e = Field3::Zero(3, ne);
  scratch_v = Field3::Zero(3, nv);
  // Kernel scratch, finite padding (detail/rod_kernel_view.hpp).
  soa_stride = (ne + kernels::kSoaPad + 7) / 8 * 8;
  soa_scratch.assign(static_cast<size_t>(kernels::kSoaArrays) * soa_stride, 0.0);
  compute_geometry_and_strains();
  compute_radius();
}

void Rod::rebuild_kernel_view() {
  Rod& r = *this;
  kernels::RodKernelView& v = view_cache_.v;
  v.ne = r.n_elems;
  v.x = r.position.data();
  v.v = r.velocity.data();
  v.w = r.omega.data();
  v.Q = r.director.data();
  v.irl = r.inv_rest_lengths.data();
  v.rl = r.rest_lengths.data();
  v.irv = r.inv_rest_voronoi_lengths.data();
  v.rv = r.rest_voronoi_lengths.data();
  v.S = r.S_diag.data();
  v.B = r.B_diag.data();
  v.J = r.J_diag.data();
  v.Jinv = r.Jinv_diag.data();
  v.s0 = r.rest_sigma.data();
  v.k0 = r.rest_kappa.data();
  v.inv_mass = r.inv_mass.data();
  v.mass = r.mass.data();
  v.len = r.lengths.data();
  v.dil = r.dilatation.data();
  v.vdil = r.voronoi_dilatation.data();
  v.drate = r.dilatation_rate.data();
  v.tan = r.tangents.data();
  v.qt = r.Qt.data();
  v.sig = r.sigma.data();
  v.kap = r.kappa.data();
  v.nst = r.internal_stress.data();
  v.mc = r.internal_couple.data();
  v.F = r.internal_forces.data();
  v.T = r.internal_torques.data();
  v.Fext = r.external_forces.data();
  v.Text = r.external_torques.data();
  v.acc = r.acceleration.data();
  v.alpha = r.alpha.data();
  v.soa = r.soa_scratch.data();
  v.soa_stride = r.soa_stride;
  // The address of a function with FMA clones is its load-time dispatcher (an ifunc, valid for
  // the program's life); GCC mistakes the dispatcher for a local variable (-Wdangling-pointer).
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 12
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdangling-pointer"
#endif
  v.rotate_scalar = &rotate_block_scalar;
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 12
#pragma GCC diagnostic pop
#endif
}

SOFTKOOP_SCALAR_FMA_CLONES void Rod::update_kinematics(double prefac) {
  if (const kernels::KernelTable* t = kernels::active_table(n_elems)) {
    if (!element_split_parts::kinematics(*t, kernel_view(), prefac, 1, nullptr))
      t->kinematics(kernel_view(), prefac);
    return;
  }
  const int nn = n_elems + 1;
  double* x = position.data();
  const double* v = velocity.data();
  for (int i = 0; i < 3 * nn; ++i) x[i] = fmadd(v[i], prefac, x[i]);
  rotate_all_scalar(director.data(), n_elems, prefac, omega.data());
}

bool Rod::update_kinematics_checked(double prefac) {
  if (const kernels::KernelTable* t = kernels::active_table(n_elems)) {
    bool finite = false;
    if (element_split_parts::kinematics(*t, kernel_view(), prefac, 1, &finite)) return finite;
    return t->kinematics_checked(kernel_view(), prefac);
  }
  update_kinematics(prefac);
  return false;
}

bool Rod::begin_drift_pair(double prefac) {
  const kernels::KernelTable* t = kernels::active_table(n_elems);
  if (t == nullptr) return update_kinematics_checked(prefac);
  bool finite = false;
  if (element_split_parts::kinematics(*t, kernel_view(), prefac, 2, &finite)) return finite;
  return t->drift_pair_begin(kernel_view(), prefac);
}

void Rod::finish_drift_pair(double prefac) {
  const kernels::KernelTable* t = kernels::active_table(n_elems);
  if (t == nullptr) {
    update_kinematics(prefac);
    return;
  }
  if (!element_split_parts::kinematics(*t, kernel_view(), prefac, 0, nullptr))
    t->drift_positions(kernel_view(), prefac);
}

SOFTKOOP_SCALAR_FMA_CLONES void Rod::compute_geometry_and_strains() {
  radius_current_ = false;  // new lengths
  // §3. Divisions by constant rest quantities use precomputed reciprocals and
  // the radius (a diagnostic, unused by the dynamics) is computed on demand in update_radius();
  // both only change round-off (≤ 1 ulp per operation) relative to PyElastica.
  const int ne = n_elems, nv = ne - 1;
  for (int k = 0; k < ne; ++k) {
    const double d0 = position(0, k + 1) - position(0, k), d1 = position(1, k + 1) - position(1, k),
                 d2 = position(2, k + 1) - position(2, k);
    const double l = std::sqrt(fmadd(d2, d2, fmadd(d1, d1, d0 * d0))) + 1e-14;
    lengths[k] = l;
    const double il = 1.0 / l;
    const double t0 = d0 * il, t1 = d1 * il, t2 = d2 * il;
    tangents(0, k) = t0;
    tangents(1, k) = t1;
    tangents(2, k) = t2;
    const double e = l * inv_rest_lengths[k];
    dilatation[k] = e;
    const Mat3R q = director_at(k);
    for (int i = 0; i < 3; ++i) Qt(i, k) = fmadd(q(i, 2), t2, fmadd(q(i, 1), t1, q(i, 0) * t0));
    sigma(0, k) = e * Qt(0, k);
    sigma(1, k) = e * Qt(1, k);
    sigma(2, k) = e * Qt(2, k) - 1.0;
  }
  for (int j = 0; j < nv; ++j) {
    voronoi_dilatation[j] = 0.5 * (lengths[j + 1] + lengths[j]) * inv_rest_voronoi_lengths[j];
    const Vec3 u = inv_rotate(director_at(j), director_at(j + 1));
    kappa.col(j) = u * inv_rest_voronoi_lengths[j];
  }
}

void Rod::update_radius() {
  radius_in_sweep_ = true;
  if (!radius_current_) compute_radius();
}

void Rod::compute_radius() {
  constexpr double kPi = 3.14159265358979323846;
  // Eigen's packet division and square root (correctly rounded, as the scalar ones and the
  // vector kernels' element sweep).
  radius.array() = (volume.array() / lengths.array() / kPi).sqrt();
  radius_current_ = true;
}

namespace {

SOFTKOOP_SCALAR_FMA_CLONES void internal_forces_and_torques_diagonal(Rod& r) {
  // §3–§4.1 for diagonal S, B, J in three contiguous sweeps: elements (geometry, σ, n,
  // Qᵀn/e, ė and the shear/lagrangian/unsteady torques, all from one load of Q_k), Voronoi
  // points (ε, κ, m_c, m/ε³, (κ×m) D̂/ε³), then the flat difference/average stencils for F and
  // τ. Each value is computed with the float operations of the general multi-pass path below
  // (same order), except that this sweep fuses the products the vector kernels fuse
  // (series::fmadd): round-off differences only. (Fusing the Voronoi sweep into the
  // element sweep is slower: register pressure from the inlined log map.)
  // Structure-of-arrays indexing: component c of node i at [c·nn + i], of element k at
  // [c·ne + k], of Voronoi point j at [c·nv + j]; Q_k(a, b) at [(3a + b)·ne + k].
  const int ne = r.n_elems, nn = ne + 1, nv = ne - 1;
  const double* __restrict x = r.position.data();
  const double* __restrict v = r.velocity.data();
  const double* __restrict w = r.omega.data();
  const double* __restrict Q = r.director.data();
  const double* __restrict irl = r.inv_rest_lengths.data();
  const double* __restrict rl = r.rest_lengths.data();
  const double* __restrict irv = r.inv_rest_voronoi_lengths.data();
  const double* __restrict rv = r.rest_voronoi_lengths.data();
  const double* __restrict S = r.S_diag.data();
  const double* __restrict B = r.B_diag.data();
  const double* __restrict J = r.J_diag.data();
  const double* __restrict s0 = r.rest_sigma.data();
  const double* __restrict k0 = r.rest_kappa.data();
  double* __restrict len = r.lengths.data();
  double* __restrict dil = r.dilatation.data();
  double* __restrict vdil = r.voronoi_dilatation.data();
  double* __restrict drate = r.dilatation_rate.data();
  double* __restrict tan = r.tangents.data();
  double* __restrict qtv = r.Qt.data();
  double* __restrict sig = r.sigma.data();
  double* __restrict kap = r.kappa.data();
  double* __restrict nst = r.internal_stress.data();
  double* __restrict mc = r.internal_couple.data();
  double* __restrict se = r.scratch_e.data();    // Qᵀn/e, elements
  double* __restrict sv = r.scratch_v.data();    // m/ε³, Voronoi
  double* __restrict sv3 = r.scratch_v3.data();  // (κ×m) D̂/ε³, Voronoi
  double* __restrict F = r.internal_forces.data();
  double* __restrict T = r.internal_torques.data();

  for (int k = 0; k < ne; ++k) {
    // ---- element k: geometry and strains (§3) ----
    const double x00 = x[k], x01 = x[nn + k], x02 = x[2 * nn + k];
    const double x10 = x[k + 1], x11 = x[nn + k + 1], x12 = x[2 * nn + k + 1];
    const double d0 = x10 - x00, d1 = x11 - x01, d2 = x12 - x02;
    const double l = std::sqrt(fmadd(d2, d2, fmadd(d1, d1, d0 * d0))) + 1e-14;
    len[k] = l;
    const double il = 1.0 / l;
    const double t0 = d0 * il, t1 = d1 * il, t2 = d2 * il;
    tan[k] = t0;
    tan[ne + k] = t1;
    tan[2 * ne + k] = t2;
    const double e = l * irl[k];
    dil[k] = e;
    double q[9];
    for (int j = 0; j < 9; ++j) q[j] = Q[j * ne + k];
    const double qt0 = fmadd(q[2], t2, fmadd(q[1], t1, q[0] * t0));
    const double qt1 = fmadd(q[5], t2, fmadd(q[4], t1, q[3] * t0));
    const double qt2 = fmadd(q[8], t2, fmadd(q[7], t1, q[6] * t0));
    qtv[k] = qt0;
    qtv[ne + k] = qt1;
    qtv[2 * ne + k] = qt2;
    const double sg0 = e * qt0, sg1 = e * qt1, sg2 = e * qt2 - 1.0;
    sig[k] = sg0;
    sig[ne + k] = sg1;
    sig[2 * ne + k] = sg2;
    // ---- n = S(σ − σ⁰), Qᵀn/e (§4.1) ----
    const double n0 = S[k] * (sg0 - s0[k]);
    const double n1 = S[ne + k] * (sg1 - s0[ne + k]);
    const double n2 = S[2 * ne + k] * (sg2 - s0[2 * ne + k]);
    nst[k] = n0;
    nst[ne + k] = n1;
    nst[2 * ne + k] = n2;
    const double inv_e =
        il * rl[k];  // 1/e = l̂/l: no second division (the divider bounds this sweep)
    se[k] = fmadd(q[6], n2, fmadd(q[3], n1, q[0] * n0)) * inv_e;
    se[ne + k] = fmadd(q[7], n2, fmadd(q[4], n1, q[1] * n0)) * inv_e;
    se[2 * ne + k] = fmadd(q[8], n2, fmadd(q[5], n1, q[2] * n0)) * inv_e;
    // ---- ė = (x_{k+1} − x_k)·(v_{k+1} − v_k)/(l l̂) (§3) ----
    const double v00 = v[k], v01 = v[nn + k], v02 = v[2 * nn + k];
    const double v10 = v[k + 1], v11 = v[nn + k + 1], v12 = v[2 * nn + k + 1];
    const double edot = fmadd(d2, v12 - v02, fmadd(d1, v11 - v01, d0 * (v10 - v00))) * il * irl[k];
    drate[k] = edot;
    // ---- shear couple (Qt × n) l̂, lagrangian (Jω/e) × ω, unsteady (Jω/e) ė/e (§4.1) ----
    const double w0 = w[k], w1 = w[ne + k], w2 = w[2 * ne + k];
    const double jw0 = (J[k] * w0) * inv_e;
    const double jw1 = (J[ne + k] * w1) * inv_e;
    const double jw2 = (J[2 * ne + k] * w2) * inv_e;
    const double us = edot * inv_e;
    // (a × b)_i as fmadd(a_j, b_k, −a_k b_j), shear fused into lagrangian, unsteady into the sum
    T[k] = fmadd(jw0, us, fmadd(fmadd(qt1, n2, -(qt2 * n1)), rl[k], fmadd(jw1, w2, -(jw2 * w1))));
    T[ne + k] =
        fmadd(jw1, us, fmadd(fmadd(qt2, n0, -(qt0 * n2)), rl[k], fmadd(jw2, w0, -(jw0 * w2))));
    T[2 * ne + k] =
        fmadd(jw2, us, fmadd(fmadd(qt0, n1, -(qt1 * n0)), rl[k], fmadd(jw0, w1, -(jw1 * w0))));
  }
  for (int j = 0; j < nv; ++j) {
    // ---- Voronoi point j: ε, κ, m_c = B(κ − κ⁰), m/ε³, (κ×m) D̂/ε³ (§3, §4.1) ----
    vdil[j] = 0.5 * (len[j + 1] + len[j]) * irv[j];
    const Vec3 u = inv_rotate(r.director_at(j), r.director_at(j + 1));
    const double kp0 = u[0] * irv[j], kp1 = u[1] * irv[j], kp2 = u[2] * irv[j];
    kap[j] = kp0;
    kap[nv + j] = kp1;
    kap[2 * nv + j] = kp2;
    const double m0 = B[j] * (kp0 - k0[j]);
    const double m1 = B[nv + j] * (kp1 - k0[nv + j]);
    const double m2 = B[2 * nv + j] * (kp2 - k0[2 * nv + j]);
    mc[j] = m0;
    mc[nv + j] = m1;
    mc[2 * nv + j] = m2;
    const double ev = vdil[j];
    const double inv_cube = 1.0 / (ev * ev * ev);
    sv[j] = m0 * inv_cube;
    sv[nv + j] = m1 * inv_cube;
    sv[2 * nv + j] = m2 * inv_cube;
    sv3[j] = (fmadd(kp1, m2, -(kp2 * m1)) * rv[j]) * inv_cube;
    sv3[nv + j] = (fmadd(kp2, m0, -(kp0 * m2)) * rv[j]) * inv_cube;
    sv3[2 * nv + j] = (fmadd(kp0, m1, -(kp1 * m0)) * rv[j]) * inv_cube;
  }
  // ---- node forces F = Δʰ[Qᵀn/e] and the total torques, end nodes/elements peeled ----
  for (int c = 0; c < 3; ++c) {
    const double* sec = se + c * ne;
    double* Fc = F + c * nn;
    Fc[0] = sec[0];
    for (int i = 1; i < ne; ++i) Fc[i] = sec[i] - sec[i - 1];
    Fc[ne] = -sec[ne - 1];
  }
  // Total torque = bend_twist_2D + bend_twist_3D + (shear + lagrangian + unsteady), PyElastica's
  // summation order; the end elements see one Voronoi neighbour only.
  for (int c = 0; c < 3; ++c) {
    const double* a = sv + c * nv;
    const double* b = sv3 + c * nv;
    double* Tc = T + c * ne;
    Tc[0] = ((a[0] - 0.0) + 0.5 * b[0]) + Tc[0];
    for (int k = 1; k < ne - 1; ++k) Tc[k] = ((a[k] - a[k - 1]) + 0.5 * (b[k] + b[k - 1])) + Tc[k];
    Tc[ne - 1] = ((0.0 - a[nv - 1]) + 0.5 * b[nv - 1]) + Tc[ne - 1];
  }
}

void apply_legacy_damping(Rod& r) {
  const int ne = r.n_elems;
  if (r.legacy_nu_force.size()) {  // legacy damping, §4.2: f_d = 𝒜ʰ[ν v̄ l], subtracted
    for (int k = 0; k < ne; ++k)
      r.scratch_e.col(k) =
          r.legacy_nu_force[k] * (0.5 * (r.velocity.col(k) + r.velocity.col(k + 1))) * r.lengths[k];
    r.internal_forces.col(0) -= 0.5 * r.scratch_e.col(0);
    for (int i = 1; i < ne; ++i)
      r.internal_forces.col(i) -= 0.5 * (r.scratch_e.col(i) + r.scratch_e.col(i - 1));
    r.internal_forces.col(ne) -= 0.5 * r.scratch_e.col(ne - 1);
  }

  if (r.legacy_nu_torque.size())  // legacy damping, §4.2: τ_d = ν^τ ω l, subtracted
    for (int k = 0; k < ne; ++k)
      r.internal_torques.col(k) -= r.legacy_nu_torque[k] * r.omega.col(k) * r.lengths[k];
}

}  // namespace

void Rod::compute_internal_forces_and_torques(double* shared_soa, bool workspace,
                                              bool defer_stencils) {
  if (diagonal_) {
    if (const kernels::KernelTable* t = kernels::active_table(n_elems)) {
      kernels::RodKernelView& v = kernel_view();
      v.soa = shared_soa ? shared_soa : soa_scratch.data();
      v.workspace = workspace;
      v.stencils_deferred =
          defer_stencils && !workspace && !legacy_nu_force.size() && !legacy_nu_torque.size();
      // The element sweep's divider is otherwise idle: the radius there costs less than its own
      // pass after the step.
      v.radius = workspace && radius_in_sweep_ ? radius.data() : nullptr;
      v.vol = volume.data();
      if (!element_split_parts::internal_forces(*t, v)) t->internal_forces(v);
      radius_current_ = v.radius != nullptr;
    } else {
      internal_forces_and_torques_diagonal(*this);
      radius_current_ = false;
    }
    apply_legacy_damping(*this);
    return;
  }
  const int ne = n_elems, nv = ne - 1;
  compute_geometry_and_strains();

  // n = S(σ − σ⁰); F_int = Δʰ[Qᵀ n / e]  (§4.1)
  for (int k = 0; k < ne; ++k) {
    const Vec3 ds = sigma.col(k) - rest_sigma.col(k);
    const Vec3 n = diagonal_
                       ? Vec3(S_diag(0, k) * ds[0], S_diag(1, k) * ds[1], S_diag(2, k) * ds[2])
                       : matvec(shear_matrix[k], ds);
    internal_stress.col(k) = n;
    const Vec3 lab = matTvec(director_at(k), n);
    scratch_e.col(k) =
        lab * ((1.0 / lengths[k]) * rest_lengths[k]);  // 1/e as the diagonal sweep forms it
  }
  internal_forces.col(0) = scratch_e.col(0);
  for (int i = 1; i < ne; ++i) internal_forces.col(i) = scratch_e.col(i) - scratch_e.col(i - 1);
  internal_forces.col(ne) = -scratch_e.col(ne - 1);

  // m_c = B(κ − κ⁰) (§4.1)
  for (int j = 0; j < nv; ++j) {
    const Vec3 dk = kappa.col(j) - rest_kappa.col(j);
    internal_couple.col(j) =
        diagonal_ ? Vec3(B_diag(0, j) * dk[0], B_diag(1, j) * dk[1], B_diag(2, j) * dk[2])
                  : matvec(bend_matrix[j], dk);
  }

  // ė = (x_{k+1} − x_k)·(v_{k+1} − v_k)/(l l̂) (§3). PyElastica expands the product into four
  // node dot products (x_k·v_k + …); the factored form is the same quantity with 3 instead of 12
  // products and no cancellation between O(1) terms (x is O(1 m), the difference O(l)).
  for (int k = 0; k < ne; ++k) {
    const double d0 = position(0, k + 1) - position(0, k), d1 = position(1, k + 1) - position(1, k),
                 d2 = position(2, k + 1) - position(2, k);
    const double w0 = velocity(0, k + 1) - velocity(0, k), w1 = velocity(1, k + 1) - velocity(1, k),
                 w2 = velocity(2, k + 1) - velocity(2, k);
    dilatation_rate[k] = (d0 * w0 + d1 * w1 + d2 * w2) * (1.0 / lengths[k]) * inv_rest_lengths[k];
  }

  // Torques (§4.1). scratch_v = m/ε³ (2D couple), the 3D couple reuses a local.
  for (int k = 0; k < ne; ++k) {
    const Vec3 shear_couple = cross(Qt.col(k), internal_stress.col(k)) * rest_lengths[k];
    const double inv_e = (1.0 / lengths[k]) * rest_lengths[k];
    const Vec3 w = omega.col(k);
    const Vec3 Jw = (diagonal_ ? Vec3(J_diag(0, k) * w[0], J_diag(1, k) * w[1], J_diag(2, k) * w[2])
                               : matvec(mass_moi[k], omega.col(k))) *
                    inv_e;
    const Vec3 lagrangian = cross(Jw, omega.col(k));
    const Vec3 unsteady = Jw * (dilatation_rate[k] * inv_e);
    internal_torques.col(k) = shear_couple + lagrangian + unsteady;
  }
  for (int j = 0; j < nv; ++j) {
    const double e = voronoi_dilatation[j];
    const double inv_cube = 1.0 / (e * e * e);
    scratch_v.col(j) = internal_couple.col(j) * inv_cube;
    scratch_v3.col(j) =
        cross(kappa.col(j), internal_couple.col(j)) * rest_voronoi_lengths[j] * inv_cube;
  }
  // bend_twist_2D = Δʰ[m/ε³], bend_twist_3D = 𝒜ʰ[(κ×m) D̂/ε³]; summed in PyElastica's order
  // (2D + 3D + shear + lagrangian + unsteady).
  for (int k = 0; k < ne; ++k) {
    Vec3 b2 = (k < nv ? Vec3(scratch_v.col(k)) : Vec3::Zero()) -
              (k > 0 ? Vec3(scratch_v.col(k - 1)) : Vec3::Zero());
    auto c3 = [&](int j) { return Vec3(scratch_v3.col(j)); };
    Vec3 b3;
    if (k == 0)
      b3 = 0.5 * c3(0);
    else if (k == nv)
      b3 = 0.5 * c3(nv - 1);
    else
      b3 = 0.5 * (c3(k) + c3(k - 1));
    const Vec3 rest = internal_torques.col(k);
    internal_torques.col(k) = b2 + b3 + rest;
  }
  apply_legacy_damping(*this);
}

SOFTKOOP_SCALAR_FMA_CLONES bool Rod::update_dynamics(double dt, bool consume_external,
                                                     const kernels::KickDamping* damp,
                                                     bool workspace,
                                                     const double* gravity) {
  // a = (F_int + F_ext)/m and α = e·J⁻¹(τ_int + C_ext), stored (front ends read them) and
  // integrated in the same sweep: the operations of the former three passes, fused.
  if (diagonal_) {
    if (const kernels::KernelTable* t = kernels::active_table(n_elems)) {
      kernels::RodKernelView& v = kernel_view();
      v.workspace = workspace;
      // F_ext stays zero when the folded gravity was its only source (the kick forms m·g)
      v.fext_idle = external_forces_idle || (gravity && external_forces_gravity_only);
      v.gravity = gravity;
      if (!element_split_parts::dynamics(*t, v, dt, consume_external, damp))
        t->dynamics(v, dt, consume_external, damp);
      v.stencils_deferred = false;
      v.gravity = nullptr;
      return damp != nullptr;
    }
  }
  const int ne = n_elems, nn = ne + 1;
  if (gravity)  // the scalar path applies it unfused (GravityForces::apply)
    for (int c = 0; c < 3; ++c)
      for (int i = 0; i < nn; ++i) external_forces(c, i) += gravity[c] * mass[i];
  const double* __restrict fi = internal_forces.data();
  const double* __restrict fe = external_forces.data();
  const double* __restrict im = inv_mass.data();
  double* __restrict acc = acceleration.data();
  double* __restrict v = velocity.data();
  for (int c = 0; c < 3; ++c) {
    for (int i = 0; i < nn; ++i) {
      const int idx = c * nn + i;
      const double a = (external_forces_idle ? fi[idx] : fi[idx] + fe[idx]) * im[i];
      acc[idx] = a;
      v[idx] = fmadd(a, dt, v[idx]);
    }
  }
  const double* __restrict ti = internal_torques.data();
  const double* __restrict te = external_torques.data();
  const double* __restrict dil = dilatation.data();
  double* __restrict al = alpha.data();
  double* __restrict w = omega.data();
  if (diagonal_) {  // zero off-diagonal terms add exactly nothing: same result
    const double* __restrict ji = Jinv_diag.data();
    for (int c = 0; c < 3; ++c) {
      for (int k = 0; k < ne; ++k) {
        const int idx = c * ne + k;
        const double a = (ji[idx] * (ti[idx] + te[idx])) * dil[k];
        al[idx] = a;
        w[idx] = fmadd(a, dt, w[idx]);
      }
    }
    if (consume_external) zero_external();
    return false;
  }
  for (int k = 0; k < ne; ++k) {
    const Vec3 tq = internal_torques.col(k) + external_torques.col(k);
    const Mat3R& Ji = inv_mass_moi[k];
    const double e = dil[k];
    for (int c = 0; c < 3; ++c) {
      const double a = ((Ji(c, 0) * tq[0]) * e + (Ji(c, 1) * tq[1]) * e) + (Ji(c, 2) * tq[2]) * e;
      alpha(c, k) = a;
      omega(c, k) = fmadd(a, dt, omega(c, k));
    }
  }
  if (consume_external) zero_external();
  return false;
}

void Rod::zero_external() {
  external_forces.setZero();
  external_torques.setZero();
}

bool Rod::is_finite() const {
  // A NaN/inf entry makes the sum non-finite (an overflowing sum of finite entries falls back
  // to the exact test). The summation order does not matter here, so the vector kernels sum in
  // W-wide partial sums; the portable path uses four partial sums (both SSE2 lanes).
  if (const kernels::KernelTable* t = kernels::active_table(n_elems)) {
    if (t->state_sum_finite(const_cast<Rod*>(this)->kernel_view())) return true;
    return position.allFinite() && velocity.allFinite() && omega.allFinite();
  }
  double s[4] = {0.0, 0.0, 0.0, 0.0};
  auto add = [&s](const double* p, Index n) {
    Index i = 0;
    for (; i + 4 <= n; i += 4) {
      s[0] += p[i];
      s[1] += p[i + 1];
      s[2] += p[i + 2];
      s[3] += p[i + 3];
    }
    for (; i < n; ++i) s[0] += p[i];
  };
  add(position.data(), position.size());
  add(velocity.data(), velocity.size());
  add(omega.data(), omega.size());
  return std::isfinite((s[0] + s[1]) + (s[2] + s[3])) ||
         (position.allFinite() && velocity.allFinite() && omega.allFinite());
}

double Rod::translational_energy() const {
  double e = 0;
  for (int i = 0; i < n_nodes(); ++i) e += 0.5 * mass[i] * velocity.col(i).squaredNorm();
  return e;
}
double Rod::rotational_energy() const {
  double e = 0;
  for (int k = 0; k < n_elems; ++k)
    e += 0.5 * omega.col(k).dot(matvec(mass_moi[k], omega.col(k)) / dilatation[k]);
  return e;
}
double Rod::bending_energy() const {
  double e = 0;
  for (int j = 0; j < n_voronoi(); ++j) {
    const Vec3 dk = kappa.col(j) - rest_kappa.col(j);
    e += 0.5 * dk.dot(matvec(bend_matrix[j], dk)) * rest_voronoi_lengths[j];
  }
  return e;
}
double Rod::shear_energy() const {
  double e = 0;
  for (int k = 0; k < n_elems; ++k) {
    const Vec3 ds = sigma.col(k) - rest_sigma.col(k);
    e += 0.5 * ds.dot(matvec(shear_matrix[k], ds)) * rest_lengths[k];
  }
  return e;
}

}  // namespace softkoop::rod
