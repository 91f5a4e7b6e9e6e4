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

// Exact saturated distances, metres: per cell the minimum over all occupied cells of the
// distance between cell centres, from integer coordinates (x fastest, not via GridSpec).
std::vector<double> bruteForceDistances(const GridSpec& g, const std::vector<char>& occupied,
                                        double max_distance) {
  const int sx = g.size.x(), sy = g.size.y(), n = static_cast<int>(occupied.size());
  auto cell = [&](int i) { return Vector3i(i % sx, i / sx % sy, i / (sx * sy)); };
  std::vector<Vector3i> obstacles;
  for (int i = 0; i < n; ++i)
    if (occupied[i]) obstacles.push_back(cell(i));
  std::vector<double> exact(n);
  for (int i = 0; i < n; ++i) {
    int best = 1 << 30;  // squared cells
    for (const Vector3i& o : obstacles) best = std::min(best, (cell(i) - o).squaredNorm());
    exact[i] = std::min(std::sqrt(double(best)) * g.resolution, max_distance);
  }
  return exact;
}

void expectInvariants(const DistanceField& field) {
  std::string problem;
  EXPECT_TRUE(field.checkInvariants(&problem)) << problem;
}

void expectAllAtMaxDistance(const DistanceField& field) {
  for (int64_t i = 0; i < field.grid().cellCount(); ++i)
    ASSERT_TRUE(field.distance(i) == static_cast<float>(field.maxDistance()) &&
                field.closestObstacle(i) == -1) << "voxel " << i;
  expectInvariants(field);
}

TEST(GridSpec, IndexRunsXFastestCellOfFloorsWithoutClampingAroundCoversTheBox) {
  const GridSpec g = smallGrid();
  EXPECT_EQ(g.cellCount(), 24 * 20 * 12);
  EXPECT_EQ(g.index(3, 5, 7), 3 + 24 * (5 + 20 * 7));
  for (int64_t i : {int64_t{0}, int64_t{1234}, g.cellCount() - 1})
    EXPECT_EQ(g.index(g.cellAt(i)), i);
  EXPECT_EQ(g.cellOf(Vector3d(-0.95, 0.79, 0.31)), Vector3i(0, 2, 3));
  EXPECT_EQ(g.cellOf(Vector3d(-1.01, 0.49, -0.2)), Vector3i(-1, -1, -2));
  EXPECT_FALSE(g.contains(g.cellOf(Vector3d(1.42, 1.0, 0.5))));  // x = 24: one past the end
  EXPECT_TRUE(g.contains(Vector3i(23, 19, 11)));
  EXPECT_TRUE(g.centerOf(Vector3i(2, 0, 1)).isApprox(Vector3d(-0.75, 0.55, 0.15), 1e-12));
  const Vector3d origin = Vector3d::Zero();  // around(): fewest cells covering [min, max)
  EXPECT_EQ(GridSpec::around(Vector3d(-10, -10, 0), Vector3d(10, 10, 8), 0.1).size,
            Vector3i(200, 200, 80));
  EXPECT_EQ(GridSpec::around(origin, Vector3d(0.25, 0.3, 0), 0.1).size, Vector3i(3, 3, 1));
  EXPECT_THROW(GridSpec::around(origin, Vector3d(-1, 1, 1), 0.1), std::invalid_argument);
}

TEST(DistanceField, RejectsAnInvalidGridOrMaxDistance) {
  GridSpec empty = smallGrid();
  empty.size.z() = 0;
  EXPECT_THROW(DistanceField(empty, 0.8), std::invalid_argument);
  EXPECT_THROW(DistanceField(smallGrid(), 0.0), std::invalid_argument);
  EXPECT_THROW(DistanceField(smallGrid(), 1000.0), std::invalid_argument);  // 10^4 cells
}

TEST(DistanceField, GridWithoutObstaclesHoldsMaxDistanceEverywhere) {
  DistanceField field(smallGrid(), kSmallMax);
  EXPECT_DOUBLE_EQ(field.maxDistance(), static_cast<float>(kSmallMax));
  expectAllAtMaxDistance(field);
  field.update();  // an update with nothing to do changes nothing
  expectAllAtMaxDistance(field);
}

