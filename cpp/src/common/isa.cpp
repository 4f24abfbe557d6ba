// CPU detection and the environment cap of the kernels' ISA (softkoop/common/isa.hpp).
#include "softkoop/common/isa.hpp"

#include <algorithm>
#include <cstdlib>

#include "softkoop/common/errors.hpp"

namespace softkoop::common {

namespace {

Isa detect_cpu_isa() {
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
  __builtin_cpu_init();
  // Avx2 includes FMA: the deep, Gram and rollout kernels use it (every AVX2 CPU from Haswell and
  // Zen on has it). Avx512 is the Skylake-SP subset Eigen's AVX-512 packets need.
  const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  const bool avx512 = avx2 && __builtin_cpu_supports("avx512f") &&
                      __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl") &&
                      __builtin_cpu_supports("avx512bw");
  return avx512 ? Isa::Avx512 : avx2 ? Isa::Avx2 : Isa::Baseline;
#else
  return Isa::Baseline;
#endif
}

// The cap one environment variable sets (Isa::Avx512 when unset, empty or "auto").
Isa env_cap(const char* variable) {
  const char* value = std::getenv(variable);
  if (value == nullptr || *value == '\0' || std::string(value) == "auto") return Isa::Avx512;
  return parse_isa(value, std::string("environment variable ") + variable);
}

struct Caps {
  Isa all, rod, deep;
};

const Caps& caps() {
  // Function-local static: read on first use; if a value is invalid the exception propagates
  // and the next call tries again (and throws again), so a bad value is never ignored.
  static const Caps c = [] {
    const Isa all = env_cap("SOFTKOOP_ISA");
    return Caps{all, std::min(all, env_cap("SOFTKOOP_ROD_ISA")),
                std::min(all, env_cap("SOFTKOOP_DEEP_ISA"))};
  }();
  return c;
}

}  // namespace

Isa cpu_isa() {
  static const Isa isa = detect_cpu_isa();
  return isa;
}

bool cpu_runs(Isa isa) { return isa <= cpu_isa(); }

Isa isa_cap(KernelFamily family) {
  const Caps& c = caps();
  switch (family) {
    case KernelFamily::Rod: return c.rod;
    case KernelFamily::Deep: return c.deep;
    case KernelFamily::Gram:
    case KernelFamily::Rollout: break;
  }
  return c.all;
}

Isa active_isa(KernelFamily family) { return std::min(cpu_isa(), isa_cap(family)); }

Isa active_isa() { return std::min(cpu_isa(), caps().all); }

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::Baseline: return "baseline";
    case Isa::Avx2: return "avx2";
    case Isa::Avx512: return "avx512";
  }
  return "unknown";
}

Isa parse_isa(const std::string& name, const std::string& what) {
  if (name == "baseline" || name == "sse2" || name == "scalar" || name == "generic")
    return Isa::Baseline;
  if (name == "avx2") return Isa::Avx2;
  if (name == "avx512") return Isa::Avx512;
  throw InvalidArgument(what + " = '" + name +
                        "' is not an instruction set: use baseline, avx2, avx512 or auto");
}

}  // namespace softkoop::common
