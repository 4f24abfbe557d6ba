#pragma once
// AnalyticalLinearDamper of PyElastica 1.0.0 (theory/rod.md §4.2): exact exponential decay of the rates,
// applied after the kick and the constraints' rates. The factors depend on dt, so the damper
// is built for one time step and refuses to run at another.

#include <memory>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

enum class DampingProtocol {
  DampingConstant,  ///< legacy `damping_constant=γ`: v·e^{−γdt}, ω·[e^{−γ dt m_e J⁻¹_ii}]^{e}
  Uniform,          ///< `uniform_damping_constant=γ`: v, ω ·e^{−γdt}
  Physical,  ///< `translational/rotational_damping_constant`: v·e^{−γt dt/m}, ω·[e^{−γr dt J⁻¹_ii}]^{e}
};

class AnalyticalLinearDamper final : public Damper {
 public:
  /// gamma2 is only used by the Physical protocol (rotational constant). dt [s] must be the
  /// step the system runs with.
  AnalyticalLinearDamper(const Rod& rod, DampingProtocol protocol, double gamma, double gamma2,
                         double dt);
  std::unique_ptr<Damper> clone() const override {
    return std::make_unique<AnalyticalLinearDamper>(*this);
  }
  void dampen_rates(Rod& rod) override;
  double time_step() const { return dt_; }
  /// The factors as a KickDamping (DampingConstant and Physical protocols; false otherwise),
  /// so that RodSystem can fold this damper into the kick of its rod.
  bool kick_damping(kernels::KickDamping& out) const;
  /// Add the continuous decay rates [1/s] whose exact solution over time_step() these factors
  /// are: dv/dt = −c_v v per node (cv, n_nodes), dω/dt = −(c_ω + e·c_ωe) ω per element and
  /// local component (cw, cw_e, 3 x n_elems; e the dilatation). For the implicit stepper.
  void add_decay_rates(const Rod& rod, VecX& cv, Field3& cw, Field3& cw_e) const;

 private:
  DampingProtocol protocol_;
  double dt_;
  VecX trans_;      // per node (Physical) or single value (others)
  Field3 rot_;      // per element and component (DampingConstant, Physical), rod layout
  Field3 rot_log_;  // log of rot_ (for the stretch exponent)
  double uniform_ = 1.0;
  bool rot_rows01_equal_ = false;  // rows 0 and 1 of rot_ and rot_log_ bit-identical (I1 = I2)
};

}  // namespace softkoop::rod
