// `bench --check`: figures against their targets; only machine-independent ones decide.
#include <gtest/gtest.h>

#include <cmath>

#include "server/bench/targets.hpp"

namespace craneassist::bench {
namespace {

TEST(BenchTargets, MachineIndependentTargetsDecideAndTimesAreOnlyShown) {
  Report r;
  r.add("plan_success_rate", 1.0, "");
  r.add("plan_time_ms_p50", 900.0, "");  // slow machine: shown, not decisive
  r.add("unrelated_figure", 3.0, "");
  std::vector<CheckRow> rows = check(r);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].target.figure, "plan_success_rate");
  EXPECT_TRUE(rows[0].met);
  EXPECT_FALSE(rows[1].met);
  EXPECT_FALSE(rows[1].target.machine_independent);
  EXPECT_TRUE(machineIndependentTargetsMet(rows));

  r.add("plan_duration_ratio_vs_ompl_max", 1.02, "");
  rows = check(r);
  EXPECT_FALSE(machineIndependentTargetsMet(rows)) << "a ratio against the peer in the same run decides";
  Report nan;
  nan.add("mpc_failures", std::nan(""), "");
  EXPECT_FALSE(machineIndependentTargetsMet(check(nan))) << "a figure that is not a number misses its target";
}

TEST(BenchTargets, EveryTargetNamesADistinctFigure) {
  for (std::size_t i = 0; i < targets().size(); ++i) {
    for (std::size_t k = i + 1; k < targets().size(); ++k) EXPECT_NE(targets()[i].figure, targets()[k].figure);
  }
}

}  // namespace
}  // namespace craneassist::bench
