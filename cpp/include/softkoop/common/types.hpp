#pragma once
// Array layouts shared by the whole core.
//
// Everything is float64 unless a type says otherwise. These are the aliases; each subsystem
// documents its own storage. The rod engine (softkoop/rod/rod.hpp) keeps its fields
// structure-of-arrays as PyElastica does: a vector field is 3 x N row-major (component c of item
// k at c*N + k, numpy (3, N)), the directors 9 x N (row 3i + j holds Q_ij of every element,
// numpy (3, 3, N)), so the SIMD kernels load consecutive elements of one component directly.

#include <Eigen/Core>
#include <cstddef>

namespace softkoop {

using Index = Eigen::Index;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using VecX = Eigen::VectorXd;
using MatX = Eigen::MatrixXd;
using Mat3X = Eigen::Matrix3Xd;
using RowMatX = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

template <class T>
using Ref = Eigen::Ref<T>;
template <class T>
using CRef = const Eigen::Ref<const T>&;

}  // namespace softkoop