TEST(DistanceField, SingleObstacleGivesExactCentreDistancesSaturatedAtMaxDistance) {
  // Near a corner, and in a grid one cell thick: every voxel within reach is found (there
  // is a path of ever nearer neighbours), the ones beyond hold exactly max distance.
  GridSpec flat = smallGrid();
  flat.size = Vector3i(7, 5, 1);
  for (const auto& [g, o] :
       {std::pair{smallGrid(), Vector3i(2, 17, 5)}, std::pair{flat, Vector3i(6, 1, 0)}}) {
    DistanceField field(g, kSmallMax);
    field.setOccupied(o, true);
    EXPECT_EQ(field.update().inserted, 1);
    expectInvariants(field);
    for (int64_t i = 0; i < g.cellCount(); ++i) {
      const double exact = (g.centerOf(g.cellAt(i)) - g.centerOf(o)).norm();
      if (exact < kSmallMax - 1e-9)
        ASSERT_NEAR(field.distance(i), exact, 1e-6) << "cell " << g.cellAt(i).transpose();
      else
        ASSERT_EQ(field.distance(i), static_cast<float>(field.maxDistance()));
    }
  }
}

TEST(DistanceField, RepeatedRequestsApplyOnlyTheLastOneAndCellsOutsideAreIgnored) {
  DistanceField field(smallGrid(), kSmallMax);
  const Vector3i a(5, 5, 5), b(10, 10, 5);
  field.setOccupied(a, true);
  field.setOccupied(a, false);  // cancelled before the update: no change at all
  field.setOccupied(b, true);
  field.setOccupied(b, true);
  for (const Vector3i& c : {Vector3i(-1, 0, 0), Vector3i(24, 3, 3), Vector3i(0, 20, 0),
                            Vector3i(0, 0, -1), Vector3i(0, 0, 12)})
    field.setOccupied(c, true);  // outside: not even queued
  EXPECT_EQ(field.pendingChanges(), 2);
  DistanceFieldUpdate u = field.update();
  EXPECT_TRUE(u.inserted == 1 && u.deleted == 0);
  EXPECT_FALSE(field.occupied(field.grid().index(a)));
  EXPECT_TRUE(field.occupied(field.grid().index(b)));
  field.setOccupied(b, true);  // already occupied: a no-op
  u = field.update();
  EXPECT_EQ(u.inserted + u.deleted, 0);
  EXPECT_EQ(field.distance(field.grid().index(b)), 0.0f);
  expectInvariants(field);
}

// What a map sees: boxes and balls appearing, vanishing, coming back and moving by a cell,
// single cells flickering, requests across the border, repeated or cancelled requests.
class RandomScene {
 public:
  RandomScene(const GridSpec& g, unsigned seed) : wanted(g.cellCount()), g_(g), rng_(seed) {}
  std::vector<char> wanted;  // the last requested state of every cell
  int changes = 0;           // requests that changed it

  void step(DistanceField& field) {
    for (int a = pick(1, 3); a > 0; --a) {
      const int kind = pick(0, 9);
      const bool crowded = std::count(wanted.begin(), wanted.end(), 1) > g_.cellCount() / 8;
      if (kind <= 2 && !crowded) addBlob(field);
      else if (kind <= 4 && !shown_.empty()) setBlob(field, takeRandom(shown_), false, &hidden_);
      else if (kind == 5 && !hidden_.empty()) setBlob(field, takeRandom(hidden_), true, &shown_);
      else if (kind == 6 && !shown_.empty()) moveBlob(field);
      else flicker(field);
    }
  }
  void run(DistanceField& field, int updates) {
    for (int k = 0; k < updates; ++k) {
      step(field);
      field.update();
    }
  }
  void clearAll(DistanceField& field) {
    for (int64_t i = 0; i < g_.cellCount(); ++i) request(field, g_.cellAt(i), false);
  }

 private:
  using Blob = std::vector<Vector3i>;
  int pick(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng_); }
  Blob takeRandom(std::vector<Blob>& from) {  // removes and returns a random one
    std::swap(from[pick(0, static_cast<int>(from.size()) - 1)], from.back());
    Blob b = std::move(from.back());
    from.pop_back();
    return b;
  }
  void request(DistanceField& field, const Vector3i& c, bool occupied) {
    field.setOccupied(c, occupied);
    if (!g_.contains(c)) return;
    changes += wanted[g_.index(c)] != occupied;
    wanted[g_.index(c)] = occupied;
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
          const Vector3d d = Vector3d(x, y, z) - 0.5 * (ext - Vector3i::Ones()).cast<double>();
          if (!ball || d.squaredNorm() <= r2) blob.push_back(lo + Vector3i(x, y, z));
        }
    setBlob(field, blob, true, &shown_);
  }
  void moveBlob(DistanceField& field) {  // by one cell along one axis
    Blob blob = takeRandom(shown_);
    const Vector3i step = (pick(0, 1) ? 1 : -1) * Vector3i::Unit(pick(0, 2));
    for (const Vector3i& c : blob) request(field, c, false);
    for (Vector3i& c : blob) c += step;
    setBlob(field, blob, true, &shown_);
  }
  void flicker(DistanceField& field) {
    for (int k = pick(1, 20); k > 0; --k) {
      const Vector3i c(pick(0, g_.size.x() - 1), pick(0, g_.size.y() - 1),
                       pick(0, g_.size.z() - 1));
      const bool now = wanted[g_.index(c)];
      request(field, c, !now);
      if (pick(0, 3) == 0) request(field, c, now);  // and back before the update: no change
    }
  }

  GridSpec g_;
  std::mt19937 rng_;
  std::vector<Blob> shown_, hidden_;
};

