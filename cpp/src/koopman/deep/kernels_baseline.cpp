// Portable build of the dense kernels, plus the run-time selection among the builds.
#include "kernels_impl.hpp"

#include "softkoop/common/isa.hpp"

namespace softkoop::koopman::deep::kernels {

template <>
const Table<float>& baseline_table<float>() {
  static const Table<float> t = make_table<float>("baseline");
  return t;
}
template <>
const Table<double>& baseline_table<double>() {
  static const Table<double> t = make_table<double>("baseline");
  return t;
}

template <class S>
const Table<S>& table_for(common::Isa isa) {
  switch (isa) {
    case common::Isa::Avx512: return avx512_table<S>();
    case common::Isa::Avx2: return avx2_table<S>();
    case common::Isa::Baseline: break;
  }
  return baseline_table<S>();
}

template <class S>
const Table<S>& table() {
  static const Table<S>& t = table_for<S>(common::active_isa(common::KernelFamily::Deep));
  return t;
}

template const Table<float>& table_for<float>(common::Isa);
template const Table<double>& table_for<double>(common::Isa);
template const Table<float>& table<float>();
template const Table<double>& table<double>();

}  // namespace softkoop::koopman::deep::kernels
