// The incremental distance field against an exact Euclidean transform computed here by
// brute force, its bookkeeping (checkInvariants) after every update, and the snapshot's
// interpolation against an independent trilinear formula and finite differences.
#include "perception/distance_field.hpp"
#include "perception/distance_field_snapshot.hpp"
#include "perception/voxel_grid.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace craneassist::perception {
namespace {

using Eigen::Vector3d;
using Eigen::Vector3i;

GridSpec smallGrid() {  // 24 x 20 x 12 cells of 0.1 m
  GridSpec g;
  g.min_corner = Vector3d(-1.0, 0.5, 0.0);
  g.resolution = 0.1;
  g.size = Vector3i(24, 20, 12);
  return g;
}
constexpr double kSmallMax = 0.8;

// Exact saturated distances, metres: min over every occupied cell of the distance
// between cell centres, computed from integer cell coordinates.
std::vector<double> bruteForceDistances(const GridSpec& g, const std::vector<char>& occupied,
                                        double max_distance) {
  std::vector<Vector3i> obstacles;
  for (int64_t i = 0; i < g.cellCount(); ++i)
    if (occupied[i]) obstacles.push_back(g.cellAt(i));
  std::vector<double> exact(g.cellCount());
  for (int64_t i = 0; i < g.cellCount(); ++i) {
    const Vector3i c = g.cellAt(i);
    int best = 1 << 30;
    for (const Vector3i& o : obstacles) best = std::min(best, (c - o).squaredNorm());
    exact[i] = std::min(std::sqrt(double(best)) * g.resolution, max_distance);
  }
  return exact;
}

void expectInvariants(const DistanceField& field) {
  std::string problem;
  EXPECT_TRUE(field.checkInvariants(&problem)) << problem;
}

TEST(GridSpec, IndexRunsXFastestAndCellAtInvertsIt) {
  const GridSpec g = smallGrid();
  EXPECT_EQ(g.cellCount(), 24 * 20 * 12);
  EXPECT_EQ(g.index(1, 0, 0), 1);
  EXPECT_EQ(g.index(0, 1, 0), 24);
  EXPECT_EQ(g.index(0, 0, 1), 24 * 20);
  EXPECT_EQ(g.index(3, 5, 7), 3 + 24 * (5 + 20 * 7));
  for (int64_t i : {int64_t{0}, int64_t{1234}, g.cellCount() - 1})
    EXPECT_EQ(g.index(g.cellAt(i)), i);
}

TEST(GridSpec, CellOfFloorsWithoutClampingAndCentreIsTheCellMiddle) {
  const GridSpec g = smallGrid();
  EXPECT_EQ(g.cellOf(Vector3d(-1.0, 0.5, 0.0)), Vector3i(0, 0, 0));
  EXPECT_EQ(g.cellOf(Vector3d(-0.95, 0.79, 0.31)), Vector3i(0, 2, 3));
  EXPECT_EQ(g.cellOf(Vector3d(-1.01, 0.49, -0.2)), Vector3i(-1, -1, -2));
  EXPECT_FALSE(g.contains(g.cellOf(Vector3d(1.42, 1.0, 0.5))));  // x = 24: one past the end
  EXPECT_TRUE(g.contains(Vector3i(23, 19, 11)));
  EXPECT_TRUE(g.centerOf(Vector3i(2, 0, 1)).isApprox(Vector3d(-0.75, 0.55, 0.15), 1e-12));
}

TEST(GridSpec, AroundCoversTheHalfOpenBoxWithTheFewestCells) {
  const GridSpec g = GridSpec::around(Vector3d(-10, -10, 0), Vector3d(10, 10, 8), 0.1);
  EXPECT_EQ(g.size, Vector3i(200, 200, 80));
  const GridSpec h = GridSpec::around(Vector3d(0, 0, 0), Vector3d(0.25, 0.3, 0), 0.1);
  EXPECT_EQ(h.size, Vector3i(3, 3, 1));
  EXPECT_THROW(GridSpec::around(Vector3d(0, 0, 0), Vector3d(-1, 1, 1), 0.1), std::invalid_argument);
}

TEST(DistanceField, RejectsAnInvalidGridOrMaxDistance) {
  GridSpec g = smallGrid();
  EXPECT_THROW(DistanceField(g, 0.0), std::invalid_argument);
  EXPECT_THROW(DistanceField(g, 1000.0), std::invalid_argument);  // 10000 cells of reach
  g.size.z() = 0;
  EXPECT_THROW(DistanceField(g, 0.8), std::invalid_argument);
}

TEST(DistanceField, GridWithoutObstaclesHoldsMaxDistanceEverywhere) {
  DistanceField field(smallGrid(), kSmallMax);
  for (int pass = 0; pass < 2; ++pass) {
    for (int64_t i = 0; i < field.grid().cellCount(); ++i) {
      ASSERT_EQ(field.distance(i), static_cast<float>(kSmallMax));
      ASSERT_EQ(field.closestObstacle(i), -1);
    }
    expectInvariants(field);
    field.update();  // an update with nothing to do changes nothing
  }
  EXPECT_DOUBLE_EQ(field.maxDistance(), static_cast<float>(kSmallMax));
}

TEST(DistanceField, SingleObstacleGivesExactCentreDistancesSaturatedAtMaxDistance) {
  // One obstacle near a corner: every voxel within reach is found (there is always a
  // path of ever nearer neighbours), and the ones beyond hold exactly max distance.
  const GridSpec g = smallGrid();
  DistanceField field(g, kSmallMax);
  const Vector3i o(2, 17, 5);
  field.setOccupied(o, true);
  const DistanceFieldUpdate u = field.update();
  EXPECT_EQ(u.inserted, 1);
  EXPECT_EQ(u.deleted, 0);
  expectInvariants(field);
  for (int64_t i = 0; i < g.cellCount(); ++i) {
    const double exact = (g.centerOf(g.cellAt(i)) - g.centerOf(o)).norm();
    if (exact < kSmallMax - 1e-9)
      ASSERT_NEAR(field.distance(i), exact, 1e-6) << "cell " << g.cellAt(i).transpose();
    else
      ASSERT_EQ(field.distance(i), static_cast<float>(field.maxDistance()));
  }
}

TEST(DistanceField, RepeatedAndCancellingRequestsApplyOnlyTheLastOne) {
  DistanceField field(smallGrid(), kSmallMax);
  const Vector3i a(5, 5, 5), b(10, 10, 5);
  field.setOccupied(a, true);
  field.setOccupied(a, false);  // cancelled before the update: no change at all
  field.setOccupied(b, true);
  field.setOccupied(b, true);
  EXPECT_EQ(field.pendingChanges(), 2);
  DistanceFieldUpdate u = field.update();
  EXPECT_EQ(u.inserted, 1);
  EXPECT_EQ(u.deleted, 0);
  EXPECT_FALSE(field.occupied(field.grid().index(a)));
  EXPECT_TRUE(field.occupied(field.grid().index(b)));
  field.setOccupied(b, true);  // already occupied: a no-op
  u = field.update();
  EXPECT_EQ(u.inserted + u.deleted, 0);
  EXPECT_EQ(field.distance(field.grid().index(b)), 0.0f);
  expectInvariants(field);
}

TEST(DistanceField, CellsOutsideTheGridAreIgnored) {
  DistanceField field(smallGrid(), kSmallMax);
  for (const Vector3i& c : {Vector3i(-1, 0, 0), Vector3i(24, 3, 3), Vector3i(0, 20, 0),
                            Vector3i(0, 0, -1), Vector3i(0, 0, 12)})
    field.setOccupied(c, true);
  EXPECT_EQ(field.pendingChanges(), 0);
  field.update();
  for (int64_t i = 0; i < field.grid().cellCount(); ++i)
    ASSERT_EQ(field.distance(i), static_cast<float>(field.maxDistance()));
}

// A random mix of what a map sees: boxes and balls appearing, obstacles vanishing and
// coming back, boxes moving by one cell, single cells flickering, requests crossing the
// border and requests that are repeated or cancelled before the update.
class RandomScene {
 public:
  RandomScene(const GridSpec& g, unsigned seed) : g_(g), rng_(seed), wanted_(g.cellCount(), 0) {}
  const std::vector<char>& wanted() const { return wanted_; }
  int changes = 0;  // requests that changed the wanted state

