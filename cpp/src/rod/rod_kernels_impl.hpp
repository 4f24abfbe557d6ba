// The rod engine's hot loops vectorised across elements, written once for an ISA traits class
// `I` (W lanes of double) and compiled per ISA by rod_kernels_avx2.cpp / rod_kernels_avx512.cpp.
//
// Exactness: every lane performs the scalar reference's IEEE operations (rod.cpp
// internal_forces_and_torques_diagonal, detail/rod_rotation_kernels.hpp rotate_in_place / inv_rotate, damper.cpp
// pow_near_one, Rod::update_dynamics) in the same order, with fused multiply-adds exactly where
// the scalar path has them (series::fmadd, detail/rod_series.hpp); the units disable implicit FP
// contraction (`#pragma GCC optimize("fp-contract=off")`), so results are bit-identical to the
// scalar path. Branches of the scalar code become both-sides-and-blend (series selection,
// with a fast path when every lane takes the short series) or a per-lane scalar fallback
// (large rotation angles, acos/pow ranges), again bit-identical.
//
// Layout: the rod stores every field structure-of-arrays (rod.hpp, detail/rod_kernel_view.hpp), so a
// block of W consecutive elements of one component is a single unaligned load or store; there
// are no transposes. A remainder block is handled without lane-by-lane code: pure sweeps
// recompute an overlapping full block ending at n, in-place updates compute that last block
// first (from the old values) and store it last.
//
// Included only by the ISA units, after <immintrin.h> and <cmath>, inside their target pragma;
// everything here has internal linkage.

#include "softkoop/detail/rod_series.hpp"  // inside the target pragma: its templates are instantiated for T here

namespace softkoop::rod::kernels {
namespace {

using series::fmadd;

template <bool B>
struct Tag {  // compile-time full/partial block flag for generic lambdas
  static constexpr bool value = B;
};

template <class I>
struct RodKernels {
  using T = typename I::T;
  using M = typename I::M;
  static constexpr int W = I::W;
  static constexpr unsigned kAll = (1u << W) - 1u;

  /// W consecutive values p[0..W) (partial block: the first n, the other lanes repeat p[0]).
  template <bool Full>
  static T ld(const double* p, int n) {
    return I::template gather<Full>(p, 1, n);
  }
  /// Store W consecutive values (partial block: the first n only).
  template <bool Full>
  static void st(double* p, int n, T a) {
    if constexpr (Full) {
      I::store(p, a);
    } else {
      for (int i = 0; i < n; ++i) p[i] = a[i];
    }
  }
  static unsigned valid_bits(bool full, int n) { return full ? kAll : (1u << n) - 1u; }

  // Diagnostic arrays (tangents, σ, n, κ, …): nothing in the step reads them, so they are stored
  // only on steps that publish the workspace (RodKernelView::workspace).
  template <bool Full>
  static void keep(bool ws, double* p, int n, T a) {
    if (ws) st<Full>(p, n, a);
  }
  /// The three rows of a (3, stride) diagnostic field at column block p.
  template <bool Full>
  static void keep3(bool ws, double* p, int stride, int n, T a, T b, T c) {
    if (!ws) return;
    st<Full>(p, n, a);
    st<Full>(p + stride, n, b);
    st<Full>(p + 2 * stride, n, c);
  }

  // ---------------------------------------------------------------- internal forces
  // Element sweep (docs/theory/rod.md §3–§4.1): geometry, σ, n, Qᵀn/e, ė and the shear, lagrangian and
  // unsteady torque terms.
  template <bool Full>
  __attribute__((always_inline)) static void element_block(const RodKernelView& r, int k, int n) {
    const bool ws = r.workspace;
    const double* __restrict x_ = r.x;
    const double* __restrict v_ = r.v;
    const double* __restrict w_ = r.w;
    const double* __restrict Q_ = r.Q;
    const double* __restrict irl_ = r.irl;
    const double* __restrict rl_ = r.rl;
    const double* __restrict S_ = r.S;
    const double* __restrict J_ = r.J;
    const double* __restrict s0_ = r.s0;
    double* __restrict len_ = r.len;
    double* __restrict dil_ = r.dil;
    double* __restrict drate_ = r.drate;
    double* __restrict tan_ = r.tan;
    double* __restrict qt_ = r.qt;
    double* __restrict sig_ = r.sig;
    double* __restrict nst_ = r.nst;
    double* __restrict soa_ = r.soa;
    const int ne = r.ne, nn = ne + 1, P = r.soa_stride;
    double* soa = soa_;
    const T x00 = ld<Full>(x_ + k, n), x01 = ld<Full>(x_ + nn + k, n),
            x02 = ld<Full>(x_ + 2 * nn + k, n);
    const T x10 = ld<Full>(x_ + k + 1, n), x11 = ld<Full>(x_ + nn + k + 1, n),
            x12 = ld<Full>(x_ + 2 * nn + k + 1, n);
    const T d0 = x10 - x00, d1 = x11 - x01, d2 = x12 - x02;
    const T l = ld<Full>(len_ + k, n);            // length_block
    const T il = ld<Full>(soa + kSv * P + k, n);  // its 1/l
    const T t0 = d0 * il, t1 = d1 * il, t2 = d2 * il;
    keep3<Full>(ws, tan_ + k, ne, n, t0, t1, t2);
    if (r.radius)  // √(V/l/π) as Rod::update_radius
      st<Full>(r.radius + k, n, I::sqrt(ld<Full>(r.vol + k, n) / l / 3.14159265358979323846));
    const T irl = ld<Full>(irl_ + k, n);
    const T e = l * irl;
    st<Full>(dil_ + k, n, e);
    T q[9];
    for (int j = 0; j < 9; ++j) q[j] = ld<Full>(Q_ + j * ne + k, n);
    const T qt0 = fmadd(q[2], t2, fmadd(q[1], t1, q[0] * t0));
    const T qt1 = fmadd(q[5], t2, fmadd(q[4], t1, q[3] * t0));
    const T qt2 = fmadd(q[8], t2, fmadd(q[7], t1, q[6] * t0));
    keep3<Full>(ws, qt_ + k, ne, n, qt0, qt1, qt2);
    const T sg0 = e * qt0, sg1 = e * qt1, sg2 = e * qt2 - 1.0;
    keep3<Full>(ws, sig_ + k, ne, n, sg0, sg1, sg2);
    const T n0 = ld<Full>(S_ + k, n) * (sg0 - ld<Full>(s0_ + k, n));
    const T n1 = ld<Full>(S_ + ne + k, n) * (sg1 - ld<Full>(s0_ + ne + k, n));
    const T n2 = ld<Full>(S_ + 2 * ne + k, n) * (sg2 - ld<Full>(s0_ + 2 * ne + k, n));
    keep3<Full>(ws, nst_ + k, ne, n, n0, n1, n2);
    const T rl = ld<Full>(rl_ + k, n);
    const T inv_e = il * rl;
    I::store(soa + kSe * P + k, fmadd(q[6], n2, fmadd(q[3], n1, q[0] * n0)) * inv_e);
    I::store(soa + (kSe + 1) * P + k, fmadd(q[7], n2, fmadd(q[4], n1, q[1] * n0)) * inv_e);
    I::store(soa + (kSe + 2) * P + k, fmadd(q[8], n2, fmadd(q[5], n1, q[2] * n0)) * inv_e);
    const T v00 = ld<Full>(v_ + k, n), v01 = ld<Full>(v_ + nn + k, n),
            v02 = ld<Full>(v_ + 2 * nn + k, n);
    const T v10 = ld<Full>(v_ + k + 1, n), v11 = ld<Full>(v_ + nn + k + 1, n),
            v12 = ld<Full>(v_ + 2 * nn + k + 1, n);
    const T edot = fmadd(d2, v12 - v02, fmadd(d1, v11 - v01, d0 * (v10 - v00))) * il * irl;
    keep<Full>(ws, drate_ + k, n, edot);
    const T w0 = ld<Full>(w_ + k, n), w1 = ld<Full>(w_ + ne + k, n),
            w2 = ld<Full>(w_ + 2 * ne + k, n);
    const T jw0 = (ld<Full>(J_ + k, n) * w0) * inv_e;
    const T jw1 = (ld<Full>(J_ + ne + k, n) * w1) * inv_e;
    const T jw2 = (ld<Full>(J_ + 2 * ne + k, n) * w2) * inv_e;
    const T us = edot * inv_e;
    // (a × b)_i as fmadd(a_j, b_k, −a_k b_j), the shear term fused into the lagrangian one and
    // the unsteady one into their sum (as the scalar path).
    I::store(soa + kTp * P + k,
             fmadd(jw0, us, fmadd(fmadd(qt1, n2, -(qt2 * n1)), rl, fmadd(jw1, w2, -(jw2 * w1)))));
    I::store(soa + (kTp + 1) * P + k,
             fmadd(jw1, us, fmadd(fmadd(qt2, n0, -(qt0 * n2)), rl, fmadd(jw2, w0, -(jw0 * w2)))));
    I::store(soa + (kTp + 2) * P + k,
             fmadd(jw2, us, fmadd(fmadd(qt0, n1, -(qt1 * n0)), rl, fmadd(jw0, w1, -(jw1 * w0)))));
  }

