#include "perception/exact_edt.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace craneassist::perception {
namespace {

TEST(ExactEdt, EqualsBruteForceOverOccupiedCellsOnRandomGrids) {
  std::mt19937 rng(5);
  for (int trial = 0; trial < 6; ++trial) {
    const Eigen::Vector3i size(13 + trial, 9 + 2 * trial, 7 + trial);
    const std::int64_t n = std::int64_t(size.x()) * size.y() * size.z();
    std::vector<std::uint8_t> occ(n, 0);
    std::vector<Eigen::Vector3i> cells;
    const int count = 1 + trial * 7;
    for (int k = 0; k < count; ++k) {
      const Eigen::Vector3i c(rng() % size.x(), rng() % size.y(), rng() % size.z());
      occ[c.x() + size.x() * (c.y() + std::int64_t(size.y()) * c.z())] = 1;
      cells.push_back(c);
    }
    const std::vector<float> d = exactDistanceTransform(size, occ);
    for (int z = 0; z < size.z(); ++z)
      for (int y = 0; y < size.y(); ++y)
        for (int x = 0; x < size.x(); ++x) {
          double best = 1e30;
          for (const auto& c : cells) best = std::min(best, (c - Eigen::Vector3i(x, y, z)).cast<double>().norm());
          ASSERT_NEAR(d[x + size.x() * (y + std::int64_t(size.y()) * z)], best, 1e-5);
        }
  }
}

TEST(ExactEdt, EmptyGridHoldsTheEmptyValue) {
  const Eigen::Vector3i size(4, 5, 6);
  const std::vector<float> d = exactDistanceTransform(size, std::vector<std::uint8_t>(120, 0), 7.0f);
  for (float v : d) EXPECT_EQ(v, 7.0f);
}

}  // namespace
}  // namespace craneassist::perception