  void step(DistanceField& field) {
    const int actions = pick(1, 3);
    for (int a = 0; a < actions; ++a) {
      const int kind = pick(0, 9);
      const bool crowded = count() > g_.cellCount() / 8;
      if (kind <= 2 && !crowded) addBlob(field);
      else if (kind <= 4 && !shown_.empty()) setBlob(field, takeRandom(shown_), false, &hidden_);
      else if (kind == 5 && !hidden_.empty()) setBlob(field, takeRandom(hidden_), true, &shown_);
      else if (kind == 6 && !shown_.empty()) moveBlob(field);
      else flicker(field);
    }
  }
  void clearAll(DistanceField& field) {
    for (int64_t i = 0; i < g_.cellCount(); ++i) request(field, g_.cellAt(i), false);
  }

 private:
  using Blob = std::vector<Vector3i>;
  int pick(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng_); }
  int64_t count() const { return std::count(wanted_.begin(), wanted_.end(), 1); }
  Blob takeRandom(std::vector<Blob>& from) {
    const int k = pick(0, static_cast<int>(from.size()) - 1);
    Blob b = from[k];
    from.erase(from.begin() + k);
    return b;
  }
  void request(DistanceField& field, const Vector3i& c, bool occupied) {
    field.setOccupied(c, occupied);
    if (!g_.contains(c)) return;
    char& w = wanted_[g_.index(c)];
    if (w != occupied) ++changes;
    w = occupied;
  }
  void setBlob(DistanceField& field, const Blob& blob, bool occupied, std::vector<Blob>* to) {
    for (const Vector3i& c : blob) request(field, c, occupied);
    to->push_back(blob);
  }
  void addBlob(DistanceField& field) {
    Blob blob;
    const Vector3i lo(pick(-2, g_.size.x()), pick(-2, g_.size.y()), pick(-2, g_.size.z()));
    const bool ball = pick(0, 1) == 1;
    const Vector3i ext(pick(1, 5), pick(1, 5), pick(1, 4));
    const double r2 = std::pow(0.5 + 0.5 * pick(0, 5), 2);
    for (int x = 0; x < ext.x(); ++x)
      for (int y = 0; y < ext.y(); ++y)
        for (int z = 0; z < ext.z(); ++z) {
          const Vector3d d = Vector3i(x, y, z).cast<double>() - 0.5 * (ext - Vector3i::Ones()).cast<double>();
          if (!ball || d.squaredNorm() <= r2) blob.push_back(lo + Vector3i(x, y, z));
        }
    setBlob(field, blob, true, &shown_);
  }
  void moveBlob(DistanceField& field) {
    Blob blob = takeRandom(shown_);
    Vector3i step = Vector3i::Zero();
    step[pick(0, 2)] = pick(0, 1) ? 1 : -1;
    for (const Vector3i& c : blob) request(field, c, false);
    for (Vector3i& c : blob) c += step;
    setBlob(field, blob, true, &shown_);
  }
  void flicker(DistanceField& field) {
    for (int k = pick(1, 20); k > 0; --k) {
      const Vector3i c(pick(0, g_.size.x() - 1), pick(0, g_.size.y() - 1), pick(0, g_.size.z() - 1));
      const bool now = wanted_[g_.index(c)];
      if (pick(0, 3) == 0) request(field, c, !now);  // flips and flips back: no change
      request(field, c, !now);
    }
  }

