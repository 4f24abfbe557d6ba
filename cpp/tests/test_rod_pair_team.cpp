// PairTeam (the two threads one rod's split step runs on, cpp/src/rod/pair_team.hpp): jobs whose
// phases read the neighbouring chunk's output of the previous phase give the single-threaded
// results, with pauses long enough for the worker to block between jobs, and with a second
// thread contending for the team (each of its jobs runs on the team or is refused and runs
// alone). Also clean under ThreadSanitizer (g++ -fsanitize=thread with pair_team.cpp).
#include <gtest/gtest.h>

#include <chrono>
#include <thread>
#include <vector>

#include "../src/rod/pair_team.hpp"

using softkoop::rod::PairTeam;

namespace {

// A three-point smoothing of `a` into `b` (even phases) or back (odd phases) on half `half`.
struct Chain {
  std::vector<double> a, b;
  explicit Chain(int n) : a(n), b(n) {
    for (int i = 0; i < n; ++i) a[i] = i % 7;
  }
  static void job(void* c, int phase, int half) {
    Chain& x = *static_cast<Chain*>(c);
    const int n = static_cast<int>(x.a.size()), mid = n / 2;
    const std::vector<double>& src = phase % 2 ? x.b : x.a;
    std::vector<double>& dst = phase % 2 ? x.a : x.b;
    for (int i = half ? mid : 0; i < (half ? n : mid); ++i)
      dst[i] = 0.5 * src[i] + 0.25 * (src[i > 0 ? i - 1 : i] + src[i + 1 < n ? i + 1 : i]);
  }
  void run_alone(int phases) {
    for (int p = 0; p < phases; ++p) {
      job(this, p, 0);
      job(this, p, 1);
    }
  }
};

}  // namespace

TEST(RodPairTeam, PhasedJobsEqualTheSingleThreadedOrder) {
  PairTeam team;
  Chain split(301), alone(301);
  for (int it = 0; it < 3000; ++it) {
    const int phases = 1 + it % PairTeam::kMaxPhases;
    ASSERT_TRUE(team.try_run(&Chain::job, &split, phases));
    alone.run_alone(phases);
    if (it % 500 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));  // worker blocks
  }
  EXPECT_EQ(split.a, alone.a);
  EXPECT_EQ(split.b, alone.b);
  EXPECT_FALSE(team.try_run(&Chain::job, &split, 0));  // no phase: refused, nothing run
  EXPECT_FALSE(team.try_run(&Chain::job, &split, PairTeam::kMaxPhases + 1));
}

TEST(RodPairTeam, ASecondThreadIsRefusedOrServed) {
  PairTeam team;
  Chain mine(200), theirs(200), mine_ref(200), theirs_ref(200);
  auto drive = [&team](Chain& c) {
    for (int i = 0; i < 2000; ++i)
      if (!team.try_run(&Chain::job, &c, 3)) c.run_alone(3);
  };
  std::thread other([&] { drive(theirs); });
  drive(mine);
  other.join();
  for (int i = 0; i < 2000; ++i) {
    mine_ref.run_alone(3);
    theirs_ref.run_alone(3);
  }
  EXPECT_EQ(mine.a, mine_ref.a);
  EXPECT_EQ(mine.b, mine_ref.b);
  EXPECT_EQ(theirs.a, theirs_ref.a);
  EXPECT_EQ(theirs.b, theirs_ref.b);
}
