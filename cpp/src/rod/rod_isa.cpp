// Run-time selection of the rod kernels (isa.hpp): the policy on top of common::active_isa.
#include "softkoop/rod/isa.hpp"

#include <algorithm>
#include <atomic>

#include "rod_kernel_table.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::rod {

using common::Isa;

namespace {

Isa isa_of(const kernels::KernelTable* t) {  // which build a table is
  if (t == nullptr) return Isa::Baseline;
  return t == kernels::avx512_table() ? Isa::Avx512 : Isa::Avx2;
}

Isa widest_of(RodIsa policy) {  // the widest ISA a policy may use
  return policy == RodIsa::Auto ? Isa::Avx512 : static_cast<Isa>(policy);
}

// The selected policy and the kernel tables it implies, so that active_table() (called several
// times per rod and step) is two relaxed loads instead of a CPU-feature query.
struct Selection {
  std::atomic<int> policy{0};
  std::atomic<int> small_isa{0}, large_isa{0};
  std::atomic<const kernels::KernelTable*> small{nullptr},
      large{nullptr};  // below / from the Auto bound
  explicit Selection(RodIsa p, Isa cap) { set(p, cap); }
  void set(RodIsa p, Isa cap) {
    // Auto: AVX2 below the bound, the widest allowed from it; an explicit policy: that ISA.
    const Isa big = std::min(widest_of(p), cap);
    const Isa little = p == RodIsa::Auto ? std::min(big, Isa::Avx2) : big;
    const kernels::KernelTable* t_small = kernels::table_for(little);
    const kernels::KernelTable* t_large = kernels::table_for(big);
    small.store(t_small, std::memory_order_relaxed);
    large.store(t_large, std::memory_order_relaxed);
    small_isa.store(static_cast<int>(isa_of(t_small)), std::memory_order_relaxed);
    large_isa.store(static_cast<int>(isa_of(t_large)), std::memory_order_relaxed);
    policy.store(static_cast<int>(p), std::memory_order_relaxed);
  }
};

Selection& selection() {
  static Selection s = [] {
    const Isa active = common::active_isa(common::KernelFamily::Rod);
    return Selection(active == Isa::Baseline ? RodIsa::Scalar : RodIsa::Auto, active);
  }();
  return s;
}

}  // namespace

bool rod_isa_supported(RodIsa isa) {
  const Isa need = isa == RodIsa::Auto ? Isa::Avx2 : static_cast<Isa>(isa);
  return common::cpu_runs(need) && (need == Isa::Baseline || kernels::table_for(need) != nullptr);
}

RodIsa rod_isa() { return static_cast<RodIsa>(selection().policy.load(std::memory_order_relaxed)); }

void set_rod_isa(RodIsa isa) {
  if (!rod_isa_supported(isa))
    throw InvalidArgument("rod ISA " + rod_isa_name(isa) + " is not supported by this CPU/build");
  selection().set(isa, common::cpu_isa());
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

Isa rod_kernel_isa(int n_elems) {
  const Selection& s = selection();
  return static_cast<Isa>((n_elems >= kAutoAvx512MinElements ? s.large_isa : s.small_isa)
                              .load(std::memory_order_relaxed));
}

namespace kernels {

const KernelTable* table_for(Isa isa) {
  // The widest build at or below `isa` that this compiler produced (nullptr: the scalar path).
  switch (isa) {
    case Isa::Avx512:
      if (const KernelTable* t = avx512_table()) return t;
      [[fallthrough]];
    case Isa::Avx2: return avx2_table();
    case Isa::Baseline: break;
  }
  return nullptr;
}

const KernelTable* active_table(int n_elems) {
  const Selection& s = selection();
  return (n_elems >= kAutoAvx512MinElements ? s.large : s.small).load(std::memory_order_relaxed);
}

}  // namespace kernels

}  // namespace softkoop::rod
