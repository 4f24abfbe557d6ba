// The rod engine's hot loops vectorised across elements, written once for an ISA traits class
// `I` (W lanes of double) and compiled per ISA by rod_kernels_avx2.cpp / rod_kernels_avx512.cpp.
//
// Exactness: every lane performs the scalar reference's IEEE operations (rod.cpp
// internal_forces_and_torques_diagonal, kernels.hpp rotate_in_place / inv_rotate, damper.cpp
// pow_near_one, Rod::update_dynamics) in the same order; the units disable FP contraction
// (`#pragma GCC optimize("fp-contract=off")`) and use no FMA, so results are bit-identical to
// the scalar path. Branches of the scalar code become both-sides-and-blend (series selection,
// with a fast path when every lane takes the short series) or a per-lane scalar fallback
// (large rotation angles, acos/pow ranges), again bit-identical.
//
// Layout: the director blocks and 3-vectors stay interleaved in the Rod (the public layout);
// a block of W elements is transposed into registers (I::load3/load9, store3/store9), and
// results needed by a later sweep (directors, lengths, Qᵀn/e, couples, partial torques) go to
// a structure-of-arrays scratch so that the Voronoi and stencil sweeps use contiguous loads.
//
// Included only by the ISA units, after <immintrin.h> and <cmath>, inside their target pragma;
// everything here has internal linkage.

namespace softkoop::rod::kernels {
namespace {

template <class I>
struct RodKernels {
  using T = typename I::T;
  using M = typename I::M;
  static constexpr int W = I::W;
  static constexpr unsigned kAll = (1u << W) - 1u;

  template <bool Full>
  static T gat(const double* p, int stride, int n) {
    return I::template gather<Full>(p, stride, n);
  }
  template <bool Full>
  static void sca(double* p, int stride, int n, T a) {
    for (int i = 0; i < W; ++i)
      if (Full || i < n) p[i * stride] = a[i];
  }
  // Three interleaved components (x, y, z of W consecutive nodes/elements starting at p).
  template <bool Full>
  static void ld3(const double* p, int n, T* out) {
    I::template load3<Full>(p, n, out);
  }
  template <bool Full>
  static void st3(double* p, int n, T a, T b, T c) {
    const T v[3] = {a, b, c};
    I::template store3<Full>(p, n, v);
  }
  static unsigned valid_bits(bool full, int n) { return full ? kAll : (1u << n) - 1u; }