TEST(DistanceField, StaysWithinHalfAVoxelOfTheExactTransformThroughRandomInsertsAndDeletes) {
  // Six seeds on the 24 x 20 x 12 grid (reach 8 cells), two on 17 x 9 x 13 (12 cells).
  GridSpec odd = smallGrid();
  odd.size = Vector3i(17, 9, 13);
  int total_changes = 0;
  for (unsigned seed = 1; seed <= 8; ++seed) {
    const GridSpec g = seed <= 6 ? smallGrid() : odd;
    const double max_distance = seed <= 6 ? kSmallMax : 1.2;
    SCOPED_TRACE("seed " + std::to_string(seed));
    DistanceField field(g, max_distance);
    const float saturated = static_cast<float>(field.maxDistance());
    RandomScene scene(g, seed);
    double worst = 0, sum_sq = 0;
    int64_t samples = 0, saturation_errors = 0;
    for (int update = 0; update < 80; ++update) {
      scene.step(field);
      field.update();
      std::string problem;
      ASSERT_TRUE(field.checkInvariants(&problem)) << "update " << update << ": " << problem;
      const std::vector<double> exact = bruteForceDistances(g, scene.wanted, max_distance);
      for (int64_t i = 0; i < g.cellCount(); ++i) {
        ASSERT_EQ(field.occupied(i), scene.wanted[i] == 1);
        ASSERT_TRUE(field.distance(i) >= 0.0f && field.distance(i) <= saturated);
        if (exact[i] >= max_distance - 1e-9) {
          saturation_errors += field.distance(i) != saturated;
          continue;
        }
        const double error = std::abs(field.distance(i) - exact[i]) / g.resolution;
        worst = std::max(worst, error);
        sum_sq += error * error;
        ++samples;
      }
    }
    // RMS over the voxels with exact distance below max (saturated ones must be exact).
    const double rms = std::sqrt(sum_sq / std::max<int64_t>(samples, 1));
    std::printf("[          ] seed %u: %d changes, max error %.3f voxel, RMS %.4f voxel\n", seed,
                scene.changes, worst, rms);
    EXPECT_TRUE(saturation_errors == 0 && worst <= 0.5 && rms <= 0.05);
    total_changes += scene.changes;
  }
  EXPECT_GE(total_changes, 8000);  // thousands of real changes, not a handful
}

TEST(DistanceField, RemovingEveryObstacleReturnsEveryVoxelToMaxDistance) {
  const GridSpec g = smallGrid();
  DistanceField field(g, kSmallMax);
  RandomScene scene(g, 42);
  scene.run(field, 20);
  scene.clearAll(field);
  EXPECT_GT(field.update().deleted, 100);
  expectAllAtMaxDistance(field);
}

TEST(DistanceField, UsesAtMost32BytesPerVoxel) {
  DistanceField field(GridSpec::around(Vector3d(0, 0, 0), Vector3d(10, 10, 4), 0.1), 3.0);
  // At least the layout: closest, distance, list head/prev/next (4 bytes each), flags.
  EXPECT_TRUE(field.bytesPerVoxel() >= 21.0 && field.bytesPerVoxel() <= 32.0)
      << field.bytesPerVoxel();
}

std::shared_ptr<const DistanceFieldSnapshot> randomSnapshot(unsigned seed) {
  const GridSpec g = smallGrid();
  DistanceField field(g, kSmallMax);
  RandomScene(g, seed).run(field, 10);
  return std::make_shared<const DistanceFieldSnapshot>(field, 7, 12.5);
}

// Trilinear interpolation written as the weighted sum over the 8 corners, with the
// clamping done independently of the code under test.
double trilinear(const DistanceFieldSnapshot& s, const Vector3d& p) {
  const GridSpec& g = s.grid();
  const Vector3d lo = g.centerOf(Vector3i::Zero());
  const Vector3d hi = g.centerOf(g.size - Vector3i::Ones());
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
  EXPECT_TRUE(snapshot->version() == 7u && snapshot->stamp() == 12.5 &&
              snapshot->copyMilliseconds() >= 0.0);
  for (int64_t i = 0; i < g.cellCount(); ++i)
    ASSERT_NEAR(snapshot->distance(g.centerOf(g.cellAt(i))), snapshot->cellDistance(i), 1e-6);
}

