#pragma once
// series::fmadd (detail/rod_series.hpp) for the lanes of one ISA unit's vector type, declared
// before rod_series.hpp is included so that its templates find these overloads when they are
// instantiated for the vector type (a GCC vector type has no namespace for argument-dependent
// lookup). The unit defines series::Lanes as its traits class (with T, set1 and fma) first.
// A double b or c is broadcast: the products fused are those the scalar path fuses.

namespace softkoop::rod::series {
namespace {

using LaneT = Lanes::T;
inline LaneT fmadd(LaneT a, LaneT b, LaneT c) { return Lanes::fma(a, b, c); }
inline LaneT fmadd(LaneT a, double b, LaneT c) { return Lanes::fma(a, Lanes::set1(b), c); }
inline LaneT fmadd(LaneT a, LaneT b, double c) { return Lanes::fma(a, b, Lanes::set1(c)); }
inline LaneT fmadd(LaneT a, double b, double c) {
  return Lanes::fma(a, Lanes::set1(b), Lanes::set1(c));
}

}  // namespace
}  // namespace softkoop::rod::series
