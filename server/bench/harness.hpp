// A small benchmark harness for `craneassist bench`: times a callable, reports the median
// over repeats of the mean time per call, and collects named figures into one flat table
// (human-readable, or one JSON object with --json).
#pragma once

#include <algorithm>
#include <chrono>
#include <fstream>
#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace craneassist::bench {

struct Figure {
  std::string name;   // e.g. model_step_ns
  double value;
  std::string note;   // what it measures, for the human table
};

class Report {
 public:
  void add(std::string name, double value, std::string note) {
    figures_.push_back({std::move(name), value, std::move(note)});
  }
  const std::vector<Figure>& figures() const { return figures_; }
  void append(const Report& other) { figures_.insert(figures_.end(), other.figures_.begin(), other.figures_.end()); }

 private:
  std::vector<Figure> figures_;
};

// Mean ns per call of f, median over `repeats` batches of `calls` calls after a warm-up.
template <class F>
double nanosecondsPerCall(F&& f, int calls, int repeats = 7) {
  for (int i = 0; i < std::max(1, calls / 10); ++i) f();
  std::vector<double> batch;
  for (int r = 0; r < repeats; ++r) {
    const auto start = std::chrono::steady_clock::now();
    for (int i = 0; i < calls; ++i) f();
    const auto end = std::chrono::steady_clock::now();
    batch.push_back(std::chrono::duration<double, std::nano>(end - start).count() / calls);
  }
  std::nth_element(batch.begin(), batch.begin() + batch.size() / 2, batch.end());
  return batch[batch.size() / 2];
}

// A process's resident memory in MiB, from its /proc status file ("/proc/self/status" or
// "/proc/<pid>/status"); 0 when it cannot be read.
inline double residentMiB(const std::string& status_file = "/proc/self/status") {
  std::ifstream in(status_file);
  std::string key;
  while (in >> key) {
    if (key == "VmRSS:") {
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
    std::string rest;
    std::getline(in, rest);
  }
  return 0;
}

// Keeps the optimiser from discarding a computed value.
template <class T>
inline void doNotOptimize(const T& value) {
  asm volatile("" : : "r,m"(value) : "memory");
}

}  // namespace craneassist::bench