  GridSpec g_;
  std::mt19937 rng_;
  std::vector<char> wanted_;
  std::vector<Blob> shown_, hidden_;
};

TEST(DistanceField, StaysWithinHalfAVoxelOfTheExactTransformThroughRandomInsertsAndDeletes) {
  const GridSpec g = smallGrid();
  int total_changes = 0;
  for (unsigned seed : {1u, 2u, 3u, 4u, 5u, 6u}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    DistanceField field(g, kSmallMax);
    const float saturated = static_cast<float>(field.maxDistance());
    RandomScene scene(g, seed);
    double worst = 0, sum_sq = 0;
    int64_t samples = 0, saturation_errors = 0;
    for (int update = 0; update < 80; ++update) {
      scene.step(field);
      field.update();
      std::string problem;
      ASSERT_TRUE(field.checkInvariants(&problem)) << "update " << update << ": " << problem;
      const std::vector<double> exact = bruteForceDistances(g, scene.wanted(), kSmallMax);
      for (int64_t i = 0; i < g.cellCount(); ++i) {
        ASSERT_EQ(field.occupied(i), scene.wanted()[i] == 1);
        ASSERT_GE(field.distance(i), 0.0f);
        ASSERT_LE(field.distance(i), saturated);
        if (exact[i] >= kSmallMax - 1e-9) {
          saturation_errors += field.distance(i) != saturated;
          continue;
        }
        const double error = std::abs(field.distance(i) - exact[i]) / g.resolution;
        worst = std::max(worst, error);
        sum_sq += error * error;
        ++samples;
      }
    }
    // RMS over the voxels whose exact distance is below max (the saturated ones are
    // checked for exact equality instead and would only dilute it).
    const double rms = std::sqrt(sum_sq / std::max<int64_t>(samples, 1));
    std::printf("[          ] seed %u: %d changes, max error %.3f voxel, RMS %.4f voxel\n", seed,
                scene.changes, worst, rms);
    EXPECT_EQ(saturation_errors, 0);
    EXPECT_LE(worst, 0.5);
    EXPECT_LE(rms, 0.05);
    total_changes += scene.changes;
  }
  EXPECT_GE(total_changes, 6000);  // thousands of real changes, not a handful
}