  // ---------------------------------------------------------------- internal forces
  // Element sweep: §3.1 geometry, §3.3 σ, §4 n, Qᵀn/e, ė (§3.2) and the shear, lagrangian and
  // unsteady torque terms.
  template <bool Full>
  static void element_block(const RodKernelView& r, int k, int n) {
    const int P = r.soa_stride;
    double* soa = r.soa;
    T X0[3], X1[3];
    ld3<Full>(r.x + 3 * k, n, X0);
    ld3<Full>(r.x + 3 * k + 3, n, X1);
    const T x00 = X0[0], x01 = X0[1], x02 = X0[2], x10 = X1[0], x11 = X1[1], x12 = X1[2];
    const T d0 = x10 - x00, d1 = x11 - x01, d2 = x12 - x02;
    const T l = I::sqrt(d0 * d0 + d1 * d1 + d2 * d2) + 1e-14;
    sca<Full>(r.len + k, 1, n, l);
    I::store(soa + kLen * P + k, l);
    const T il = 1.0 / l;
    const T t0 = d0 * il, t1 = d1 * il, t2 = d2 * il;
    st3<Full>(r.tan + 3 * k, n, t0, t1, t2);
    const T irl = gat<Full>(r.irl + k, 1, n);
    const T e = l * irl;
    sca<Full>(r.dil + k, 1, n, e);
    T q[9];
    I::template load9<Full>(r.Q + 9 * k, n, q);
    for (int j = 0; j < 9; ++j) I::store(soa + (kQ + j) * P + k, q[j]);
    const T qt0 = q[0] * t0 + q[1] * t1 + q[2] * t2;
    const T qt1 = q[3] * t0 + q[4] * t1 + q[5] * t2;
    const T qt2 = q[6] * t0 + q[7] * t1 + q[8] * t2;
    st3<Full>(r.qt + 3 * k, n, qt0, qt1, qt2);
    const T sg0 = e * qt0, sg1 = e * qt1, sg2 = e * qt2 - 1.0;
    st3<Full>(r.sig + 3 * k, n, sg0, sg1, sg2);
    T Sk[3], s0k[3];
    ld3<Full>(r.S + 3 * k, n, Sk);
    ld3<Full>(r.s0 + 3 * k, n, s0k);
    const T n0 = Sk[0] * (sg0 - s0k[0]);
    const T n1 = Sk[1] * (sg1 - s0k[1]);
    const T n2 = Sk[2] * (sg2 - s0k[2]);
    st3<Full>(r.nst + 3 * k, n, n0, n1, n2);
    const T inv_e = 1.0 / e;
    I::store(soa + kSe * P + k, (q[0] * n0 + q[3] * n1 + q[6] * n2) * inv_e);
    I::store(soa + (kSe + 1) * P + k, (q[1] * n0 + q[4] * n1 + q[7] * n2) * inv_e);
    I::store(soa + (kSe + 2) * P + k, (q[2] * n0 + q[5] * n1 + q[8] * n2) * inv_e);
    T V0[3], V1[3];
    ld3<Full>(r.v + 3 * k, n, V0);
    ld3<Full>(r.v + 3 * k + 3, n, V1);
    const T v00 = V0[0], v01 = V0[1], v02 = V0[2], v10 = V1[0], v11 = V1[1], v12 = V1[2];
    const T rv0 = x00 * v00 + x01 * v01 + x02 * v02;
    const T rv1 = x10 * v10 + x11 * v11 + x12 * v12;
    const T r0v1 = x00 * v10 + x01 * v11 + x02 * v12;
    const T r1v0 = x10 * v00 + x11 * v01 + x12 * v02;
    const T edot = (rv0 + rv1 - r0v1 - r1v0) / l * irl;
    sca<Full>(r.drate + k, 1, n, edot);
    T Wk[3], Jk[3];
    ld3<Full>(r.w + 3 * k, n, Wk);
    ld3<Full>(r.J + 3 * k, n, Jk);
    const T w0 = Wk[0], w1 = Wk[1], w2 = Wk[2];
    const T jw0 = (Jk[0] * w0) * inv_e;
    const T jw1 = (Jk[1] * w1) * inv_e;
    const T jw2 = (Jk[2] * w2) * inv_e;
    const T us = edot * inv_e;
    const T rl = gat<Full>(r.rl + k, 1, n);
    I::store(soa + kTp * P + k, ((qt1 * n2 - qt2 * n1) * rl + (jw1 * w2 - jw2 * w1)) + jw0 * us);
    I::store(soa + (kTp + 1) * P + k, ((qt2 * n0 - qt0 * n2) * rl + (jw2 * w0 - jw0 * w2)) + jw1 * us);
    I::store(soa + (kTp + 2) * P + k, ((qt0 * n1 - qt1 * n0) * rl + (jw0 * w1 - jw1 * w0)) + jw2 * us);
  }

