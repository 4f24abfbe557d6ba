#pragma once
// PyElastica's LaplaceDissipationFilter (elastica/dissipation.py, 1.0.0; Jeanmart &
// Winckelmans, Phys. Fluids 19, 055110, 2007): a low-pass filter of the rates built from the
// discrete 1D Laplacian. With h = v (per node row) or ω (per element row),
//   f ← h;  repeat `order` times: f_i ← (2 f_i − f_{i−1} − f_{i+1}) / 4 (interior), f_0 = f_N = 0;
//   h ← h − f.
// High orders filter little, low orders much (only the highest wavenumbers are removed).

#include <memory>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

class LaplaceDissipationFilter final : public Damper {
 public:
  /// filter_order >= 1: the number of times the Laplacian is applied.
  LaplaceDissipationFilter(const Rod& rod, int filter_order);
  std::unique_ptr<Damper> clone() const override {
    return std::make_unique<LaplaceDissipationFilter>(*this);
  }
  void dampen_rates(Rod& rod) override;
  int filter_order() const { return order_; }

 private:
  void filter(Field3& rates, Field3& term, Field3& scratch) const;
  int order_;
  Field3 v_term_, w_term_, v_scratch_, w_scratch_;  // per-object workspace (no per-step allocation)
};

}  // namespace softkoop::rod