  // Length sweep, ahead of the element sweep: l = |x_{k+1} − x_k| + 1e-14 into len and 1/l
  // into the kSv scratch row (the Voronoi sweep overwrites it later). Its own short loop, so
  // that the out-of-order core overlaps the sqrt → division chains of many blocks; inside the
  // long element block that chain begins each block and is exposed. Forming x·v per node here
  // as well, instead of twice per node in the element block, is no faster and is not done.
  template <bool Full>
  __attribute__((always_inline)) static void length_block(const RodKernelView& r, int k, int n) {
    const double* __restrict x_ = r.x;
    double* __restrict len_ = r.len;
    double* __restrict soa_ = r.soa;
    const int nn = r.ne + 1, P = r.soa_stride;
    const T d0 = ld<Full>(x_ + k + 1, n) - ld<Full>(x_ + k, n);
    const T d1 = ld<Full>(x_ + nn + k + 1, n) - ld<Full>(x_ + nn + k, n);
    const T d2 = ld<Full>(x_ + 2 * nn + k + 1, n) - ld<Full>(x_ + 2 * nn + k, n);
    const T l = I::sqrt(fmadd(d2, d2, fmadd(d1, d1, d0 * d0))) + 1e-14;
    st<Full>(len_ + k, n, l);
    I::store(soa_ + kSv * P + k, 1.0 / l);
  }

  // Voronoi sweep: ε, κ = log map of (Q_j, Q_{j+1}) / D̂ (docs/theory/rod.md §3), m_c = B(κ − κ⁰), m/ε³ and
  // (κ×m)D̂/ε³. The log map as detail/rod_rotation_kernels.hpp inv_rotate; its θ/sin θ series are evaluated only for
  // blocks with a lane that uses them and blended, acos/sin for the lanes outside their range.
  template <bool Full>
  __attribute__((always_inline)) static void voronoi_block(const RodKernelView& r, int j, int n) {
    const bool ws = r.workspace;
    const double* __restrict Q_ = r.Q;
    const double* __restrict irv_ = r.irv;
    const double* __restrict rv_ = r.rv;
    const double* __restrict B_ = r.B;
    const double* __restrict k0_ = r.k0;
    const double* __restrict len_ = r.len;
    double* __restrict vdil_ = r.vdil;
    double* __restrict kap_ = r.kap;
    double* __restrict mc_ = r.mc;
    double* __restrict soa_ = r.soa;
    const int ne = r.ne, nv = ne - 1, P = r.soa_stride;
    // Trace and axial vector of M = Q_{j+1} Q_jᵀ, summed over the director components c last,
    // one column of both blocks at a time: 6 live inputs instead of the 18 that GCC spills when
    // the nine dot products are formed first.
    T trace, wv0, wv1, wv2;
    for (int c = 0; c < 3; ++c) {
      const T a0 = ld<Full>(Q_ + c * ne + j, n), a1 = ld<Full>(Q_ + (3 + c) * ne + j, n);
      const T a2 = ld<Full>(Q_ + (6 + c) * ne + j, n);
      const T b0 = ld<Full>(Q_ + c * ne + j + 1, n), b1 = ld<Full>(Q_ + (3 + c) * ne + j + 1, n);
      const T b2 = ld<Full>(Q_ + (6 + c) * ne + j + 1, n);
      const T t = fmadd(b2, a2, fmadd(b1, a1, b0 * a0));
      const T x0 = fmadd(b2, a1, -(b1 * a2)), x1 = fmadd(b0, a2, -(b2 * a0)),
              x2 = fmadd(b1, a0, -(b0 * a1));
      if (c == 0) {
        trace = t, wv0 = x0, wv1 = x1, wv2 = x2;
      } else {
        trace = trace + t, wv0 = wv0 + x0, wv1 = wv1 + x1, wv2 = wv2 + x2;
      }
    }
    trace = I::blend(I::lt(I::set1(3.0), trace), I::set1(3.0), trace);    // std::min(trace, 3.0)
    trace = I::blend(I::lt(trace, I::set1(-1.0)), I::set1(-1.0), trace);  // std::max(trace, -1.0)
    const T u = 1.0 - (0.5 * trace - 0.5);
    const T z = 0.5 * u;
    // The short form, evaluated only for blocks with a lane that uses it.
    auto short_form = [&] { return series::theta_over_sin_short(z); };
    const unsigned valid = valid_bits(Full, n);
    const unsigned short_lanes = I::bits(I::lt(u, I::set1(1e-3))) & valid;
    T ratio;
    if (short_lanes == valid) {  // nearly straight everywhere (e.g. the grids)
      ratio = short_form();
    } else {
      ratio = series::theta_over_sin_mid(z);
      if (short_lanes) ratio = I::blend(I::lt(u, I::set1(1e-3)), short_form(), ratio);
      const unsigned bad = valid & ~I::bits(I::lt(u, I::set1(0.1)));
      if (bad) {
        for (int i = 0; i < W; ++i)
          if (bad & (1u << i)) {
            const double theta = __builtin_acos(0.5 * trace[i] - 0.5) + 1e-14;
            ratio[i] = theta / __builtin_sin(theta);
          }
      }
    }
    const T irv = ld<Full>(irv_ + j, n);
    const T ev = 0.5 * (ld<Full>(len_ + j + 1, n) + ld<Full>(len_ + j, n)) * irv;
    keep<Full>(ws, vdil_ + j, n, ev);
    const T h = -0.5 * ratio;
    const T kp0 = (wv0 * h) * irv, kp1 = (wv1 * h) * irv, kp2 = (wv2 * h) * irv;
    keep3<Full>(ws, kap_ + j, nv, n, kp0, kp1, kp2);
    const T m0 = ld<Full>(B_ + j, n) * (kp0 - ld<Full>(k0_ + j, n));
    const T m1 = ld<Full>(B_ + nv + j, n) * (kp1 - ld<Full>(k0_ + nv + j, n));
    const T m2 = ld<Full>(B_ + 2 * nv + j, n) * (kp2 - ld<Full>(k0_ + 2 * nv + j, n));
    keep3<Full>(ws, mc_ + j, nv, n, m0, m1, m2);
    const T inv_cube = 1.0 / (ev * ev * ev);
    double* so = soa_;
    I::store(so + kSv * P + j, m0 * inv_cube);
    I::store(so + (kSv + 1) * P + j, m1 * inv_cube);
    I::store(so + (kSv + 2) * P + j, m2 * inv_cube);
    const T rv = ld<Full>(rv_ + j, n);
    I::store(so + kSv3 * P + j, (fmadd(kp1, m2, -(kp2 * m1)) * rv) * inv_cube);
    I::store(so + (kSv3 + 1) * P + j, (fmadd(kp2, m0, -(kp0 * m2)) * rv) * inv_cube);
    I::store(so + (kSv3 + 2) * P + j, (fmadd(kp0, m1, -(kp1 * m0)) * rv) * inv_cube);
  }

