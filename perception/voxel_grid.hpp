// A dense, bounded, axis-aligned voxel grid: the index space shared by the distance
// field and its snapshots.
//
// Cell (x, y, z) is the half-open box min_corner + resolution * [x, x+1) x [y, y+1) x
// [z, z+1); its centre is min_corner + resolution * (x + 0.5, y + 0.5, z + 0.5). The
// grid holds size.x * size.y * size.z cells, stored x fastest:
//   index(x, y, z) = x + size.x * (y + size.y * z).
// Cells outside 0 <= c < size do not exist; nothing here clamps silently.
#pragma once

#include <Eigen/Core>

#include <cstdint>

namespace craneassist::perception {

struct GridSpec {
  // World position of the lower corner of cell (0,0,0), m.
  Eigen::Vector3d min_corner = Eigen::Vector3d::Zero();
  double resolution = 0.1;                         // edge length of a cell, m
  Eigen::Vector3i size = Eigen::Vector3i::Zero();  // cells along x, y, z

  int64_t cellCount() const {
    return int64_t{size.x()} * int64_t{size.y()} * int64_t{size.z()};
  }

  // Dense index, x fastest. Only meaningful for cells that contains() accepts.
  int64_t index(int x, int y, int z) const {
    return int64_t{x} + int64_t{size.x()} * (int64_t{y} + int64_t{size.y()} * int64_t{z});
  }
  int64_t index(const Eigen::Vector3i& c) const { return index(c.x(), c.y(), c.z()); }

  // The inverse of index() for 0 <= i < cellCount().
  Eigen::Vector3i cellAt(int64_t i) const;

  // floor((p - min_corner) / resolution) per axis, not clamped: a point outside the grid
  // maps to a cell that contains() rejects.
  Eigen::Vector3i cellOf(const Eigen::Vector3d& p) const;

  bool contains(const Eigen::Vector3i& c) const {
    return c.x() >= 0 && c.y() >= 0 && c.z() >= 0 && c.x() < size.x() && c.y() < size.y() &&
           c.z() < size.z();
  }

  Eigen::Vector3d centerOf(const Eigen::Vector3i& c) const;

  // True when resolution is positive and finite, every size is positive and the cell
  // count fits a 32-bit index (what the distance field stores).
  bool valid() const;

  // The smallest grid with its lower corner at `min` whose cells cover the half-open box
  // [min, max): size = ceil((max - min) / resolution) per axis, at least one cell.
  // 20 x 20 x 8 m at 0.1 m gives 200 x 200 x 80 cells (not dynamicEDT3D's inclusive
  // 201 x 201 x 81). Throws std::invalid_argument for resolution <= 0 or max < min.
  static GridSpec around(const Eigen::Vector3d& min, const Eigen::Vector3d& max,
                         double resolution);
};

}  // namespace craneassist::perception
