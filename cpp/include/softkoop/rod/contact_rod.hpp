#pragma once
// Rod–rod and rod self-contact, with the semantics and floating-point order of PyElastica
// 1.0.0's `RodRodContact` and `RodSelfContact` (elastica/_contact_functions.py).
//
// Each element is a cylinder around its centreline segment (start node x_k, edge l_k·t_k,
// radius r_k = sqrt(V_k / l_k / π)). For every pair of elements closer than r_i + r_j + 1e-5 m
// (shortest distance between the segments, `segment_distance`), a spring k·γ and a damper
// ν·(v̄_i − v̄_j)·d̂ on the overlap γ = r_i + r_j − |d| act along d̂ (halved, and only where
// γ > 0); rod–rod contact also cancels the part of the two elements' force difference that
// pushes them together. The force goes to the element's two nodes (weights 2/3, 4/3 at the
// rod ends, as PyElastica distributes it). Pairs are visited in PyElastica's order, each one
// seeing the forces added by the previous ones.

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

namespace detail {
/// A conservative test that two elements are too far apart to touch: any point of edge k lies
/// within l_k/2 of its midpoint m_k (|e_k| <= l_k), so the segments are more than
/// |m_i − m_j| − l_i/2 − l_j/2 apart; when that exceeds r_i + r_j + 1e-5 by a margin of 1e-9 m
/// (far above the rounding of the segment distance), the pair's full test would reject it too.
/// Degenerate edges (|e|² not a normal number) and non-finite values never count as far.
struct FarPairBound {
  std::vector<double> mid_x, mid_y, mid_z, reach;  // per element; reach = 1e-5 + 1e-9 + l/2 + r
  std::vector<char> edge_ok;
  /// Refresh from r's current geometry (allocates only when the element count changes).
  void update(const Rod& r);
  bool far(int i, const FarPairBound& other, int j) const {
    if (!edge_ok[i] || !other.edge_ok[j]) return false;
    const double dx = mid_x[i] - other.mid_x[j], dy = mid_y[i] - other.mid_y[j],
                 dz = mid_z[i] - other.mid_z[j];
    const double d = reach[i] + other.reach[j];
    return dx * dx + dy * dy + dz * dz > d * d * (1.0 + 1e-12);
  }
};
}  // namespace detail

/// RodRodContact between two distinct rods; k [N/m] >= 0, nu [N·s/m] >= 0.
class RodRodContact final : public Interaction {
 public:
  RodRodContact(int rod_one, int rod_two, double k, double nu);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<RodRodContact>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {one_, two_}; }
  std::string name() const override { return "RodRodContact"; }
  bool reads_workspace() const override { return true; }

 private:
  int one_, two_;
  double k_, nu_;
  detail::FarPairBound far_one_, far_two_;
};

/// RodSelfContact of one rod (elements farther apart than its radius along the rod).
class RodSelfContact final : public Interaction {
 public:
  RodSelfContact(int rod, double k, double nu);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<RodSelfContact>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "RodSelfContact"; }
  bool reads_workspace() const override { return true; }

 private:
  int rod_;
  double k_, nu_;
  detail::FarPairBound far_;
};

}  // namespace softkoop::rod