  // Voronoi sweep: ε, κ = log map of (Q_j, Q_{j+1}) / D̂ (§3.4), m_c = B(κ − κ⁰), m/ε³ and
  // (κ×m)D̂/ε³. θ/sin θ as in kernels.hpp inv_rotate: both series evaluated and blended, acos/sin
  // for the lanes outside their range.
  template <bool Full>
  static void voronoi_block(const RodKernelView& r, int j, int n) {
    const int P = r.soa_stride;
    const double* soa = r.soa;
    T a[9], b[9];
    for (int c = 0; c < 9; ++c) {
      a[c] = I::load(soa + (kQ + c) * P + j);
      b[c] = I::load(soa + (kQ + c) * P + j + 1);
    }
    const T irv = gat<Full>(r.irv + j, 1, n);
    const T ev = 0.5 * (I::load(soa + kLen * P + j + 1) + I::load(soa + kLen * P + j)) * irv;
    sca<Full>(r.vdil + j, 1, n, ev);
    auto dot = [&](int p, int s) { return b[3 * p] * a[3 * s] + b[3 * p + 1] * a[3 * s + 1] + b[3 * p + 2] * a[3 * s + 2]; };
    const T wv0 = dot(2, 1) - dot(1, 2);
    const T wv1 = dot(0, 2) - dot(2, 0);
    const T wv2 = dot(1, 0) - dot(0, 1);
    T trace = (dot(0, 0) + dot(1, 1)) + dot(2, 2);
    trace = I::blend(I::lt(I::set1(3.0), trace), I::set1(3.0), trace);    // std::min(trace, 3.0)
    trace = I::blend(I::lt(trace, I::set1(-1.0)), I::set1(-1.0), trace);  // std::max(trace, -1.0)
    const T u = 1.0 - (0.5 * trace - 0.5);
    const T z = 0.5 * u;
    const T Ss = 1.0 + z * (1.0 / 6.0 + z * (3.0 / 40.0 + z * (5.0 / 112.0 + z * (35.0 / 1152.0 + z * (63.0 / 2816.0)))));
    const T Ps = 1.0 + z * (0.5 + z * (3.0 / 8.0 + z * (5.0 / 16.0 + z * (35.0 / 128.0 + z * (63.0 / 256.0)))));
    const unsigned valid = valid_bits(Full, n);
    const unsigned short_lanes = I::bits(I::lt(u, I::set1(1e-3)));
    T ratio;
    if ((short_lanes & valid) == valid) {  // nearly straight everywhere (e.g. the grids)
      ratio = Ss * Ps;
    } else {
      T s = I::set1(8388608.0 / 35102025.0);
      s = 4194304.0 / 16900975.0 + z * s;
      s = 524288.0 / 2028117.0 + z * s;
      s = 262144.0 / 969969.0 + z * s;
      s = 65536.0 / 230945.0 + z * s;
      s = 32768.0 / 109395.0 + z * s;
      s = 2048.0 / 6435.0 + z * s;
      s = 1024.0 / 3003.0 + z * s;
      s = 256.0 / 693.0 + z * s;
      s = 128.0 / 315.0 + z * s;
      s = 16.0 / 35.0 + z * s;
      s = 8.0 / 15.0 + z * s;
      s = 2.0 / 3.0 + z * s;
      ratio = I::blend(I::lt(u, I::set1(1e-3)), Ss * Ps, 1.0 + z * s);
      const unsigned bad = valid & ~I::bits(I::lt(u, I::set1(0.1)));
      if (bad) {
        for (int i = 0; i < W; ++i)
          if (bad & (1u << i)) {
            const double theta = __builtin_acos(0.5 * trace[i] - 0.5) + 1e-14;
            ratio[i] = theta / __builtin_sin(theta);
          }
      }
    }
    const T h = -0.5 * ratio;
    const T kp0 = (wv0 * h) * irv, kp1 = (wv1 * h) * irv, kp2 = (wv2 * h) * irv;
    st3<Full>(r.kap + 3 * j, n, kp0, kp1, kp2);
    T Bj[3], k0j[3];
    ld3<Full>(r.B + 3 * j, n, Bj);
    ld3<Full>(r.k0 + 3 * j, n, k0j);
    const T m0 = Bj[0] * (kp0 - k0j[0]);
    const T m1 = Bj[1] * (kp1 - k0j[1]);
    const T m2 = Bj[2] * (kp2 - k0j[2]);
    st3<Full>(r.mc + 3 * j, n, m0, m1, m2);
    const T inv_cube = 1.0 / (ev * ev * ev);
    double* so = r.soa;
    I::store(so + kSv * P + j, m0 * inv_cube);
    I::store(so + (kSv + 1) * P + j, m1 * inv_cube);
    I::store(so + (kSv + 2) * P + j, m2 * inv_cube);
    const T rv = gat<Full>(r.rv + j, 1, n);
    I::store(so + kSv3 * P + j, ((kp1 * m2 - kp2 * m1) * rv) * inv_cube);
    I::store(so + (kSv3 + 1) * P + j, ((kp2 * m0 - kp0 * m2) * rv) * inv_cube);
    I::store(so + (kSv3 + 2) * P + j, ((kp0 * m1 - kp1 * m0) * rv) * inv_cube);
  }

