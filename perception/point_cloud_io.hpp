// Reading and writing point clouds and point lists (the `craneassist edf` command's
// `--occupied` and `--query` files, recorded scans).
//
// Formats, chosen by the file name's extension (case-insensitive):
//   .pcd   PCL's format through pcl::io (any PCD with x, y, z fields; ascii, binary or
//          binary_compressed). The VIEWPOINT translation is the cloud's origin. PCD has
//          no time stamp: a read cloud has stamp 0. Non-finite points (PCL's encoding of
//          "no return" in organised clouds) are skipped.
//   other  plain text, one point "x y z" a line, numbers separated by blanks or tabs.
//          Blank lines and lines whose first non-blank character is '#' are skipped,
//          except two optional header comments that writePointCloud emits and
//          readPointCloud honours: "# origin x y z" and "# stamp t" (a malformed one is
//          an error, like a malformed point).
//
// Every problem is a PointCloudError whose message starts with the file name and, for a
// bad line, its number: "cloud.txt:7: expected three numbers 'x y z', got '1.0 abc 2'".
// A file without any point is an error ("cloud.txt: no points").
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "perception/point_cloud.hpp"

namespace craneassist::perception {

class PointCloudError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Reads a cloud (.pcd or text). Coordinates beyond float's range are refused.
PointCloud readPointCloud(const std::string& path);

// Writes `.pcd` as binary PCD (origin in VIEWPOINT, the stamp is lost), anything else as
// text with "# origin" and "# stamp" header lines and float-exact coordinates, so that
// readPointCloud(path) reproduces the cloud bit for bit (text) or up to the stamp (PCD).
// An empty cloud is refused: it could not be read back.
void writePointCloud(const std::string& path, const PointCloud& cloud);

// Reads query points in double precision: text with the same rules as readPointCloud
// (header comments are plain comments here), or .pcd.
std::vector<Eigen::Vector3d> readPointList(const std::string& path);

}  // namespace craneassist::perception