TEST(DistanceField, RemovingEveryObstacleReturnsEveryVoxelToMaxDistance) {
  const GridSpec g = smallGrid();
  DistanceField field(g, kSmallMax);
  RandomScene scene(g, 42);
  for (int update = 0; update < 20; ++update) {
    scene.step(field);
    field.update();
  }
  scene.clearAll(field);
  const DistanceFieldUpdate u = field.update();
  EXPECT_GT(u.deleted, 100);
  expectInvariants(field);
  for (int64_t i = 0; i < g.cellCount(); ++i) {
    ASSERT_EQ(field.distance(i), static_cast<float>(field.maxDistance()));
    ASSERT_EQ(field.closestObstacle(i), -1);
  }
}

TEST(DistanceField, UsesAtMost32BytesPerVoxel) {
  GridSpec g = GridSpec::around(Vector3d(0, 0, 0), Vector3d(10, 10, 4), 0.1);
  DistanceField field(g, 3.0);
  // Lower bound from the layout: closest, distance, list head/prev/next (4 bytes each)
  // and one byte of flags.
  EXPECT_GE(field.bytesPerVoxel(), 21.0);
  EXPECT_LE(field.bytesPerVoxel(), 32.0);
}

// ---------------------------------------------------------------------------------
// Snapshot queries.

std::shared_ptr<const DistanceFieldSnapshot> randomSnapshot(unsigned seed) {
  const GridSpec g = smallGrid();
  DistanceField field(g, kSmallMax);
  RandomScene scene(g, seed);
  for (int update = 0; update < 10; ++update) {
    scene.step(field);
    field.update();
  }
  return std::make_shared<const DistanceFieldSnapshot>(field, 7, 12.5);
}

// Trilinear interpolation written as the weighted sum over the 8 corners, with the
// clamping done independently of the code under test.
double trilinear(const DistanceFieldSnapshot& s, const Vector3d& p) {
  const GridSpec& g = s.grid();
  const Vector3d lo = g.centerOf(Vector3i::Zero()), hi = g.centerOf(g.size - Vector3i::Ones());
  const Vector3d u = (p.cwiseMax(lo).cwiseMin(hi) - lo) / g.resolution;
  const Vector3i i0 = u.array().floor().cast<int>().min((g.size - Vector3i::Constant(2)).array());
  const Vector3d t = u - i0.cast<double>();
  double sum = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const Vector3i k(corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
    double w = 1;
    for (int a = 0; a < 3; ++a) w *= k[a] ? t[a] : 1 - t[a];
    sum += w * s.cellDistance(g.index(i0 + k));
  }
  return sum;
}

TEST(DistanceFieldSnapshot, QueryAtACellCentreEqualsTheCellDistance) {
  const auto snapshot = randomSnapshot(3);
  const GridSpec& g = snapshot->grid();
  EXPECT_EQ(snapshot->version(), 7u);
  EXPECT_EQ(snapshot->stamp(), 12.5);
  EXPECT_GE(snapshot->copyMilliseconds(), 0.0);
  for (int64_t i = 0; i < g.cellCount(); ++i)
    ASSERT_NEAR(snapshot->distance(g.centerOf(g.cellAt(i))), snapshot->cellDistance(i), 1e-6);
}

TEST(DistanceFieldSnapshot, QueryIsTrilinearAndItsGradientMatchesFiniteDifferences) {
  const auto snapshot = randomSnapshot(4);
  const GridSpec& g = snapshot->grid();
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> frac(0.05, 0.95);  // away from cell-centre planes
  const double h = 1e-6;
  for (int k = 0; k < 2000; ++k) {
    // Cell-centre coordinates i + f with i in [0, size - 2]: strictly inside.
    Vector3d p;
    for (int a = 0; a < 3; ++a) {
      const int i = std::uniform_int_distribution<int>(0, g.size[a] - 2)(rng);
      p[a] = g.min_corner[a] + (i + 0.5 + frac(rng)) * g.resolution;
    }
    Vector3d gradient;
    const double d = snapshot->distance(p, gradient);
    ASSERT_NEAR(d, trilinear(*snapshot, p), 1e-9);
    ASSERT_EQ(d, snapshot->distance(p));
    for (int a = 0; a < 3; ++a) {
      const Vector3d e = h * Vector3d::Unit(a);
      const double fd = (snapshot->distance(p + e) - snapshot->distance(p - e)) / (2 * h);
      ASSERT_NEAR(gradient[a], fd, 1e-6) << "axis " << a << " at " << p.transpose();
    }
  }
}