  // Stencils: F = Δʰ[Qᵀn/e] on the interior nodes, total torque = bend_twist_2D +
  // bend_twist_3D + (shear + lagrangian + unsteady) on the interior elements.
  template <bool Full>
  static void node_block(const RodKernelView& r, int i, int n) {
    const int P = r.soa_stride;
    const double* soa = r.soa;
    T f[3];
    for (int c = 0; c < 3; ++c) {
      const double* se = soa + (kSe + c) * P;
      f[c] = I::load(se + i) - I::load(se + i - 1);
    }
    st3<Full>(r.F + 3 * i, n, f[0], f[1], f[2]);
  }
  template <bool Full>
  static void torque_block(const RodKernelView& r, int k, int n) {
    const int P = r.soa_stride;
    const double* soa = r.soa;
    T t[3];
    for (int c = 0; c < 3; ++c) {
      const double* sv = soa + (kSv + c) * P;
      const double* sv3 = soa + (kSv3 + c) * P;
      const double* tp = soa + (kTp + c) * P;
      t[c] = ((I::load(sv + k) - I::load(sv + k - 1)) + 0.5 * (I::load(sv3 + k) + I::load(sv3 + k - 1))) +
             I::load(tp + k);
    }
    st3<Full>(r.T + 3 * k, n, t[0], t[1], t[2]);
  }

  // Blocks of W over [begin, end) for the *pure* sweeps (outputs are a function of inputs the
  // sweep does not write): a remainder is covered by one more full block ending at `end`, which
  // recomputes a few items with identical results and avoids the slow lane-by-lane partial path.
  template <void (*Full)(const RodKernelView&, int, int), void (*Part)(const RodKernelView&, int, int)>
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
    const int ne = r.ne, nv = ne - 1, P = r.soa_stride;
    sweep<element_block<true>, element_block<false>>(r, 0, ne);
    sweep<voronoi_block<true>, voronoi_block<false>>(r, 0, nv);
    const double* soa = r.soa;
    for (int c = 0; c < 3; ++c) r.F[c] = soa[(kSe + c) * P];
    sweep<node_block<true>, node_block<false>>(r, 1, ne);
    for (int c = 0; c < 3; ++c) r.F[3 * ne + c] = -soa[(kSe + c) * P + ne - 1];
    for (int c = 0; c < 3; ++c) {
      const double* sv = soa + (kSv + c) * P;
      const double* sv3 = soa + (kSv3 + c) * P;
      const double* tp = soa + (kTp + c) * P;
      r.T[c] = ((sv[0] - 0.0) + 0.5 * sv3[0]) + tp[0];
      r.T[3 * (ne - 1) + c] = ((0.0 - sv[ne - 2]) + 0.5 * sv3[ne - 2]) + tp[ne - 1];
    }
    sweep<torque_block<true>, torque_block<false>>(r, 1, ne - 1);
  }

