#pragma once
// Joints between two rods (docs/theory/rod.md §7.1, PyElastica 1.0.0 joint.py).
// A connection index selects node `i` (force) and element `i` (torque); −1 is the rod's end
// (last node / last element), 0 its start. Indices are resolved at construction.

#include <memory>
#include <string>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

/// Where a joint attaches: rod index, node index and element index (already resolved).
struct JointEnd {
  int rod = 0;
  int node = 0;
  int elem = 0;
};

/// Resolve a PyElastica-style connection index against a rod (−1 = end). Throws
/// InvalidArgument naming `what` if out of range.
JointEnd resolve_joint_end(const std::vector<Rod>& rods, int rod, int index,
                           const std::string& what);

/// FreeJoint(k, nu): F = k·(x2 − x1) + nu·(v2 − v1); rod 1 += F, rod 2 −= F. No torque.
class FreeJoint : public Interaction {
 public:
  FreeJoint(JointEnd a, JointEnd b, double k, double nu);
  std::unique_ptr<Interaction> clone() const override { return std::make_unique<FreeJoint>(*this); }
  void apply(std::vector<Rod>& rods, double time) override { apply_force(rods); }
  std::vector<int> rods() const override { return {a_.rod, b_.rod}; }
  double stiffness_omega2(const std::vector<Rod>& rods) const override;
  std::string name() const override { return "FreeJoint"; }
  const JointEnd& first() const { return a_; }
  const JointEnd& second() const { return b_; }

 protected:
  void apply_force(std::vector<Rod>& rods) const;
  JointEnd a_, b_;
  double k_, nu_;
};

/// HingeJoint(k, nu, kt, n̂): FreeJoint force plus T = kt·(t2 × (−(t2·n̂)n̂)), n̂ fixed in the lab.
class HingeJoint final : public FreeJoint {
 public:
  HingeJoint(JointEnd a, JointEnd b, double k, double nu, double kt, const Vec3& normal);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<HingeJoint>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  double stiffness_omega2(const std::vector<Rod>& rods) const override;
  std::string name() const override { return "HingeJoint"; }

 private:
  double kt_;
  Vec3 normal_;
};

/// FixedJoint(k, nu, kt, nut, R*): FreeJoint force plus a restoring torque toward the rest
/// relative rotation R* = C1·C2ᵀ (see rest_rotation()).
class FixedJoint final : public FreeJoint {
 public:
  FixedJoint(JointEnd a, JointEnd b, double k, double nu, double kt, double nut,
             const Mat3R& rest_rotation);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<FixedJoint>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  double stiffness_omega2(const std::vector<Rod>& rods) const override;
  std::string name() const override { return "FixedJoint"; }

 private:
  double kt_, nut_;
  Mat3R rest_;
};

/// PyElastica `get_relative_rotation_two_systems`: C1·C2ᵀ of the current frames.
Mat3R relative_rotation(const std::vector<Rod>& rods, const JointEnd& a, const JointEnd& b);

}  // namespace softkoop::rod
