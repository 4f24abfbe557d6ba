#pragma once
// Slender-body-theory drag of PyElastica's SlenderBodyTheory (elastica/interaction.py, 1.0.0;
// Gazzola et al., R. Soc. Open Sci. 2018, Eq. 4.13): per element
//   f_k = −4πμ l_k / ln(L / r_k) · (I − ½ t_k t_kᵀ) v̄_k,
// with L = Σ l_k, r_k = sqrt(V_k / (π l_k)), t_k the unit tangent and v̄_k the mass-weighted
// mean of the element's two node velocities; half of f_k goes to each of its nodes.

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

class SlenderBodyTheory final : public Interaction {
 public:
  /// dynamic_viscosity μ [Pa·s] (finite, >= 0).
  SlenderBodyTheory(int rod, double dynamic_viscosity);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<SlenderBodyTheory>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "SlenderBodyTheory"; }

 private:
  int rod_;
  double mu_;
};

}  // namespace softkoop::rod
