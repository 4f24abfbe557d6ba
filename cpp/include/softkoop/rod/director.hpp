#pragma once
// The matrix type of one director frame of a Cosserat rod element.

#include <Eigen/Core>

namespace softkoop::rod {

/// Row-major 3x3 matrix whose rows are d1, d2, d3 in lab components (one director block; a
/// std::vector<Mat3R> is numpy (N, 3, 3) C-order).
using Mat3R = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

}  // namespace softkoop::rod
