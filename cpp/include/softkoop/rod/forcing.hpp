#pragma once
// External forcings (docs/theory/rod.md §7.3) and the spline muscle torques of the
// soft-arm control (§8). Forces are lab-frame nodal; torques local-frame per element.

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

/// GravityForces: F_i += m_i·g.
class GravityForces final : public Interaction {
 public:
  GravityForces(int rod, const Vec3& g) : rod_(rod), g_(g) {}
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<GravityForces>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "GravityForces"; }
  int rod() const { return rod_; }
  /// g [m/s²] (RodSystem folds a rod's lone GravityForces into its kick).
  const Vec3& gravity() const { return g_; }

 private:
  int rod_;
  Vec3 g_;
};

/// UniformForces: total force·direction spread as f/n_e per node, half at both end nodes.
class UniformForces final : public Interaction {
 public:
  UniformForces(int rod, const Vec3& total_force) : rod_(rod), f_(total_force) {}
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<UniformForces>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "UniformForces"; }

 private:
  int rod_;
  Vec3 f_;
};

/// UniformTorques: lab-frame total torque, C_k += Q_k·(T/n_e).
class UniformTorques final : public Interaction {
 public:
  UniformTorques(int rod, const Vec3& total_torque) : rod_(rod), T_(total_torque) {}
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<UniformTorques>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "UniformTorques"; }
  bool writes_forces() const override { return false; }

 private:
  int rod_;
  Vec3 T_;
};

/// EndpointForces: F_0 += f_s·min(1, t/T), F_last += f_e·min(1, t/T). ramp_up_time > 0.
class EndpointForces final : public Interaction {
 public:
  EndpointForces(int rod, const Vec3& start_force, const Vec3& end_force, double ramp_up_time);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<EndpointForces>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "EndpointForces"; }

 private:
  int rod_;
  Vec3 fs_, fe_;
  double ramp_;
};

/// PyElastica MuscleTorques (travelling wave with optional clamped cubic B-spline envelope).
/// `beta` holds the envelope β(s_k) already evaluated at s_k = cumsum(l̂)/L (the Python layer
/// evaluates the B-spline with scipy, exactly as PyElastica does).
class MuscleTorques final : public Interaction {
 public:
  MuscleTorques(int rod, const VecX& beta, const VecX& s, double period, double wave_number,
                double phase_shift, const Vec3& direction, double ramp_up_time);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<MuscleTorques>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "MuscleTorques"; }
  bool writes_forces() const override { return false; }

 private:
  int rod_;
  // Per element in reverse order (index n_e − 1 − k holds element k's value): the torque of
  // element k is the wave's value at element n_e − 1 − k, so apply() reads them forward.
  VecX beta_, s_, mag_;
  VecX cos_ks_, sin_ks_;  // cos(k s), sin(k s) (constant)
  double omega_, k_, phi_, ramp_;
  Vec3 dir_;
};

/// Not-a-knot cubic interpolating spline (scipy.interpolate.make_interp_spline, k = 3, default
/// boundary conditions) through strictly increasing abscissae X (size >= 4).
class NotAKnotSpline {
 public:
  NotAKnotSpline() = default;
  /// Refit through (X, Y). Allocation-free after the first fit with the same size.
  void fit(const VecX& X, const VecX& Y);
  /// Evaluate at s (the end pieces extrapolate).
  double operator()(double s) const;

 private:
  VecX X_, M_;  // abscissae and second derivatives at the knots
  VecX Y_;
  MatX A_;
  VecX rhs_;
};

/// Spline muscle torques of Elastica-RL-control (`MuscleTorquesWithVaryingBetaSplines`, §8):
/// Where the spline muscle profile is evaluated along the rod.
///  * Current: at the cumulative *current* element lengths, re-evaluated whenever an input
///    changes (Elastica-RL's semantics). The torque then depends on the stretch at the instant
///    of the change, so the plant is not a smooth function of the inputs.
///  * Material: at the cumulative *rest* lengths (material coordinate), as PyElastica's core
///    MuscleTorques does: the torque is a fixed linear map of the spline values, memoryless.
enum class MuscleProfile { Current, Material };

/// N control values (the inputs, usually in [−1, 1]) at X_j = j·L/(N+1), zero at both ends,
/// rate-limited by max_rate per call (∞ = jump), not-a-knot cubic spline evaluated, when the
/// inputs change, at the arclength s_k of element k's end chosen by ``profile``;
/// C_ext[component, k] += scale·spline(s_k).
class SplineMuscleTorques final : public Interaction {
 public:
  SplineMuscleTorques(int rod, int n_control_points, double base_length, double torque_scale,
                      int component, double max_rate, int n_elems,
                      MuscleProfile profile = MuscleProfile::Current);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<SplineMuscleTorques>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  int n_inputs() const override { return n_; }
  void set_inputs(const double* u) override;
  void reset() override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "SplineMuscleTorques"; }
  bool writes_forces() const override { return false; }
  const VecX& torque_profile() const { return torque_; }
  MuscleProfile profile() const { return profile_; }

 private:
  int rod_, n_, component_;
  double scale_, max_rate_;
  MuscleProfile profile_;
  VecX X_, Y_, target_, torque_;
  NotAKnotSpline spline_;
  bool first_ = true;
};

/// Actuated uniform force: UniformForces with total force = scale·u·direction (one input).
/// Used for the per-rod out-of-plane inputs of the grids (docs/theory/rod.md §7.2).
class ActuatedUniformForce final : public Interaction {
 public:
  ActuatedUniformForce(int rod, const Vec3& direction, double scale)
      : rod_(rod), dir_(direction), scale_(scale) {}
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<ActuatedUniformForce>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  int n_inputs() const override { return 1; }
  void set_inputs(const double* u) override { u_ = u[0]; }
  void reset() override { u_ = 0.0; }
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "ActuatedUniformForce"; }

 private:
  int rod_;
  Vec3 dir_;
  double scale_, u_ = 0.0;
};

}  // namespace softkoop::rod
