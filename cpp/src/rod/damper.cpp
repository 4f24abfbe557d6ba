// AnalyticalLinearDamper (docs/theory/rod.md §4.2), coefficients as in elastica/dissipation.py (1.0.0).
#include "softkoop/rod/damper.hpp"
#include "softkoop/detail/rod_series.hpp"

#include <cmath>
#include <cstring>

#include "rod_kernel_table.hpp"
#include "softkoop/common/checks.hpp"

// Products are fused only where written (series::fmadd): see SOFTKOOP_SCALAR_FMA_CLONES.
#pragma GCC optimize("fp-contract=off")

namespace softkoop::rod {

AnalyticalLinearDamper::AnalyticalLinearDamper(const Rod& rod, DampingProtocol protocol,
                                               double gamma, double gamma2, double dt)
    : protocol_(protocol), dt_(dt) {
  require(std::isfinite(dt) && dt > 0, "time_step: must be > 0");
  require(std::isfinite(gamma) && gamma >= 0, "damping constant: must be finite and >= 0");
  const int ne = rod.n_elems, nn = rod.n_nodes();
  switch (protocol) {
    case DampingProtocol::DampingConstant: {
      uniform_ = std::exp(-gamma * dt);
      // element mass m_e = ½(m_k + m_{k+1}), end elements get half their end-node mass extra
      VecX me(ne);
      for (int k = 0; k < ne; ++k) me[k] = 0.5 * (rod.mass[k + 1] + rod.mass[k]);
      me[0] += 0.5 * rod.mass[0];
      me[ne - 1] += 0.5 * rod.mass[nn - 1];
      rot_.resize(3, ne);
      for (int k = 0; k < ne; ++k)
        for (int c = 0; c < 3; ++c)
          rot_(c, k) = std::exp(-gamma * dt * me[k] * rod.inv_mass_moi[k](c, c));
      rot_log_ = rot_.array().log().matrix();
      break;
    }
    case DampingProtocol::Uniform: uniform_ = std::exp(-gamma * dt); break;
    case DampingProtocol::Physical: {
      require(std::isfinite(gamma2) && gamma2 >= 0,
              "rotational_damping_constant: must be finite and >= 0");
      trans_.resize(nn);
      for (int i = 0; i < nn; ++i) trans_[i] = std::exp(-gamma / rod.mass[i] * dt);
      rot_.resize(3, ne);
      for (int k = 0; k < ne; ++k)
        for (int c = 0; c < 3; ++c) rot_(c, k) = std::exp(-gamma2 * rod.inv_mass_moi[k](c, c) * dt);
      rot_log_ = rot_.array().log().matrix();
      break;
    }
  }
  // A circular cross-section has I1 = I2, so the d1 and d2 factors are the same numbers; the
  // kick then evaluates c^e once for both (KickDamping::shared01). Compared bit for bit.
  if (rot_.cols() == ne && ne > 0)
    rot_rows01_equal_ =
        std::memcmp(rot_.data(), rot_.data() + ne, sizeof(double) * ne) == 0 &&
        std::memcmp(rot_log_.data(), rot_log_.data() + ne, sizeof(double) * ne) == 0;
}

namespace {
// c^e with e ≈ 1 (the dilatation): c·exp(y), y = (e − 1)·log c, by the series of detail/rod_series.hpp
// (degree 7 for |y| < 0.02, 10 for |y| < 0.1; ≤ 1 ulp, cpp/tests/test_rod_series.cpp), by
// exp_wide's reduction for |y| < 4.5 (≤ 2 ulp), instead of std::pow (PyElastica's np.power),
// ~1e-16 relative difference; pow beyond. The vector kick
// (rod_kernels_impl.hpp pow_near_one) takes the same branches per lane. The mid range matters:
// with the arm's log c ≈ −0.2 (γ dt m_e/J = 1.27·1e-4·4/r²) strains |e − 1| > 0.1 occur, and
// pow is costly there.
inline double pow_near_one(double c, double log_c, double e) {
  const double y = (e - 1.0) * log_c;
  const double ay = std::abs(y);
  if (ay < 0.02) return c * series::exp_small(y);
  if (ay < 0.1) return c * series::exp_mid(y);
  if (ay < series::kExpWideLimit) {
    const double m = series::round_to_integer(y * series::kInvLn2);
    return (c * series::exp_reduced(series::exp_wide_reduce(y, m))) *
           std::ldexp(1.0, static_cast<int>(m));
  }
  return std::pow(c, e);
}

/// The scalar path of KernelTable::dampen_omega: ω_ck ← ω_ck·c_ck^{e_k}, rows of ne.
SOFTKOOP_SCALAR_FMA_CLONES void dampen_omega_scalar(double* w, const double* c, const double* log_c,
                                                    const double* e, int ne) {
  for (int k = 0; k < ne; ++k)
    for (int r = 0; r < 3; ++r)
      w[r * ne + k] *= pow_near_one(c[r * ne + k], log_c[r * ne + k], e[k]);
}
}  // namespace

bool AnalyticalLinearDamper::kick_damping(kernels::KickDamping& out) const {
  if (protocol_ == DampingProtocol::Uniform) return false;
  out.v_node = protocol_ == DampingProtocol::Physical ? trans_.data() : nullptr;
  out.v_uniform = uniform_;
  out.c = rot_.data();
  out.log_c = rot_log_.data();
  out.shared01 = rot_rows01_equal_;
  return true;
}

void AnalyticalLinearDamper::add_decay_rates(const Rod& rod, VecX& cv, Field3& cw,
                                             Field3& cw_e) const {
  const int ne = rod.n_elems, nn = rod.n_nodes();
  const double inv_dt = 1.0 / dt_;
  switch (protocol_) {
    case DampingProtocol::Uniform:  // v, ω · e^{−γ dt}
      cv.array() += -std::log(uniform_) * inv_dt;
      cw.array() += -std::log(uniform_) * inv_dt;
      break;
    case DampingProtocol::DampingConstant:  // v · e^{−γ dt}, ω · (e^{−γ dt m_e J⁻¹})^e
      cv.array() += -std::log(uniform_) * inv_dt;
      for (int k = 0; k < ne; ++k)
        for (int c = 0; c < 3; ++c) cw_e(c, k) += -rot_log_(c, k) * inv_dt;
      break;
    case DampingProtocol::Physical:  // v · e^{−γt dt/m}, ω · (e^{−γr dt J⁻¹})^e
      for (int i = 0; i < nn; ++i) cv[i] += -std::log(trans_[i]) * inv_dt;
      for (int k = 0; k < ne; ++k)
        for (int c = 0; c < 3; ++c) cw_e(c, k) += -rot_log_(c, k) * inv_dt;
      break;
  }
}

void AnalyticalLinearDamper::dampen_rates(Rod& rod) {
  const int ne = rod.n_elems, nn = rod.n_nodes();
  switch (protocol_) {
    case DampingProtocol::Uniform:
      rod.velocity *= uniform_;
      rod.omega *= uniform_;
      break;
    case DampingProtocol::DampingConstant:
      if (const kernels::KernelTable* t = kernels::active_table(ne)) {
        t->scale_velocity(rod.kernel_view(), nullptr, uniform_);
        t->dampen_omega(rod.omega.data(), rot_.data(), rot_log_.data(), rod.dilatation.data(), ne);
        break;
      }
      rod.velocity *= uniform_;
      dampen_omega_scalar(rod.omega.data(), rot_.data(), rot_log_.data(), rod.dilatation.data(),
                          ne);
      break;
    case DampingProtocol::Physical:
      if (const kernels::KernelTable* t = kernels::active_table(ne)) {
        t->scale_velocity(rod.kernel_view(), trans_.data(), 1.0);
        t->dampen_omega(rod.omega.data(), rot_.data(), rot_log_.data(), rod.dilatation.data(), ne);
        break;
      }
      for (int i = 0; i < nn; ++i) rod.velocity.col(i) *= trans_[i];
      dampen_omega_scalar(rod.omega.data(), rot_.data(), rot_log_.data(), rod.dilatation.data(),
                          ne);
      break;
  }
}

}  // namespace softkoop::rod