  // Stencils: F = Δʰ[Qᵀn/e] on the interior nodes, total torque = bend_twist_2D +
  // bend_twist_3D + (shear + lagrangian + unsteady) on the interior elements.
  template <bool Full>
  static void node_block(const RodKernelView& r, int i, int n) {
    double* __restrict F_ = r.F;
    const double* __restrict soa_ = r.soa;
    const int nn = r.ne + 1, P = r.soa_stride;
    for (int c = 0; c < 3; ++c) {
      const double* se = soa_ + (kSe + c) * P;
      st<Full>(F_ + c * nn + i, n, I::load(se + i) - I::load(se + i - 1));
    }
  }
  template <bool Full>
  static void torque_block(const RodKernelView& r, int k, int n) {
    double* __restrict T_ = r.T;
    const double* __restrict soa_ = r.soa;
    const int ne = r.ne, P = r.soa_stride;
    for (int c = 0; c < 3; ++c) {
      const double* sv = soa_ + (kSv + c) * P;
      const double* sv3 = soa_ + (kSv3 + c) * P;
      const double* tp = soa_ + (kTp + c) * P;
      st<Full>(T_ + c * ne + k, n,
               ((I::load(sv + k) - I::load(sv + k - 1)) +
                0.5 * (I::load(sv3 + k) + I::load(sv3 + k - 1))) +
                   I::load(tp + k));
    }
  }

  // Blocks of W over [begin, end) for the *pure* sweeps (outputs are a function of inputs the
  // sweep does not write): a remainder is covered by one more full block ending at `end`, which
  // recomputes a few items with identical results and avoids the slow lane-by-lane partial path.
  template <void (*Full)(const RodKernelView&, int, int),
            void (*Part)(const RodKernelView&, int, int)>
  static void sweep(const RodKernelView& r, int begin, int end) {
    if (end - begin < W) {
      if (end > begin) Part(r, begin, end - begin);
      return;
    }
    int i = begin;
    for (; i + W <= end; i += W) Full(r, i, W);
    if (i < end) Full(r, end - W, W);
  }

  static void internal_forces(const RodKernelView& r) {
    const int ne = r.ne, nv = ne - 1;
    sweep<length_block<true>, length_block<false>>(r, 0, ne);
    sweep<element_block<true>, element_block<false>>(r, 0, ne);
    sweep<voronoi_block<true>, voronoi_block<false>>(r, 0, nv);
    if (!r.stencils_deferred) stencils(r);
  }
  /// F_int = Δʰ[Qᵀn/e] and τ_int = Δʰ[m/ε³] + 𝒜ʰ[(κ×m)D̂/ε³] + (shear + lagrangian + unsteady)
  /// from the scratch rows into F and T.
  static void stencils(const RodKernelView& r) { stencils_range(r, 0, r.ne); }
  /// stencils() for the nodes and elements of the element range [b, e) (node ne with e = ne).
  static void stencils_range(const RodKernelView& r, int b, int e) {
    const int ne = r.ne, nn = ne + 1, P = r.soa_stride;
    const int ib = b > 1 ? b : 1;  // first interior node / element of the range
    const double* soa = r.soa;
    if (b == 0)
      for (int c = 0; c < 3; ++c) r.F[c * nn] = soa[(kSe + c) * P];
    sweep<node_block<true>, node_block<false>>(r, ib, e);
    if (e == ne)
      for (int c = 0; c < 3; ++c) r.F[c * nn + ne] = -soa[(kSe + c) * P + ne - 1];
    for (int c = 0; c < 3; ++c) {
      const double* sv = soa + (kSv + c) * P;
      const double* sv3 = soa + (kSv3 + c) * P;
      const double* tp = soa + (kTp + c) * P;
      if (b == 0) r.T[c * ne] = ((sv[0] - 0.0) + 0.5 * sv3[0]) + tp[0];
      if (e == ne) r.T[c * ne + ne - 1] = ((0.0 - sv[ne - 2]) + 0.5 * sv3[ne - 2]) + tp[ne - 1];
    }
    sweep<torque_block<true>, torque_block<false>>(r, ib, e < ne - 1 ? e : ne - 1);
  }

