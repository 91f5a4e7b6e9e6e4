// The benchmarks' targets in one place (the issues' figures), and `bench --check`: each
// figure of a report that has a target is compared with it. A target is either machine-
// independent (a ratio against the peer measured in the same run, a success rate, an
// accuracy, a count) or of this machine (a time); only the first kind decides the exit
// code, the second is shown beside it.
#pragma once

#include <string>
#include <vector>

#include "server/bench/harness.hpp"

namespace craneassist::bench {

struct Target {
  std::string figure;
  enum class Op { kAtMost, kAtLeast } op;
  double bound;
  bool machine_independent;
};

const std::vector<Target>& targets();

struct CheckRow {
  Target target;
  double value;
  bool met;
};

// The rows of `report` that have a target, in the report's order.
std::vector<CheckRow> check(const Report& report);
// True when every machine-independent target among `rows` is met.
bool machineIndependentTargetsMet(const std::vector<CheckRow>& rows);

}  // namespace craneassist::bench
