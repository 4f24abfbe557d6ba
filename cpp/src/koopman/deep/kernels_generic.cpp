// Portable build of the dense kernels, plus the run-time selection of the best build.
#include <cstdlib>
#include <string>

#include "kernels_impl.hpp"

namespace softkoop::koopman::deep::kernels {

template <>
const Table<float>& generic_table<float>() {
  static const Table<float> t = make_table<float>("generic");
  return t;
}
template <>
const Table<double>& generic_table<double>() {
  static const Table<double> t = make_table<double>("generic");
  return t;
}

bool cpu_has_avx2_fma() {
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

bool cpu_has_avx512() {
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
  __builtin_cpu_init();
  return cpu_has_avx2_fma() && __builtin_cpu_supports("avx512f") &&
         __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl") &&
         __builtin_cpu_supports("avx512bw");
#else
  return false;
#endif
}

namespace {
enum class Isa { Generic, Avx2, Avx512 };
Isa selected_isa() {
  static const Isa isa = [] {
    const char* env = std::getenv("SOFTKOOP_DEEP_ISA");
    const std::string cap = env ? env : "";
    if (cap == "generic") return Isa::Generic;
    if (cap != "avx2" && cpu_has_avx512()) return Isa::Avx512;
    return cpu_has_avx2_fma() ? Isa::Avx2 : Isa::Generic;
  }();
  return isa;
}
}  // namespace

template <class S>
const Table<S>& table() {
  switch (selected_isa()) {
    case Isa::Avx512: return avx512_table<S>();
    case Isa::Avx2: return avx2_table<S>();
    case Isa::Generic: break;
  }
  return generic_table<S>();
}

template const Table<float>& table<float>();
template const Table<double>& table<double>();

}  // namespace softkoop::koopman::deep::kernels