  // ---------------------------------------------------------------- kinematics
  // Small-angle Rodrigues update of detail/rod_rotation_kernels.hpp rotate_in_place, W elements at a time.
  // rotation() forms R(scale·ω) for the block (entries r[0..8], row-major) and returns false
  // (having formed nothing) if any valid lane has a large angle; such elements go to the scalar
  // reference. With `wsum` the block's ω is added to it first (the finiteness sum of
  // kinematics_checked). The kernels take the arrays as local restrict pointers: through the
  // view, every store would force the compiler to reload the view's fields.
  template <bool Full>
  static bool rotation(const double* __restrict w, int ne, int k, int n, double scale, T* R,
                       T* wsum) {
    const T w0 = ld<Full>(w + k, n), w1 = ld<Full>(w + ne + k, n), w2 = ld<Full>(w + 2 * ne + k, n);
    if (wsum) *wsum = *wsum + ((w0 + w1) + w2);
    const T ww = fmadd(w2, w2, fmadd(w1, w1, w0 * w0));
    const double s2 = scale * scale;
    const T t = s2 * ww;
    const unsigned valid = valid_bits(Full, n);
    if ((I::bits(I::lt(t, I::set1(1e-4))) & valid) != valid) return false;
    T sinc, cosc;
    series::rotation_series(t, scale, s2, sinc, cosc);
    const T sv0 = sinc * w0, sv1 = sinc * w1, sv2 = sinc * w2;
    const T c00 = cosc * w0 * w0, c11 = cosc * w1 * w1, c22 = cosc * w2 * w2;
    const T c01 = cosc * w0 * w1, c02 = cosc * w0 * w2, c12 = cosc * w1 * w2;
    R[0] = 1.0 - (c11 + c22);
    R[1] = sv2 + c01;
    R[2] = -sv1 + c02;
    R[3] = -sv2 + c01;
    R[4] = 1.0 - (c00 + c22);
    R[5] = sv0 + c12;
    R[6] = sv1 + c02;
    R[7] = -sv0 + c12;
    R[8] = 1.0 - (c00 + c11);
    return true;
  }
  /// Column j of the block, (a, b, c) = (Q0j, Q1j, Q2j), replaced by R·(a, b, c) Times times.
  /// Unfused, as rotate_in_place (PyElastica's round-off in the directors).
  template <int Times>
  static void rotate_column(const T* R, T& a, T& b, T& c) {
    for (int s = 0; s < Times; ++s) {
      const T na = R[0] * a + R[1] * b + R[2] * c;
      const T nb = R[3] * a + R[4] * b + R[5] * c;
      const T nc = R[6] * a + R[7] * b + R[8] * c;
      a = na;
      b = nb;
      c = nc;
    }
  }
  /// Q ← R^Times·Q for the block, read and written column by column (no buffered copy).
  template <bool Full, int Times>
  static void rotate_block_inplace(double* __restrict Q, int ne, int k, int n, const T* R) {
    for (int j = 0; j < 3; ++j) {
      T a = ld<Full>(Q + j * ne + k, n), b = ld<Full>(Q + (3 + j) * ne + k, n),
        c = ld<Full>(Q + (6 + j) * ne + k, n);
      rotate_column<Times>(R, a, b, c);
      st<Full>(Q + j * ne + k, n, a);
      st<Full>(Q + (3 + j) * ne + k, n, b);
      st<Full>(Q + (6 + j) * ne + k, n, c);
    }
  }
  /// R^Times·Q of the block into o (the directors are left as they are).
  template <bool Full, int Times>
  static void rotate_block_into(const double* __restrict Q, int ne, int k, int n, const T* R,
                                T* o) {
    for (int j = 0; j < 3; ++j) {
      T a = ld<Full>(Q + j * ne + k, n), b = ld<Full>(Q + (3 + j) * ne + k, n),
        c = ld<Full>(Q + (6 + j) * ne + k, n);
      rotate_column<Times>(R, a, b, c);
      o[j] = a;
      o[3 + j] = b;
      o[6 + j] = c;
    }
  }
  template <bool Full>
  static void store_block(double* __restrict Q, int ne, int k, int n, const T* o) {
    for (int j = 0; j < 9; ++j) st<Full>(Q + j * ne + k, n, o[j]);
  }

  template <int Times>
  static void rotate_scalar_range(const RodKernelView& r, int begin, int end, double scale) {
    for (int k = begin; k < end; ++k)
      for (int s = 0; s < Times; ++s) r.rotate_scalar(r.Q + k, r.ne, scale, r.w + k);
  }

  /// Q ← R(scale·ω)^Times·Q over all elements; with `wsum` the sum of ω is accumulated into it.
  template <int Times>
  static void rotate_all(const RodKernelView& r, double scale, T* wsum) {
    rotate_range<Times>(r, 0, r.ne, scale, wsum);
  }
  /// rotate_all over the elements [b, e) only (each element's update is its own).
  template <int Times>
  static void rotate_range(const RodKernelView& r, int b, int e, double scale, T* wsum) {
    // The sum runs in a local: through `wsum` (a T*, which may alias the directors) every block
    // stored and reloaded it.
    T acc = I::set1(0.0);
    rotate_range_impl<Times>(r, b, e, scale, wsum ? &acc : nullptr);
    if (wsum) *wsum = *wsum + acc;
  }
  template <int Times>
  __attribute__((always_inline)) static void rotate_range_impl(const RodKernelView& r, int b,
                                                               int e, double scale, T* wsum) {
    const int ne = r.ne;
    double* __restrict Q = r.Q;
    const double* __restrict w = r.w;
    T R[9];
    if (e - b < W) {
      if (rotation<false>(w, ne, b, e - b, scale, R, wsum))
        rotate_block_inplace<false, Times>(Q, ne, b, e - b, R);
      else
        rotate_scalar_range<Times>(r, b, e, scale);
      return;
    }
    // The update is in place, so a remainder cannot simply be recomputed by an overlapping
    // block afterwards. Instead the last full block [ne − W, ne) is computed first, from the
    // unrotated directors, and stored at the end: the lanes it shares with the previous block
    // get the very same values again (each lane is a pure function of its own inputs).
    T last[9];
    const int kl = e - W;
    const bool tail = (e - b) % W != 0;
    bool tail_small = false;
    if (tail && rotation<true>(w, ne, kl, W, scale, R, wsum)) {
      tail_small = true;
      rotate_block_into<true, Times>(Q, ne, kl, W, R, last);
    }
    int k = b;
    for (; k + W <= e; k += W) {
      if (rotation<true>(w, ne, k, W, scale, R, wsum))
        rotate_block_inplace<true, Times>(Q, ne, k, W, R);
      else
        rotate_scalar_range<Times>(r, k, k + W, scale);
    }
    if (tail) {
      if (tail_small)
        store_block<true>(Q, ne, kl, W, last);
      else
        rotate_scalar_range<Times>(r, k, e, scale);
    }
  }

