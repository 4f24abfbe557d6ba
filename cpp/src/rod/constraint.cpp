// Boundary conditions (docs/theory/rod.md §6), PyElastica 1.0.0 float order.
#include "softkoop/rod/constraint.hpp"

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

GeneralConstraint::GeneralConstraint(const Rod& rod, std::vector<int> nodes, std::vector<int> elems,
                                     std::array<bool, 3> tsel, std::array<bool, 3> rsel,
                                     bool restore_directors)
    : nodes_(std::move(nodes)), elems_(std::move(elems)), restore_directors_(restore_directors) {
  for (int& i : nodes_) {
    if (i < 0) i += rod.n_nodes();
    require(i >= 0 && i < rod.n_nodes(), "constrained_position_idx: node index out of range [0, " +
                                             std::to_string(rod.n_nodes()) + ")");
    x0_.push_back(rod.position.col(i));
  }
  for (int& k : elems_) {
    if (k < 0) k += rod.n_elems;
    require(k >= 0 && k < rod.n_elems, "constrained_director_idx: element index out of range [0, " +
                                           std::to_string(rod.n_elems) + ")");
    Q0_.push_back(rod.director_at(k));
  }
  for (int c = 0; c < 3; ++c) {
    tsel_[c] = tsel[c] ? 1.0 : 0.0;
    rsel_[c] = rsel[c] ? 1.0 : 0.0;
  }
  all_translational_ = tsel[0] && tsel[1] && tsel[2];
  all_rotational_ = rsel[0] && rsel[1] && rsel[2];
}

void GeneralConstraint::constrain_values(Rod& rod, double) {
  for (size_t i = 0; i < nodes_.size(); ++i) {
    auto x = rod.position.col(nodes_[i]);
    if (all_translational_) {
      x = x0_[i];
    } else {
      for (int c = 0; c < 3; ++c) x[c] = (1.0 - tsel_[c]) * x[c] + tsel_[c] * x0_[i][c];
    }
  }
  if (restore_directors_)
    for (size_t i = 0; i < elems_.size(); ++i) rod.director_at(elems_[i]) = Q0_[i];
}

void GeneralConstraint::constrain_rates(Rod& rod, double) {
  for (int n : nodes_) {
    auto v = rod.velocity.col(n);
    if (all_translational_) {
      v.setZero();
    } else {
      for (int c = 0; c < 3; ++c) v[c] = (1.0 - tsel_[c]) * v[c];
    }
  }
  for (int k : elems_) {
    if (all_rotational_ && restore_directors_) {
      rod.omega.col(k).setZero();
      continue;
    }
    const Mat3R Q = rod.director_at(k);
    Vec3 lab = matTvec(Q, rod.omega.col(k));
    for (int c = 0; c < 3; ++c) lab[c] = (1.0 - rsel_[c]) * lab[c];
    rod.omega.col(k) = matvec(Q, lab);
  }
}

}  // namespace softkoop::rod