  // ---------------------------------------------------------------- kinematics
  // Small-angle Rodrigues update of kernels.hpp rotate_in_place, W elements at a time, computed
  // into `o` from the current directors. Returns false (and computes nothing) if any valid lane
  // has a large angle; such elements go to the scalar reference.
  template <bool Full>
  static bool rotate_compute(const RodKernelView& r, int k, int n, double scale, T* o) {
    T Wk[3];
    ld3<Full>(r.w + 3 * k, n, Wk);
    const T w0 = Wk[0], w1 = Wk[1], w2 = Wk[2];
    const T ww = w0 * w0 + w1 * w1 + w2 * w2;
    const double s2 = scale * scale;
    const T t = s2 * ww;
    const unsigned valid = valid_bits(Full, n);
    if ((I::bits(I::lt(t, I::set1(1e-4))) & valid) != valid) return false;
    const T sinc = scale * (1.0 + t * (-1.0 / 6.0 + t * (1.0 / 120.0 + t * (-1.0 / 5040.0))));
    const T cosc = s2 * (0.5 + t * (-1.0 / 24.0 + t * (1.0 / 720.0 + t * (-1.0 / 40320.0))));
    const T sv0 = sinc * w0, sv1 = sinc * w1, sv2 = sinc * w2;
    const T c00 = cosc * w0 * w0, c11 = cosc * w1 * w1, c22 = cosc * w2 * w2;
    const T c01 = cosc * w0 * w1, c02 = cosc * w0 * w2, c12 = cosc * w1 * w2;
    const T r00 = 1.0 - (c11 + c22), r11 = 1.0 - (c00 + c22), r22 = 1.0 - (c00 + c11);
    const T r01 = sv2 + c01, r10 = -sv2 + c01;
    const T r02 = -sv1 + c02, r20 = sv1 + c02;
    const T r12 = sv0 + c12, r21 = -sv0 + c12;
    T q[9];
    I::template load9<Full>(r.Q + 9 * k, n, q);
    for (int j = 0; j < 3; ++j) {
      const T a = q[j], b = q[3 + j], c = q[6 + j];
      o[j] = r00 * a + r01 * b + r02 * c;
      o[3 + j] = r10 * a + r11 * b + r12 * c;
      o[6 + j] = r20 * a + r21 * b + r22 * c;
    }
    return true;
  }

  static void rotate_scalar_range(const RodKernelView& r, int begin, int end, double scale) {
    for (int k = begin; k < end; ++k) r.rotate_scalar(r.Q + 9 * k, scale, r.w + 3 * k);
  }

  static void kinematics(const RodKernelView& r, double prefac) {
    const int n3 = 3 * (r.ne + 1), ne = r.ne;
    int i = 0;
    for (; i + W <= n3; i += W) I::store(r.x + i, I::load(r.x + i) + prefac * I::load(r.v + i));
    for (; i < n3; ++i) r.x[i] += prefac * r.v[i];
    T o[9];
    if (ne < W) {
      if (rotate_compute<false>(r, 0, ne, prefac, o))
        I::template store9<false>(r.Q, ne, o);
      else
        rotate_scalar_range(r, 0, ne, prefac);
      return;
    }
    // The update is in place, so a remainder cannot simply be recomputed by an overlapping
    // block afterwards. Instead the last full block [ne − W, ne) is computed first, from the
    // unrotated directors, and stored at the end: the lanes it shares with the previous block
    // get the very same values again (each lane is a pure function of its own inputs).
    T last[9];
    const int kl = ne - W;
    const bool tail = ne % W != 0;
    const bool tail_small = tail && rotate_compute<true>(r, kl, W, prefac, last);
    int k = 0;
    for (; k + W <= ne; k += W) {
      if (rotate_compute<true>(r, k, W, prefac, o))
        I::template store9<true>(r.Q + 9 * k, W, o);
      else
        rotate_scalar_range(r, k, k + W, prefac);
    }
    if (tail) {
      if (tail_small)
        I::template store9<true>(r.Q + 9 * kl, W, last);
      else
        rotate_scalar_range(r, k, ne, prefac);
    }
  }