  // The drift. With Sum it also returns whether the sum of the new x, of v and of ω is finite
  // (a NaN/inf anywhere makes it non-finite; an overflowing sum of finite values only sends the
  // caller to the exact test), which is Rod::is_finite's fast test on the state as this drift
  // leaves it, without another pass over x, v, ω (RodSystem::check_finite_after_step).
  // Times = 2: the directors also get the next drift (drift_pair_begin).
  template <bool Sum, int Times>
  static bool kinematics_impl(const RodKernelView& r, double prefac) {
    return kinematics_range<Sum, Times>(r, prefac, 0, r.ne);
  }
  /// kinematics_impl for the elements [b, e) and their nodes [b, e) (with node ne when e = ne).
  template <bool Sum, int Times>
  static bool kinematics_range(const RodKernelView& r, double prefac, int b, int e) {
    const int nn = r.ne + 1, ie = e == r.ne ? nn : e;
    double* __restrict x = r.x;
    const double* __restrict vel = r.v;
    T sx = I::set1(0.0), sv = I::set1(0.0), sw = I::set1(0.0);
    double ss = 0.0;
    for (int c = 0; c < 3; ++c) {  // x ← x + prefac·v is per entry: any split gives the same x
      const int end = c * nn + ie;
      int i = c * nn + b;
      for (; i + W <= end; i += W) {
        const T v = I::load(vel + i);
        const T xn = fmadd(v, prefac, I::load(x + i));
        I::store(x + i, xn);
        if (Sum) {
          sx = sx + xn;
          sv = sv + v;
        }
      }
      for (; i < end; ++i) {
        x[i] = fmadd(vel[i], prefac, x[i]);
        if (Sum) ss += x[i] + vel[i];
      }
    }
    if constexpr (Times > 0) rotate_range<Times>(r, b, e, prefac, Sum ? &sw : nullptr);
    if (!Sum) return true;
    const T t = (sx + sv) + sw;
    double s = ss;
    for (int l = 0; l < W; ++l) s += t[l];
    return static_cast<bool>(__builtin_isfinite(s));
  }
  static void kinematics(const RodKernelView& r, double prefac) {
    kinematics_impl<false, 1>(r, prefac);
  }
  static bool kinematics_checked(const RodKernelView& r, double prefac) {
    return kinematics_impl<true, 1>(r, prefac);
  }
  static bool drift_pair_begin(const RodKernelView& r, double prefac) {
    return kinematics_impl<true, 2>(r, prefac);
  }
  static void drift_positions(const RodKernelView& r, double prefac) {
    kinematics_impl<false, 0>(r, prefac);
  }

  // In-place a = (f + g)·h (· s), out = a (unless out is null: RodKernelView::workspace),
  // y += dt·a over n items, as the scalar loops of Rod::update_dynamics; with Consume g is
  // zeroed once read. Optional damping (Damp): y is
  // then multiplied by a factor before it is stored: m[i] (m_uniform if m is null) for
  // Damp == 1, c_i^{s_i} (pow_near_one with c, log c) for Damp == 2 — the same product the
  // separate damper pass would form. A remainder as in kinematics: the last block is computed
  // first (from the old values) and stored last.
  // g == nullptr: no external term, a = f·h, and nothing to re-zero (Rod::external_forces_idle).
  // kick_row_f reads f through fv(i, cnt, Tag<Full>) (kick_row: the array; the deferred
  // stencils: Δʰ of the element sweep's scratch, RodKernelView::stencils_deferred), and with
  // Consume re-zeroes `zero` (g, or the F_ext row fv has already added: kick_nodes).
  template <bool Scaled, bool Consume, int Damp>
  static void kick_row(const double* f, double* g, const double* h, const double* s, double* out,
                       double* y, int n, double dt, const double* m, double m_uniform,
                       const double* lc) {
    kick_row_f<Scaled, Consume, Damp>(
        [f](int i, int cnt, auto full) { return ld<decltype(full)::value>(f + i, cnt); }, g, h, s,
        out, y, n, dt, m, m_uniform, lc, g);
  }
  template <bool Scaled, bool Consume, int Damp, class FV>
  __attribute__((always_inline)) static void kick_row_f(FV fv, double* g, const double* h,
                                                        const double* s, double* out, double* y,
                                                        int n, double dt, const double* m,
                                                        double m_uniform, const double* lc,
                                                        double* zero) {
    auto acc = [&](int i, int cnt, auto full) {
      constexpr bool F = decltype(full)::value;
      if constexpr (Scaled)
        return (ld<F>(h + i, cnt) * (fv(i, cnt, full) + ld<F>(g + i, cnt))) * ld<F>(s + i, cnt);
      else if (!g)
        return fv(i, cnt, full) * ld<F>(h + i, cnt);
      else
        return (fv(i, cnt, full) + ld<F>(g + i, cnt)) * ld<F>(h + i, cnt);
    };
    auto damped = [&](int i, int cnt, T yv, auto full) {
      constexpr bool F = decltype(full)::value;
      if constexpr (Damp == 1)
        return m ? yv * ld<F>(m + i, cnt) : yv * m_uniform;
      else if constexpr (Damp == 2)
        return yv * pow_near_one(ld<F>(m + i, cnt), ld<F>(lc + i, cnt), ld<F>(s + i, cnt),
                                 valid_bits(F, cnt));
      else
        return yv;
    };
    using Yes = Tag<true>;
    using No = Tag<false>;
    if (n < W) {
      const T a = acc(0, n, No{});
      if (out) st<false>(out, n, a);
      st<false>(y, n, damped(0, n, fmadd(a, dt, ld<false>(y, n)), No{}));
      if (Consume && zero)
        for (int i = 0; i < n; ++i) zero[i] = 0.0;
      return;
    }
    const int kl = n - W;
    const T al = acc(kl, W, Yes{});
    const T yl = damped(kl, W, fmadd(al, dt, I::load(y + kl)), Yes{});
    const T z0 = I::set1(0.0);
    int i = 0;
    for (; i + W <= n; i += W) {
      const T a = acc(i, W, Yes{});
      if (out) I::store(out + i, a);
      I::store(y + i, damped(i, W, fmadd(a, dt, I::load(y + i)), Yes{}));
      if (Consume && zero) I::store(zero + i, z0);
    }
    if (i < n) {
      if (out) I::store(out + kl, al);
      I::store(y + kl, yl);
      if (Consume && zero) I::store(zero + kl, z0);
    }
  }

  // The three ω rows of the damped kick in one pass when rows 0 and 1 have the same damping
  // factors (KickDamping::shared01): exactly what kick_row<true, Consume, 2> gives for each row,
  // with c^e (pow_near_one, the bulk of the kick's arithmetic) evaluated once per block for rows
  // 0 and 1 and once for row 2; the two evaluations are independent chains the core overlaps.
  // The rows are independent arrays, so interleaving them changes no value; the remainder is
  // handled as in kick_row (last block computed first, stored last).
  template <bool Consume>
  static void kick_omega(const RodKernelView& r, double dt, const double* c, const double* lc,
                         int b, int e) {
    const double* T_ = r.T;
    const int ne = r.ne;
    omega_factors(r, c, lc, b, e);
    kick_omega_f<Consume>(r, dt, b, e - b, [T_, ne](int q, int i, int cnt, auto full) {
      return ld<decltype(full)::value>(T_ + q * ne + i, cnt);
    });
  }
  /// The damping factors c^e of ω rows 0/1 and of row 2 for every element, into the scratch
  /// rows kDf, kDf + 1. A loop of its own: each block's c^e is a long dependent chain (range
  /// tests, reduction, polynomial, scaling), and inside the kick's long block the core cannot
  /// overlap the chains of consecutive blocks; here the blocks are short and independent.
  /// A pure sweep (the overlapping last block recomputes identical lanes).
  /// Over the elements [b, e).
  static void omega_factors(const RodKernelView& r, const double* c, const double* lc, int b,
                            int e) {
    const int ne = r.ne, P = r.soa_stride;
    double* __restrict f01 = r.soa + kDf * P;
    double* __restrict f2 = r.soa + (kDf + 1) * P;
    const double* __restrict s = r.dil;
    auto block = [&](int i, int cnt, auto full) {
      constexpr bool F = decltype(full)::value;
      const T e = ld<F>(s + i, cnt);
      const unsigned valid = valid_bits(F, cnt);
      I::store(f01 + i, pow_near_one(ld<F>(c + i, cnt), ld<F>(lc + i, cnt), e, valid));
      I::store(f2 + i,
               pow_near_one(ld<F>(c + 2 * ne + i, cnt), ld<F>(lc + 2 * ne + i, cnt), e, valid));
    };
    if (e - b < W) {
      block(b, e - b, Tag<false>{});
      return;
    }
    int i = b;
    for (; i + W <= e; i += W) block(i, W, Tag<true>{});
    if (i < e) block(e - W, W, Tag<true>{});
  }

