// The ISA selection shared by every kernel family (softkoop/common/isa.hpp): names, order, the
// cap, and that each family's table_for gives a build at or below the ISA it is asked for.
#include <gtest/gtest.h>

#include <string>

#include "softkoop/common/errors.hpp"
#include "softkoop/common/isa.hpp"
#include "softkoop/detail/deep_kernels.hpp"
#include "softkoop/detail/koopman_dense_rows.hpp"
#include "softkoop/rod/isa.hpp"

using namespace softkoop;
using common::Isa;
using common::KernelFamily;

TEST(CommonIsa, NamesRoundTripAndBaselineAliases) {
  for (Isa isa : {Isa::Baseline, Isa::Avx2, Isa::Avx512})
    EXPECT_EQ(common::parse_isa(common::isa_name(isa)), isa);
  for (const char* alias : {"sse2", "scalar", "generic"})
    EXPECT_EQ(common::parse_isa(alias), Isa::Baseline) << alias;
  EXPECT_STREQ(common::isa_name(Isa::Baseline), "baseline");
}

TEST(CommonIsa, UnknownNameIsRejectedWithTheArgumentNamed) {
  try {
    common::parse_isa("avx3", "SOFTKOOP_ISA");
    FAIL() << "no exception";
  } catch (const InvalidArgument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("SOFTKOOP_ISA"), std::string::npos) << what;
    EXPECT_NE(what.find("avx3"), std::string::npos) << what;
    EXPECT_NE(what.find("baseline, avx2, avx512 or auto"), std::string::npos) << what;
  }
}

TEST(CommonIsa, ActiveIsTheCpuCappedByTheEnvironment) {
  EXPECT_TRUE(common::cpu_runs(Isa::Baseline));
  EXPECT_TRUE(common::cpu_runs(common::cpu_isa()));
  if (common::cpu_isa() != Isa::Avx512) {
    EXPECT_FALSE(common::cpu_runs(Isa::Avx512));
  }
  for (KernelFamily f :
       {KernelFamily::Rod, KernelFamily::Deep, KernelFamily::Gram, KernelFamily::Rollout}) {
    EXPECT_LE(common::active_isa(f), common::cpu_isa());
    EXPECT_LE(common::active_isa(f), common::isa_cap(f));
    EXPECT_TRUE(common::active_isa(f) == common::cpu_isa() ||
                common::active_isa(f) == common::isa_cap(f));
    EXPECT_LE(common::isa_cap(f), common::isa_cap(KernelFamily::Gram));  // aliases only lower it
  }
  EXPECT_EQ(common::active_isa(), common::active_isa(KernelFamily::Rollout));
}

TEST(CommonIsa, DeepTableForNamesItsBuild) {
  EXPECT_STREQ(koopman::deep::kernels::table_for<double>(Isa::Baseline).isa, "baseline");
  for (Isa isa : {Isa::Avx2, Isa::Avx512}) {
    if (!common::cpu_runs(isa)) continue;  // the vector builds' accessors are vector code
    const std::string name = koopman::deep::kernels::table_for<float>(isa).isa;
    EXPECT_TRUE(name == common::isa_name(isa) || name == "baseline") << name;
  }
  EXPECT_STREQ(
      koopman::deep::kernels::table<double>().isa,
      koopman::deep::kernels::table_for<double>(common::active_isa(KernelFamily::Deep)).isa);
}

TEST(CommonIsa, RolloutAndRodFollowTheActiveIsa) {
  EXPECT_STREQ(koopman::dense_rows_isa(),
               common::isa_name(common::active_isa(KernelFamily::Rollout)));
  // The rod's default policy never exceeds the cap; a long rod under Auto uses the active ISA.
  if (rod::rod_isa() == rod::RodIsa::Auto) {
    EXPECT_EQ(rod::rod_kernel_isa(100), common::active_isa(KernelFamily::Rod));
  }
  EXPECT_LE(rod::rod_kernel_isa(3), common::active_isa(KernelFamily::Rod));
}