  static void dynamics(const RodKernelView& r, double dt) {
    // Flat 3·N loops in chunks of 3W values (W nodes/elements): the per-node factor is one
    // contiguous W-load expanded to the three chunks (I::expand3), lane l of chunk m holding
    // a[(W·m + l)/3].
    const int nn = r.ne + 1, ne = r.ne;
    int k = 0;
    for (; k + W <= nn; k += W) {
      T f[3];
      I::expand3(r.inv_mass + k, f);
      for (int m = 0; m < 3; ++m) {
        const int i = 3 * k + W * m;
        const T a = (I::load(r.F + i) + I::load(r.Fext + i)) * f[m];
        I::store(r.acc + i, a);
        I::store(r.v + i, I::load(r.v + i) + dt * a);
      }
    }
    for (int i = 3 * k; i < 3 * nn; ++i) {
      const double a = (r.F[i] + r.Fext[i]) * r.inv_mass[i / 3];
      r.acc[i] = a;
      r.v[i] += dt * a;
    }
    k = 0;
    for (; k + W <= ne; k += W) {
      T f[3];
      I::expand3(r.dil + k, f);
      for (int m = 0; m < 3; ++m) {
        const int i = 3 * k + W * m;
        const T a = (I::load(r.Jinv + i) * (I::load(r.T + i) + I::load(r.Text + i))) * f[m];
        I::store(r.alpha + i, a);
        I::store(r.w + i, I::load(r.w + i) + dt * a);
      }
    }
    for (int i = 3 * k; i < 3 * ne; ++i) {
      const double a = (r.Jinv[i] * (r.T[i] + r.Text[i])) * r.dil[i / 3];
      r.alpha[i] = a;
      r.w[i] += dt * a;
    }
  }

  // c^e = c·exp((e − 1) log c) by the two series of damper.cpp pow_near_one, blended; pow for
  // lanes outside |y| < 0.1.
  static T pow_near_one(T c, T log_c, T e, unsigned valid) {
    const T y = (e - 1.0) * log_c;
    const M small = I::mand(I::lt(y, I::set1(1e-3)), I::lt(I::set1(-1e-3), y));
    const T p5 = c * (1.0 + y * (1.0 + y * (0.5 + y * (1.0 / 6.0 + y * (1.0 / 24.0 + y / 120.0)))));
    if ((I::bits(small) & valid) == valid) return p5;  // the usual case: small strains
    const M mid = I::mand(I::lt(y, I::set1(0.1)), I::lt(I::set1(-0.1), y));
    T s = I::set1(1.0 / 3628800.0);
    s = 1.0 / 362880.0 + y * s;
    s = 1.0 / 40320.0 + y * s;
    s = 1.0 / 5040.0 + y * s;
    s = 1.0 / 720.0 + y * s;
    s = 1.0 / 120.0 + y * s;
    s = 1.0 / 24.0 + y * s;
    s = 1.0 / 6.0 + y * s;
    s = 0.5 + y * s;
    s = 1.0 + y * s;
    T f = I::blend(small, p5, c * (1.0 + y * s));
    const unsigned bad = valid & ~I::bits(mid);
    if (bad)
      for (int l = 0; l < W; ++l)
        if (bad & (1u << l)) f[l] = __builtin_pow(c[l], e[l]);
    return f;
  }

  static void dampen_omega(double* w, const double* c, const double* log_c, const double* e, int ne) {
    const int e3 = 3 * ne;
    int k = 0;
    for (; k + W <= ne; k += W) {
      T f[3];
      I::expand3(e + k, f);
      for (int m = 0; m < 3; ++m) {
        const int i = 3 * k + W * m;
        I::store(w + i, I::load(w + i) * pow_near_one(I::load(c + i), I::load(log_c + i), f[m], kAll));
      }
    }
    int i = 3 * k;
    for (; i + W <= e3; i += W) {
      T ev;
      for (int l = 0; l < W; ++l) ev[l] = e[(i + l) / 3];
      I::store(w + i, I::load(w + i) * pow_near_one(I::load(c + i), I::load(log_c + i), ev, kAll));
    }
    if (i < e3) {  // tail: pad the lanes with the last valid entry
      T cv, lv, ev;
      for (int l = 0; l < W; ++l) {
        const int idx = i + l < e3 ? i + l : e3 - 1;
        cv[l] = c[idx];
        lv[l] = log_c[idx];
        ev[l] = e[idx / 3];
      }
      const T f = pow_near_one(cv, lv, ev, (1u << (e3 - i)) - 1u);
      for (int l = 0; i + l < e3; ++l) w[i + l] *= f[l];
    }
  }

  static constexpr KernelTable table(const char* name) {
    return KernelTable{name, &internal_forces, &kinematics, &dynamics, &dampen_omega};
  }
};

}  // namespace
}  // namespace softkoop::rod::kernels