  /// kick_omega over the elements [b, b + n), τ_int of row q at element i read as fv(q, i, cnt, Tag);
  /// the damping factors read from the scratch rows omega_factors wrote.
  template <bool Consume, class FV>
  __attribute__((always_inline)) static void kick_omega_f(const RodKernelView& r, double dt, int b,
                                                          int n, FV fv) {
    const int ne = r.ne, P = r.soa_stride;
    double* g[3] = {r.Text + b, r.Text + ne + b, r.Text + 2 * ne + b};
    const double* h[3] = {r.Jinv + b, r.Jinv + ne + b, r.Jinv + 2 * ne + b};
    double* out[3] = {r.workspace ? r.alpha + b : nullptr, r.workspace ? r.alpha + ne + b : nullptr,
                      r.workspace ? r.alpha + 2 * ne + b : nullptr};
    double* y[3] = {r.w + b, r.w + ne + b, r.w + 2 * ne + b};
    const double* s = r.dil + b;
    const double* f01 = r.soa + kDf * P + b;
    const double* f2 = r.soa + (kDf + 1) * P + b;
    auto block = [&](int i, int cnt, auto full, T* a, T* ny) {
      constexpr bool F = decltype(full)::value;
      const T sv = ld<F>(s + i, cnt);
      const T fac01 = ld<F>(f01 + i, cnt);
      const T fac2 = ld<F>(f2 + i, cnt);
      for (int q = 0; q < 3; ++q) {
        a[q] = (ld<F>(h[q] + i, cnt) * (fv(q, b + i, cnt, full) + ld<F>(g[q] + i, cnt))) * sv;
        ny[q] = fmadd(a[q], dt, ld<F>(y[q] + i, cnt)) * (q < 2 ? fac01 : fac2);
      }
    };
    T a[3], ny[3];
    if (n < W) {
      block(0, n, Tag<false>{}, a, ny);
      for (int q = 0; q < 3; ++q) {
        if (out[q]) st<false>(out[q], n, a[q]);
        st<false>(y[q], n, ny[q]);
        if (Consume)
          for (int i = 0; i < n; ++i) g[q][i] = 0.0;
      }
      return;
    }
    const int kl = n - W;
    T al[3], yl[3];
    block(kl, W, Tag<true>{}, al, yl);
    const T zero = I::set1(0.0);
    int i = 0;
    for (; i + W <= n; i += W) {
      block(i, W, Tag<true>{}, a, ny);
      for (int q = 0; q < 3; ++q) {
        if (out[q]) I::store(out[q] + i, a[q]);
        I::store(y[q] + i, ny[q]);
        if (Consume) I::store(g[q] + i, zero);
      }
    }
    if (i < n)
      for (int q = 0; q < 3; ++q) {
        if (out[q]) I::store(out[q] + kl, al[q]);
        I::store(y[q] + kl, yl[q]);
        if (Consume) I::store(g[q] + kl, zero);
      }
  }

  // Operands of node row c of the v kick, formed once per row: the F_ext row (null when idle),
  // v, 1/m, the folded damper's factors and the folded gravity's g_c with the masses.
  struct NodeRow {
    double* g;
    double* y;
    const double* h;
    const double* m;
    double mu;
    double gc;
    const double* ms;
  };
  template <int Damp>
  static NodeRow node_row(const RodKernelView& r, int c, const KickDamping* d) {
    const int nn = r.ne + 1;
    return NodeRow{r.fext_idle ? nullptr : r.Fext + c * nn,
                   r.v + c * nn,
                   r.inv_mass,
                   Damp ? d->v_node : nullptr,
                   Damp ? d->v_uniform : 1.0,
                   r.gravity ? r.gravity[c] : 0.0,
                   r.mass};
  }
  /// How the kick meets the folded gravity (RodKernelView::gravity): 0 none, 1 F_ext + g_c·m_i,
  /// 2 0 + g_c·m_i (F_ext idle): GravityForces::apply's operations followed by the plain kick.
  static int gravity_mode(const RodKernelView& r) {
    return !r.gravity ? 0 : (r.fext_idle ? 2 : 1);
  }
  template <int G>
  struct Mode {
    static constexpr int value = G;
  };
  /// Call f(Mode<gravity_mode(r)>{}): one dispatch per kick, not per row.
  template <class F>
  __attribute__((always_inline)) static void with_gravity_mode(const RodKernelView& r, F f) {
    switch (gravity_mode(r)) {
      case 0: f(Mode<0>{}); break;
      case 1: f(Mode<1>{}); break;
      default: f(Mode<2>{}); break;
    }
  }
  // Node row q of the v kick over the nodes [b, b + n), F_int read as fv(i, cnt, Tag) (i
  // relative to b), a stored to `out` (the row's acceleration at b, or null), F_ext added
  // unless idle, the folded gravity as Grav (gravity_mode).
  template <bool Consume, int Damp, int Grav, class FV>
  __attribute__((always_inline)) static void kick_nodes(const NodeRow& q, int b, int n, double dt,
                                                        double* out, FV fv) {
    double* g = q.g ? q.g + b : nullptr;
    const double* m = q.m ? q.m + b : nullptr;
    if constexpr (Grav == 0) {
      kick_row_f<false, Consume, Damp>(fv, g, q.h + b, nullptr, out, q.y + b, n, dt, m, q.mu,
                                       nullptr, g);
    } else if constexpr (Grav == 1) {
      const double gc = q.gc;
      const double* ms = q.ms + b;
      kick_row_f<false, Consume, Damp>(
          [fv, g, gc, ms](int i, int cnt, auto full) {
            constexpr bool F = decltype(full)::value;
            return fv(i, cnt, full) + (ld<F>(g + i, cnt) + gc * ld<F>(ms + i, cnt));
          },
          nullptr, q.h + b, nullptr, out, q.y + b, n, dt, m, q.mu, nullptr, g);
    } else {
      const double gc = q.gc;
      const double* ms = q.ms + b;
      kick_row_f<false, Consume, Damp>(
          [fv, gc, ms](int i, int cnt, auto full) {
            return fv(i, cnt, full) + (0.0 + gc * ld<decltype(full)::value>(ms + i, cnt));
          },
          nullptr, q.h + b, nullptr, out, q.y + b, n, dt, m, q.mu, nullptr, nullptr);
    }
  }

