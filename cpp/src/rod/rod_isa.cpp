// Run-time selection of the rod kernels' ISA (isa.hpp): CPU detection, SOFTKOOP_ROD_ISA.
#include "softkoop/rod/isa.hpp"

#include <atomic>
#include <cstdlib>

#include "rod_kernel_view.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::rod {

namespace {

bool cpu_has(RodIsa isa) {
#if defined(__GNUC__) && defined(__x86_64__)
  __builtin_cpu_init();
  switch (isa) {
    case RodIsa::Scalar: return true;
    case RodIsa::Avx2: return __builtin_cpu_supports("avx2");
    case RodIsa::Avx512: return __builtin_cpu_supports("avx512f");
    case RodIsa::Auto: return __builtin_cpu_supports("avx2");
  }
  return false;
#else
  return isa == RodIsa::Scalar;
#endif
}

const kernels::KernelTable* table_of(RodIsa isa) {
  switch (isa) {
    case RodIsa::Avx2: return kernels::avx2_table();
    case RodIsa::Avx512: return kernels::avx512_table();
    case RodIsa::Auto: return kernels::avx2_table();
    case RodIsa::Scalar: break;
  }
  return nullptr;
}

RodIsa best_up_to(RodIsa cap) {  // Scalar < Avx2 < Avx512
  for (int i = static_cast<int>(cap); i > 0; --i)
    if (rod_isa_supported(static_cast<RodIsa>(i))) return static_cast<RodIsa>(i);
  return RodIsa::Scalar;
}

RodIsa initial_isa() {
  const char* env = std::getenv("SOFTKOOP_ROD_ISA");
  const std::string want = env ? env : "auto";
  if (want == "scalar") return RodIsa::Scalar;
  if (want == "avx2") return best_up_to(RodIsa::Avx2);
  if (want == "avx512") return best_up_to(RodIsa::Avx512);
  return rod_isa_supported(RodIsa::Auto) ? RodIsa::Auto : RodIsa::Scalar;
}

// The selected ISA and the kernel tables it implies, so that active_table() (called several
// times per rod and step) is two relaxed loads instead of a CPU-feature query.
struct Selection {
  std::atomic<int> isa{0};
  std::atomic<const kernels::KernelTable*> small{nullptr}, large{nullptr};  // below / from the Auto bound
  explicit Selection(RodIsa i) { set(i); }
  void set(RodIsa i) {
    const kernels::KernelTable* t = table_of(i);
    const kernels::KernelTable* big =
        i == RodIsa::Auto && rod_isa_supported(RodIsa::Avx512) ? kernels::avx512_table() : t;
    small.store(t, std::memory_order_relaxed);
    large.store(big, std::memory_order_relaxed);
    isa.store(static_cast<int>(i), std::memory_order_relaxed);
  }
};

Selection& selection() {
  static Selection s(initial_isa());
  return s;
}

}  // namespace

bool rod_isa_supported(RodIsa isa) { return cpu_has(isa) && (isa == RodIsa::Scalar || table_of(isa) != nullptr); }

RodIsa rod_isa() { return static_cast<RodIsa>(selection().isa.load(std::memory_order_relaxed)); }

void set_rod_isa(RodIsa isa) {
  if (!rod_isa_supported(isa))
    throw InvalidArgument("rod ISA " + rod_isa_name(isa) + " is not supported by this CPU/build");
  selection().set(isa);
}

std::string rod_isa_name(RodIsa isa) {
  switch (isa) {
    case RodIsa::Scalar: return "scalar";
    case RodIsa::Avx2: return "avx2";
    case RodIsa::Avx512: return "avx512";
    case RodIsa::Auto: return "auto";
  }
  return "unknown";
}

namespace kernels {
const KernelTable* active_table(int n_elems) {
  const Selection& s = selection();
  return (n_elems >= kAutoAvx512MinElements ? s.large : s.small).load(std::memory_order_relaxed);
}
}  // namespace kernels

}  // namespace softkoop::rod
