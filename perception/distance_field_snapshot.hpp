// An immutable copy of a distance field's distances: what the MPC and the planner query.
//
// Perception builds one after each DistanceField::update() and publishes it as a
// std::shared_ptr<const DistanceFieldSnapshot>; the control loop keeps the one it holds
// for a whole cycle while the next is being built, so no reader ever sees a field that is
// half updated and nobody locks anybody's internals.
//
// Queries interpolate trilinearly between cell centres, and the gradient is the analytic
// gradient of that interpolant (continuous value, piecewise polynomial, the gradient
// jumps where the interpolation cell changes, i.e. across cell-centre planes). Queries
// are const, allocate nothing and are safe from any number of threads.
#pragma once

#include "perception/distance_field.hpp"
#include "perception/voxel_grid.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

namespace craneassist::perception {

// Observed space (policy not_known_free, DESIGN.md "Observed space"): a snapshot may carry
// a second field, the distance to unobserved space (never observed within reach and not
// swept by the crane); not known free is occupied or unobserved, and the distance to it
// the smaller of the two. distance() is then the effective distance,
// min(occupied, unobserved + relief) per cell: unobserved space is an
// obstacle that may be approached `relief` closer than occupied space (so a margin eps to
// the effective distance is eps to occupied space and eps - relief to unobserved space).
// The per-cell minimum is computed once per snapshot and interpolated like one field: a
// query costs what a single field's does, and between cell centres the value is at most
// the smaller of the two fields' interpolants (trilinear weights are non-negative), never
// more. Every consumer (planner, MPC, joystick gate, status) sees it through distance();
// occupiedDistance() and notKnownFreeDistance() tell which one binds.
// Recycled float arrays of one length for snapshots: perception publishes one snapshot
// per scan (12.8 MB per field on the shipped grid), and without recycling each is a fresh
// allocation, freed by whichever reader lets go last (the control thread, say), which
// makes the resident memory jump by whole snapshots. A released array goes back onto the
// free list under a short lock instead. The pool holds as many arrays as were ever alive
// at once. A buffer keeps its pool alive.
class SnapshotBufferPool : public std::enable_shared_from_this<SnapshotBufferPool> {
 public:
  struct Release {
    std::shared_ptr<SnapshotBufferPool> pool;  // null: delete[]
    void operator()(float* p) const;
  };
  using Buffer = std::unique_ptr<float[], Release>;

  static std::shared_ptr<SnapshotBufferPool> make(std::size_t floats);
  ~SnapshotBufferPool();
  SnapshotBufferPool(const SnapshotBufferPool&) = delete;
  SnapshotBufferPool& operator=(const SnapshotBufferPool&) = delete;
  Buffer acquire();
  std::size_t floats() const { return floats_; }
  std::size_t arrays() const;  // allocated so far

 private:
  explicit SnapshotBufferPool(std::size_t floats) : floats_(floats) {}
  std::size_t floats_;
  mutable std::mutex mutex_;
  std::vector<float*> free_;
  std::size_t allocated_ = 0;
};

class DistanceFieldSnapshot {
 public:
  // Copies the field's distances (one memcpy of floats); `version` and `stamp` (seconds,
  // the time of the data the field was built from) are carried along for the readers.
  DistanceFieldSnapshot(const DistanceField& field, std::uint64_t version, double stamp);
  // With the unobserved field (null: none, as the constructor above).
  // `pool` (may be null) supplies the arrays; it must hold arrays of the grid's cell count.
  DistanceFieldSnapshot(const DistanceField& occupied, const DistanceField* unobserved, double relief,
                        std::uint64_t version, double stamp,
                        const std::shared_ptr<SnapshotBufferPool>& pool = nullptr);

  std::uint64_t version() const { return version_; }
  double stamp() const { return stamp_; }
  const GridSpec& grid() const { return grid_; }
  double maxDistance() const { return max_distance_; }

  // The cell's effective distance, metres.
  float cellDistance(int64_t index) const { return effective_ ? effective_[index] : distances_[index]; }
  // Whether the snapshot knows what has been seen (an unobserved field).
  bool tracksObservedSpace() const { return unobserved_ != nullptr; }
  // The cell is not known free (without the field: occupied).
  bool cellNotKnownFree(int64_t index) const {
    return distances_[index] <= 0.0f || cellUnobserved(index);
  }
  // The cell is unobserved: not known free, yet not occupied (false without the field).
  bool cellUnobserved(int64_t index) const { return unobserved_ && unobserved_[index] <= 0.0f; }
  double relief() const { return relief_; }

  // Trilinear interpolation of the cell-centre distances at p (world frame, metres).
  // Points outside the grid, or within half a cell of its border, are first clamped per
  // axis to the box spanned by the outermost cell centres, so values are always defined,
  // finite and in [0, maxDistance()]. Along a clamped axis the value does not change, so
  // that gradient component is 0; an axis with a single cell is always clamped.
  double distance(const Eigen::Vector3d& p) const;
  double distance(const Eigen::Vector3d& p, Eigen::Vector3d& gradient) const;

  // The two fields apart (both equal to distance() without an unobserved field).
  double occupiedDistance(const Eigen::Vector3d& p) const;
  // min(occupied, unobserved), each interpolated; without the relief.
  double notKnownFreeDistance(const Eigen::Vector3d& p) const;
  // Whether unobserved space, not an occupied cell, is what the effective distance at p
  // measures (false without the field).
  bool unobservedBinds(const Eigen::Vector3d& p) const;

  // Batched: out[i] = distance(points[i], gradients[i]) for 0 <= i < n; `gradients` may
  // be nullptr when only distances are wanted.
  void distances(const Eigen::Vector3d* points, int n, double* out,
                 Eigen::Vector3d* gradients) const;

  // Which of the snapshot's fields a batched query reads. Without the unobserved field
  // all three are the occupied one; kUnobserved is then the field's cap everywhere
  // (nothing unobserved), so a consumer with a term of its own for unobserved space
  // (the MPC) reads kOccupied and kUnobserved apart.
  enum class Field { kEffective, kOccupied, kUnobserved };
  void distances(Field field, const Eigen::Vector3d* points, int n, double* out,
                 Eigen::Vector3d* gradients) const;

  // Wall time of the constructor's copy, ms.
  double copyMilliseconds() const { return copy_ms_; }

 private:
  // The interpolation cell of a query and its weights, shared by both fields.
  struct Stencil {
    int64_t base = 0, sx = 0, sy = 0, sz = 0;
    double t[3] = {0, 0, 0};
    bool free_axis[3] = {false, false, false};
  };
  Stencil stencil(const Eigen::Vector3d& p) const;
  template <bool kWithGradient>
  double sample(const float* field, const Stencil& s, Eigen::Vector3d* gradient) const;
  template <bool kWithGradient>
  double interpolate(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const;

  GridSpec grid_;
  double max_distance_;
  std::uint64_t version_;
  double stamp_;
  double copy_ms_ = 0;
  double inv_resolution_;
  Eigen::Vector3d first_centre_;  // world position of cell (0,0,0)'s centre
  int64_t stride_y_, stride_z_;
  SnapshotBufferPool::Buffer distances_;
  SnapshotBufferPool::Buffer unobserved_;  // distances to unobserved space, null without the field
  SnapshotBufferPool::Buffer effective_;   // min(occupied, unobserved + relief) per cell, likewise
  double relief_ = 0;
  double unobserved_max_ = 0;  // m, the unobserved field's cap
};

}  // namespace craneassist::perception