  // The kick with the stencils internal_forces deferred (RodKernelView::stencils_deferred),
  // undamped or for the damped kick with shared ω factors (kick_omega): F_int and τ_int formed
  // per block from the scratch rows with the operations of stencils(): interior nodes /
  // elements as full blocks, the two boundary nodes and elements as one-lane blocks with their
  // own formulas.
  // Over the element range [b, e) (nodes [b, e), node ne with e = ne; the boundary node and
  // element formulas only in the range that holds them).
  template <bool Consume, bool Damped>
  static void dynamics_deferred(const RodKernelView& r, double dt, const KickDamping* d, int b,
                                int e) {
    const int ne = r.ne, P = r.soa_stride;
    const int ib = b > 1 ? b : 1;                  // first interior node / element
    const int ie = e < ne - 1 ? e : ne - 1;        // end of the interior elements
    constexpr int DV = Damped ? 1 : 0;
    const double* soa = r.soa;
    with_gravity_mode(r, [&](auto mode) {
      constexpr int G = decltype(mode)::value;
      for (int c = 0; c < 3; ++c) {  // a is not stored: deferred steps are lean ones
        const double* se = soa + (kSe + c) * P;
        const NodeRow q = node_row<DV>(r, c, d);
        if (b == 0)
          kick_nodes<Consume, DV, G>(q, 0, 1, dt, nullptr, [se](int, int, auto) {
            return ld<false>(se, 1);
          });  // F_0 = (Qᵀn/e)_0
        if (e > ib)
          kick_nodes<Consume, DV, G>(q, ib, e - ib, dt, nullptr,
                                     [se, ib](int i, int cnt, auto full) {
                                       constexpr bool F = decltype(full)::value;
                                       return ld<F>(se + ib + i, cnt) - ld<F>(se + ib - 1 + i, cnt);
                                     });
        if (e == ne)
          kick_nodes<Consume, DV, G>(q, ne, 1, dt, nullptr, [se, ne](int, int, auto) {
            return -ld<false>(se + ne - 1, 1);
          });  // F_ne = −(Qᵀn/e)_{ne−1}
      }
    });
    const double* sv = soa + kSv * P;
    const double* sv3 = soa + kSv3 * P;
    const double* tp = soa + kTp * P;
    auto first = [=](int q, int, int, auto) {
      return ((ld<false>(sv + q * P, 1) - 0.0) + 0.5 * ld<false>(sv3 + q * P, 1)) +
             ld<false>(tp + q * P, 1);
    };
    auto interior = [=](int q, int k, int cnt, auto full) {
      constexpr bool F = decltype(full)::value;
      const double *a = sv + q * P, *b = sv3 + q * P;
      return ((ld<F>(a + k, cnt) - ld<F>(a + k - 1, cnt)) +
              0.5 * (ld<F>(b + k, cnt) + ld<F>(b + k - 1, cnt))) +
             ld<F>(tp + q * P + k, cnt);
    };
    auto last = [=](int q, int, int, auto) {
      return ((0.0 - ld<false>(sv + q * P + ne - 2, 1)) +
              0.5 * ld<false>(sv3 + q * P + ne - 2, 1)) +
             ld<false>(tp + q * P + ne - 1, 1);
    };
    if constexpr (Damped) {
      omega_factors(r, d->c, d->log_c, b, e);
      if (b == 0) kick_omega_f<Consume>(r, dt, 0, 1, first);
      if (ie > ib) kick_omega_f<Consume>(r, dt, ib, ie - ib, interior);
      if (e == ne) kick_omega_f<Consume>(r, dt, ne - 1, 1, last);
    } else {
      // kick_row<true, Consume, 0> per ω row, τ_int from the stencils (a not stored: lean step)
      auto rows = [&](int b, int n, auto fv) {
        for (int q = 0; q < 3; ++q)
          kick_row_f<true, Consume, 0>(
              [&fv, q, b](int i, int cnt, auto full) { return fv(q, b + i, cnt, full); },
              r.Text + q * ne + b, r.Jinv + q * ne + b, r.dil + b, nullptr, r.w + q * ne + b, n,
              dt, nullptr, 1.0, nullptr, r.Text + q * ne + b);
      };
      if (b == 0) rows(0, 1, first);
      if (ie > ib) rows(ib, ie - ib, interior);
      if (e == ne) rows(ne - 1, 1, last);
    }
  }

  // The kick of the elements [b, e) and of their nodes [b, e) (node ne with e = ne): every
  // node and element is kicked on its own, so any split gives the whole kick's values.
  template <bool Consume, bool Damped>
  static void dynamics_impl(const RodKernelView& r, double dt, const KickDamping* d, int b,
                            int e) {
    const int nn = r.ne + 1, ne = r.ne, nb = e == ne ? nn : e;
    constexpr int DV = Damped ? 1 : 0, DW = Damped ? 2 : 0;
    if (r.stencils_deferred) {
      if (!Damped || d->shared01) {
        dynamics_deferred<Consume, Damped>(r, dt, d, b, e);
        return;
      }
      stencils_range(r, b, e);  // a kick without its deferred form: form F and T first
    }
    with_gravity_mode(r, [&](auto mode) {
      for (int c = 0; c < 3; ++c) {  // F_ext ≡ 0 (fext_idle): nothing to add, nothing to re-zero
        const double* f = r.F + c * nn + b;
        kick_nodes<Consume, DV, decltype(mode)::value>(
            node_row<DV>(r, c, d), b, nb - b, dt, r.workspace ? r.acc + c * nn + b : nullptr,
            [f](int i, int cnt, auto full) { return ld<decltype(full)::value>(f + i, cnt); });
      }
    });
    if (Damped && d->shared01) {
      kick_omega<Consume>(r, dt, d->c, d->log_c, b, e);
      return;
    }
    for (int c = 0; c < 3; ++c) {
      const int o = c * ne + b;
      kick_row<true, Consume, DW>(r.T + o, r.Text + o, r.Jinv + o, r.dil + b,
                                  r.workspace ? r.alpha + o : nullptr, r.w + o, e - b, dt,
                                  Damped ? d->c + o : nullptr, 1.0, Damped ? d->log_c + o : nullptr);
    }
  }
  static void dynamics(const RodKernelView& r, double dt, bool consume_external,
                       const KickDamping* d) {
    dynamics_part(r, dt, consume_external, d, 0, r.ne);
  }
  static void dynamics_part(const RodKernelView& r, double dt, bool consume_external,
                            const KickDamping* d, int b, int e) {
    if (d) {
      if (consume_external)
        dynamics_impl<true, true>(r, dt, d, b, e);
      else
        dynamics_impl<false, true>(r, dt, d, b, e);
    } else {
      if (consume_external)
        dynamics_impl<true, false>(r, dt, d, b, e);
      else
        dynamics_impl<false, false>(r, dt, d, b, e);
    }
  }

  // ---------------------------------------------------------------- element ranges
  // One rod's passes restricted to the elements [b, e) (element_split.cpp runs two ranges on two
  // threads, with a barrier where a pass reads its neighbours' results). Each item is computed
  // by the whole-rod code's blocks, so the results do not depend on the split. A range must
  // hold at least W items: a partial block stores whole vectors into the scratch past its end.

