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

namespace {
bool use_avx2() {
  static const bool use = [] {
    const char* env = std::getenv("SOFTKOOP_DEEP_ISA");
    if (env && std::string(env) == "generic") return false;
    return cpu_has_avx2_fma();
  }();
  return use;
}
}  // namespace

template <class S>
const Table<S>& table() {
  return use_avx2() ? avx2_table<S>() : generic_table<S>();
}

template const Table<float>& table<float>();
template const Table<double>& table<double>();

}  // namespace softkoop::koopman::deep::kernels
