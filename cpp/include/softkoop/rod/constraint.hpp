#pragma once
// Boundary conditions (theory/rod.md §6; PyElastica 1.0.0 boundary_conditions.py). The fixed values are
// copies of the state when the constraint is attached (PyElastica copies at finalize; our
// systems attach constraints to the initial state, which is the same thing).

#include <array>
#include <memory>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

/// OneEndFixedBC: x_0, Q_0 restored; v_0, ω_0 zeroed. Always node 0 / element 0 (1.0.0 gotcha).
class OneEndFixedBC final : public Constraint {
 public:
  explicit OneEndFixedBC(const Rod& rod) : x0_(rod.position.col(0)), Q0_(rod.director_at(0)) {}
  OneEndFixedBC(const Vec3& x0, const Mat3R& Q0) : x0_(x0), Q0_(Q0) {}
  std::unique_ptr<Constraint> clone() const override {
    return std::make_unique<OneEndFixedBC>(*this);
  }
  void constrain_values(Rod& rod, double) override {
    rod.position.col(0) = x0_;
    rod.director_at(0) = Q0_;
  }
  void constrain_rates(Rod& rod, double) override {
    rod.velocity.col(0).setZero();
    rod.omega.col(0).setZero();
  }
  bool rates_commute_with_scaling() const override { return true; }
  bool overwrites_directors_only() const override { return true; }

 private:
  Vec3 x0_;
  Mat3R Q0_;
};

/// GeneralConstraint / FixedConstraint: masked lab components of x restored and of v zeroed at
/// the given nodes; masked lab components of ω zeroed at the given elements. FixedConstraint
/// (all masks true) also restores the directors of the given elements.
class GeneralConstraint final : public Constraint {
 public:
  GeneralConstraint(const Rod& rod, std::vector<int> nodes, std::vector<int> elems,
                    std::array<bool, 3> translational, std::array<bool, 3> rotational,
                    bool restore_directors);
  std::unique_ptr<Constraint> clone() const override {
    return std::make_unique<GeneralConstraint>(*this);
  }
  void constrain_values(Rod& rod, double) override;
  void constrain_rates(Rod& rod, double) override;
  /// Translational masks act per lab component; ω is only left alone or zeroed (FixedConstraint).
  bool rates_commute_with_scaling() const override {
    return elems_.empty() || (all_rotational_ && restore_directors_);
  }
  bool overwrites_directors_only() const override { return true; }

 private:
  std::vector<int> nodes_, elems_;
  std::vector<Vec3> x0_;
  std::vector<Mat3R> Q0_;
  Vec3 tsel_, rsel_;  // 1.0 where constrained
  bool restore_directors_, all_translational_, all_rotational_;
};

}  // namespace softkoop::rod