  /// phase 0: lengths; 1: element and Voronoi sweeps (Voronoi points [b, min(e, ne − 1)); reads
  /// the lengths of element e); 2: the stencils (read the scratch of elements b − 1 and e).
  static void forces_part(const RodKernelView& r, int phase, int b, int e) {
    const int nv = r.ne - 1;
    if (phase == 0) {
      sweep<length_block<true>, length_block<false>>(r, b, e);
    } else if (phase == 1) {
      sweep<element_block<true>, element_block<false>>(r, b, e);
      sweep<voronoi_block<true>, voronoi_block<false>>(r, b, e < nv ? e : nv);
    } else {
      stencils_range(r, b, e);
    }
  }
  /// The drift of the elements [b, e) and their nodes: times = 0 x only, 1 x and Q, 2 x and Q
  /// twice (drift_pair_begin); `sum`: return the finiteness of the range's sum (kinematics_checked).
  static bool kinematics_part(const RodKernelView& r, double prefac, int times, bool sum, int b,
                              int e) {
    if (times == 0) return kinematics_range<false, 0>(r, prefac, b, e);
    if (times == 2) return kinematics_range<true, 2>(r, prefac, b, e);
    return sum ? kinematics_range<true, 1>(r, prefac, b, e)
               : kinematics_range<false, 1>(r, prefac, b, e);
  }

  // Sum of n values in four W-wide partial sums (order irrelevant: only finiteness is used;
  // independent accumulators so that the adds are not one latency-bound chain).
  static void partial_sum(const double* p, int n, T* acc) {
    int i = 0;
    for (; i + 4 * W <= n; i += 4 * W)
      for (int a = 0; a < 4; ++a) acc[a] = acc[a] + I::load(p + i + a * W);
    for (; i + W <= n; i += W) acc[0] = acc[0] + I::load(p + i);
    for (; i < n; ++i) acc[1][0] += p[i];
  }
  static bool state_sum_finite(const RodKernelView& r) {
    T acc[4] = {I::set1(0.0), I::set1(0.0), I::set1(0.0), I::set1(0.0)};
    partial_sum(r.x, 3 * (r.ne + 1), acc);
    partial_sum(r.v, 3 * (r.ne + 1), acc);
    partial_sum(r.w, 3 * r.ne, acc);
    const T t = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    double s = 0.0;
    for (int l = 0; l < W; ++l) s += t[l];
    return __builtin_isfinite(s);
  }

  // v ← v·f: one factor for all nodes (f = nullptr) or per node (f has nn entries, applied to each
  // of the three component rows); the damper's translational part.
  static void scale_velocity(const RodKernelView& r, const double* f, double uniform) {
    const int nn = r.ne + 1;
    if (!f) {
      const int n3 = 3 * nn;
      int i = 0;
      for (; i + W <= n3; i += W) I::store(r.v + i, I::load(r.v + i) * uniform);
      for (; i < n3; ++i) r.v[i] *= uniform;
      return;
    }
    for (int c = 0; c < 3; ++c) {
      double* vr = r.v + c * nn;
      int i = 0;
      for (; i + W <= nn; i += W) I::store(vr + i, I::load(vr + i) * I::load(f + i));
      for (; i < nn; ++i) vr[i] *= f[i];
    }
  }

  // c^e = c·exp((e − 1) log c) as damper.cpp pow_near_one per lane: detail/rod_series.hpp exp_small where
  // |y| < 0.02 (the usual case, the whole block), exp_mid blended in where |y| < 0.1, the
  // reduced exp_wide where |y| < kExpWideLimit, pow beyond.
  static T pow_near_one(T c, T log_c, T e, unsigned valid) {
    const T y = (e - 1.0) * log_c;
    const M small = I::mand(I::lt(y, I::set1(0.02)), I::lt(I::set1(-0.02), y));
    const unsigned small_lanes = I::bits(small) & valid;
    if (small_lanes == valid) return c * series::exp_small(y);
    const M mid = I::mand(I::lt(y, I::set1(0.1)), I::lt(I::set1(-0.1), y));
    const unsigned mid_lanes = I::bits(mid) & valid;
    T f;
    if (mid_lanes == valid) {
      f = c * series::exp_mid(y);
    } else {
      f = exp_wide(c, y);
      if (mid_lanes) f = I::blend(mid, c * series::exp_mid(y), f);
    }
    if (small_lanes) f = I::blend(small, c * series::exp_small(y), f);
    const T lim = I::set1(series::kExpWideLimit);
    const unsigned bad =
        valid & ~I::bits(I::mand(I::lt(y, lim), I::lt(I::set1(-series::kExpWideLimit), y)));
    if (bad)
      for (int l = 0; l < W; ++l)
        if (bad & (1u << l)) f[l] = __builtin_pow(c[l], e[l]);
    return f;
  }
  /// c·exp(y) as damper.cpp's exp_wide branch: (c·exp(r))·2^m, where the scalar path calls
  /// std::ldexp. 2^m (|m| <= 7, exact) from its bits: m + 1.5·2^52 holds m in the low bits of
  /// its significand, so (bits − bits(1.5·2^52) + 1023) << 52 is the double 2^m (vector casts
  /// are bit reinterpretations); four integer operations instead of a chain of blends.
  static T exp_wide(T c, T y) {
    typedef long long Bits __attribute__((vector_size(sizeof(T))));
    const T m = series::round_to_integer(y * series::kInvLn2);
    const T p = c * series::exp_reduced(series::exp_wide_reduce(y, m));
    const Bits mi = (Bits)(m + 6755399441055744.0) - (Bits)I::set1(6755399441055744.0);
    return p * (T)((mi + 1023) << 52);
  }

  static void dampen_omega(double* w, const double* c, const double* log_c, const double* e,
                           int ne) {
    for (int row = 0; row < 3; ++row) {
      double* wr = w + row * ne;
      const double* cr = c + row * ne;
      const double* lr = log_c + row * ne;
      if (ne < W) {
        const T f =
            pow_near_one(ld<false>(cr, ne), ld<false>(lr, ne), ld<false>(e, ne), (1u << ne) - 1u);
        for (int l = 0; l < ne; ++l) wr[l] *= f[l];
        continue;
      }
      const int kl = ne - W;  // last block first (in place, see kinematics)
      const T last = I::load(wr + kl) *
                     pow_near_one(I::load(cr + kl), I::load(lr + kl), I::load(e + kl), kAll);
      int k = 0;
      for (; k + W <= ne; k += W)
        I::store(wr + k, I::load(wr + k) *
                             pow_near_one(I::load(cr + k), I::load(lr + k), I::load(e + k), kAll));
      if (k < ne) I::store(wr + kl, last);
    }
  }

  static constexpr KernelTable table(const char* name) {
    return KernelTable{name,
                       &internal_forces,
                       &kinematics,
                       &kinematics_checked,
                       &drift_pair_begin,
                       &drift_positions,
                       &dynamics,
                       &dampen_omega,
                       &state_sum_finite,
                       &scale_velocity,
                       &forces_part,
                       &kinematics_part,
                       &dynamics_part};
  }
};

}  // namespace
}  // namespace softkoop::rod::kernels
