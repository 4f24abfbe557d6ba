// Comparisons `time > twisting_time` as in elastica/boundary_conditions.py (1.0.0): at exactly
// twisting_time the rates are still driven and the values still free.
#include "softkoop/rod/helical_buckling_bc.hpp"

#include <cmath>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

HelicalBucklingBC::HelicalBucklingBC(double twisting_time, const Vec3& final_start_position,
                                     const Vec3& final_end_position,
                                     const Mat3R& final_start_directors,
                                     const Mat3R& final_end_directors, const Vec3& shrink_velocity,
                                     const Vec3& angular_velocity)
    : twisting_time_(twisting_time), x_start_(final_start_position), x_end_(final_end_position),
      Q_start_(final_start_directors), Q_end_(final_end_directors), shrink_(shrink_velocity),
      omega_(angular_velocity) {
  require(twisting_time > 0 && std::isfinite(twisting_time), "twisting_time: must be > 0");
  require(x_start_.allFinite() && x_end_.allFinite() && Q_start_.allFinite() &&
              Q_end_.allFinite() && shrink_.allFinite() && omega_.allFinite(),
          "HelicalBucklingBC: slack and number_of_rotations must give finite end data");
}

void HelicalBucklingBC::constrain_values(Rod& rod, double time) {
  if (!(time > twisting_time_)) return;
  rod.position.col(0) = x_start_;
  rod.position.col(rod.n_elems) = x_end_;
  rod.director_at(0) = Q_start_;
  rod.director_at(rod.n_elems - 1) = Q_end_;
}

void HelicalBucklingBC::constrain_rates(Rod& rod, double time) {
  const int last_node = rod.n_elems, last_elem = rod.n_elems - 1;
  if (time > twisting_time_) {
    rod.velocity.col(0).setZero();
    rod.omega.col(0).setZero();
    rod.velocity.col(last_node).setZero();
    rod.omega.col(last_elem).setZero();
    return;
  }
  rod.velocity.col(0) = shrink_;
  rod.omega.col(0) = omega_;
  rod.velocity.col(last_node) = -shrink_;
  rod.omega.col(last_elem) = -omega_;
}

}  // namespace softkoop::rod