TEST(DistanceFieldSnapshot, OutsideTheGridIsFiniteAndEqualsTheClampedValue) {
  const auto snapshot = randomSnapshot(5);
  const GridSpec& g = snapshot->grid();
  const Vector3d lo = g.centerOf(Vector3i::Zero()), hi = g.centerOf(g.size - Vector3i::Ones());
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> wide(-5.0, 5.0);
  for (int k = 0; k < 2000; ++k) {
    const Vector3d p(wide(rng), wide(rng), wide(rng));
    const Vector3d clamped = p.cwiseMax(lo).cwiseMin(hi);
    Vector3d gradient;
    const double d = snapshot->distance(p, gradient);
    ASSERT_TRUE(std::isfinite(d) && gradient.allFinite());
    ASSERT_NEAR(d, snapshot->distance(clamped), 1e-12);
    ASSERT_NEAR(d, trilinear(*snapshot, p), 1e-9);
    for (int a = 0; a < 3; ++a)
      if (p[a] < lo[a] || p[a] > hi[a]) {
        ASSERT_EQ(gradient[a], 0.0);  // constant along a clamped axis
      }
  }
  const double inf = std::numeric_limits<double>::infinity();
  for (const double far : {1e9, -1e300, inf, -inf, std::nan("")}) {
    Vector3d gradient;
    const double d = snapshot->distance(Vector3d(far, 1.0, far), gradient);
    EXPECT_TRUE(std::isfinite(d) && gradient.allFinite()) << far;
    EXPECT_GE(d, 0.0);
    EXPECT_LE(d, snapshot->maxDistance());
  }
}

TEST(DistanceFieldSnapshot, BatchedQueryEqualsSingleQueries) {
  const auto snapshot = randomSnapshot(6);
  std::vector<Vector3d> points;
  for (int k = 0; k < 50; ++k) points.emplace_back(-1.2 + 0.06 * k, 0.4 + 0.045 * k, 0.03 * k);
  std::vector<double> out(points.size()), only(points.size());
  std::vector<Vector3d> gradients(points.size());
  snapshot->distances(points.data(), 50, out.data(), gradients.data());
  snapshot->distances(points.data(), 50, only.data(), nullptr);
  for (int k = 0; k < 50; ++k) {
    Vector3d gradient;
    EXPECT_EQ(out[k], snapshot->distance(points[k], gradient));
    EXPECT_EQ(only[k], out[k]);
    EXPECT_EQ(gradients[k], gradient);
  }
}

TEST(DistanceFieldSnapshot, KeepsItsDistancesWhileTheFieldMovesOn) {
  GridSpec g = smallGrid();
  g.size.z() = 1;  // a single-cell axis is interpolated as constant along it
  DistanceField field(g, kSmallMax);
  field.setOccupied(Vector3i(4, 4, 0), true);
  field.update();
  const auto before = std::make_shared<const DistanceFieldSnapshot>(field, 1, 0.0);
  field.setOccupied(Vector3i(4, 4, 0), false);
  field.update();
  const Vector3d p = g.centerOf(Vector3i(5, 4, 0)) + Vector3d(0.02, 0.03, 0.7);
  Vector3d gradient;
  // Corners (5,4), (6,4), (5,5), (6,5) are 1, 2, sqrt 2 and sqrt 5 cells from the obstacle.
  const double expected = 0.1 * (0.8 * 0.7 * 1 + 0.2 * 0.7 * 2 + 0.8 * 0.3 * std::sqrt(2.0) +
                                 0.2 * 0.3 * std::sqrt(5.0));
  EXPECT_NEAR(before->distance(p, gradient), expected, 1e-6);
  EXPECT_EQ(gradient.z(), 0.0);
  EXPECT_EQ(before->cellDistance(g.index(Vector3i(4, 4, 0))), 0.0f);
  EXPECT_EQ(DistanceFieldSnapshot(field, 2, 0.1).cellDistance(g.index(Vector3i(4, 4, 0))),
            static_cast<float>(kSmallMax));
}

}  // namespace
}  // namespace craneassist::perception
