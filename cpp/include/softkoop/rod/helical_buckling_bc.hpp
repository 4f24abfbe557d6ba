#pragma once
// PyElastica's HelicalBucklingBC (elastica/boundary_conditions.py, 1.0.0; the helical buckling
// case of Gazzola et al., R. Soc. Open Sci. 2018): until twisting_time both ends are driven
// towards each other (slack) and twisted in opposite senses about the end-to-end axis; after
// it they are held at their final positions and directors.

#include <memory>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

class HelicalBucklingBC final : public Constraint {
 public:
  /// Final end positions (3,) and directors (3, 3), the shrink velocity and the angular
  /// velocity (3,) of the start (the end gets their negatives), all as PyElastica derives them
  /// from the initial ends, slack and number of rotations; twisting_time [s] > 0.
  HelicalBucklingBC(double twisting_time, const Vec3& final_start_position,
                    const Vec3& final_end_position, const Mat3R& final_start_directors,
                    const Mat3R& final_end_directors, const Vec3& shrink_velocity,
                    const Vec3& angular_velocity);
  std::unique_ptr<Constraint> clone() const override {
    return std::make_unique<HelicalBucklingBC>(*this);
  }
  /// After twisting_time: ends held at their final positions and directors (nothing before).
  void constrain_values(Rod& rod, double time) override;
  /// Until twisting_time: v_0 = s, ω_0 = w, v_last = −s, ω_last = −w; after it all zero.
  void constrain_rates(Rod& rod, double time) override;

 private:
  double twisting_time_;
  Vec3 x_start_, x_end_;
  Mat3R Q_start_, Q_end_;
  Vec3 shrink_, omega_;
};

}  // namespace softkoop::rod