TEST(DistanceFieldSnapshot, QueryIsTrilinearItsGradientMatchesFiniteDifferencesBatchAgrees) {
  const auto snapshot = randomSnapshot(4);
  const GridSpec& g = snapshot->grid();
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> frac(0.05, 0.95);  // away from cell-centre planes
  const int n = 2000;
  std::vector<Vector3d> points(n), batch_gradients(n);
  std::vector<double> batch(n), batch_only(n);
  for (Vector3d& p : points)
    for (int a = 0; a < 3; ++a) {  // cell-centre coordinates i + f, i in [0, size - 2]
      const int i = std::uniform_int_distribution<int>(0, g.size[a] - 2)(rng);
      p[a] = g.min_corner[a] + (i + 0.5 + frac(rng)) * g.resolution;
    }
  snapshot->distances(points.data(), n, batch.data(), batch_gradients.data());
  snapshot->distances(points.data(), n, batch_only.data(), nullptr);
  const double h = 1e-6;
  for (int k = 0; k < n; ++k) {
    const Vector3d& p = points[k];
    Vector3d gradient;
    const double d = snapshot->distance(p, gradient);
    ASSERT_NEAR(d, trilinear(*snapshot, p), 1e-9);
    ASSERT_TRUE(d == snapshot->distance(p) && d == batch[k] && d == batch_only[k] &&
                gradient == batch_gradients[k]);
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
  const Vector3d lo = g.centerOf(Vector3i::Zero());
  const Vector3d hi = g.centerOf(g.size - Vector3i::Ones());
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> wide(-5.0, 5.0);
  for (int k = 0; k < 2000; ++k) {
    const Vector3d p(wide(rng), wide(rng), wide(rng));
    Vector3d gradient;
    const double d = snapshot->distance(p, gradient);
    ASSERT_TRUE(std::isfinite(d) && gradient.allFinite());
    ASSERT_NEAR(d, snapshot->distance(p.cwiseMax(lo).cwiseMin(hi)), 1e-12);
    ASSERT_NEAR(d, trilinear(*snapshot, p), 1e-9);
    for (int a = 0; a < 3; ++a)  // constant along a clamped axis
      ASSERT_TRUE((p[a] >= lo[a] && p[a] <= hi[a]) || gradient[a] == 0.0) << "axis " << a;
  }
  const double inf = std::numeric_limits<double>::infinity();
  for (const double far : {1e9, -1e300, inf, -inf, std::nan("")}) {
    Vector3d gradient;
    const double d = snapshot->distance(Vector3d(far, 1.0, far), gradient);
    EXPECT_TRUE(gradient.allFinite() && d >= 0.0 && d <= snapshot->maxDistance()) << far;
  }
}

TEST(DistanceFieldSnapshot, KeepsItsDistancesWhileTheFieldMovesOn) {
  GridSpec g = smallGrid();
  g.size.z() = 1;  // a single-cell axis is interpolated as constant along it
  DistanceField field(g, kSmallMax);
  const int64_t obstacle = g.index(4, 4, 0);
  field.setOccupiedIndex(obstacle, true);
  field.update();
  const auto before = std::make_shared<const DistanceFieldSnapshot>(field, 1, 0.0);
  field.setOccupiedIndex(obstacle, false);
  field.update();
  EXPECT_EQ(DistanceFieldSnapshot(field, 2, 0.1).cellDistance(obstacle), float(kSmallMax));
  EXPECT_EQ(before->cellDistance(obstacle), 0.0f);
  // p is at t = (0.2, 0.3) between (5,4), (6,4), (5,5), (6,5): 1, 2, sqrt 2, sqrt 5 cells.
  const double expected = 0.1 * (0.8 * 0.7 * 1 + 0.2 * 0.7 * 2 + 0.8 * 0.3 * std::sqrt(2.0) +
                                 0.2 * 0.3 * std::sqrt(5.0));
  Vector3d gradient;
  const Vector3d p = g.centerOf(Vector3i(5, 4, 0)) + Vector3d(0.02, 0.03, 0.7);
  EXPECT_NEAR(before->distance(p, gradient), expected, 1e-6);
  EXPECT_EQ(gradient.z(), 0.0);
}

}  // namespace
}  // namespace craneassist::perception
