// Float order follows nb_filter_rate in elastica/dissipation.py (1.0.0): the interior update
// reads the previous sweep's values only, ((−f_{i+1}) − f_{i−1} + 2 f_i) / 4.
#include "softkoop/rod/laplace_dissipation_filter.hpp"

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

LaplaceDissipationFilter::LaplaceDissipationFilter(const Rod& rod, int filter_order)
    : order_(filter_order), v_term_(3, rod.n_nodes()), w_term_(3, rod.n_elems),
      v_scratch_(3, rod.n_nodes()), w_scratch_(3, rod.n_elems) {
  require(filter_order >= 1, "filter_order: must be a positive integer");
}

void LaplaceDissipationFilter::filter(Field3& rates, Field3& term, Field3& scratch) const {
  const Index n = rates.cols();
  term = rates;
  for (int it = 0; it < order_; ++it) {
    scratch = term;
    for (int c = 0; c < 3; ++c)
      for (Index i = 1; i + 1 < n; ++i)
        term(c, i) = (-scratch(c, i + 1) - scratch(c, i - 1) + 2.0 * scratch(c, i)) / 4.0;
    term.col(0).setZero();
    term.col(n - 1).setZero();
  }
  rates -= term;
}

void LaplaceDissipationFilter::dampen_rates(Rod& rod) {
  filter(rod.velocity, v_term_, v_scratch_);
  filter(rod.omega, w_term_, w_scratch_);
}

}  // namespace softkoop::rod
