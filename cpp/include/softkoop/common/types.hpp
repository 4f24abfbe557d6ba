#pragma once
// Array layouts shared by the whole core.
//
// Everything is float64 unless a type says otherwise. Vector fields along a rod are stored
// "component-major" as in PyElastica: a 3 x N column-major Eigen matrix (Matrix3Xd), column k
// is the vector of node/element k. The same memory seen from numpy is a C-ordered (N, 3)
// array, so node data crosses the Python boundary as (N, 3) arrays without copies.
// Matrix fields (directors) are stored as N consecutive row-major 3x3 blocks, i.e. numpy
// (N, 3, 3) C-ordered, where Q[k] has the directors d1, d2, d3 as its rows.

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

template <class T> using Ref = Eigen::Ref<T>;
template <class T> using CRef = const Eigen::Ref<const T>&;

}  // namespace softkoop
