// Point-cloud files: round trips through both formats, and every kind of bad input
// refused with a message that names the file and the line.
#include "perception/point_cloud_io.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <unistd.h>

namespace craneassist::perception {
namespace {

namespace fs = std::filesystem;

// A fresh directory per test, removed afterwards.
class PointCloudIo : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    dir_ = fs::temp_directory_path() / ("craneassist_pcio_" + std::to_string(::getpid()) + "_" + name);
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string path(const std::string& file) const { return (dir_ / file).string(); }
  std::string write(const std::string& file, const std::string& content) const {
    std::ofstream(path(file), std::ios::binary) << content;
    return path(file);
  }
  // The message of the PointCloudError that reading `file` throws ("" if none).
  std::string cloudError(const std::string& file) const {
    try {
      readPointCloud(path(file));
    } catch (const PointCloudError& e) {
      return e.what();
    }
    return "";
  }

  fs::path dir_;
};

PointCloud sampleCloud() {
  PointCloud cloud;
  cloud.points = {{1.0f, -2.5f, 3.25f}, {0.1f, 0.2f, 0.3f}, {-1e-7f, 123456.789f, -0.0f},
                  {std::numeric_limits<float>::max(), std::numeric_limits<float>::denorm_min(), 7.0f}};
  cloud.origin = {0.25, -0.125, 3.2};
  cloud.stamp = 12.345678901234;
  return cloud;
}

TEST_F(PointCloudIo, TextRoundTripReproducesPointsOriginAndStampExactly) {
  const PointCloud cloud = sampleCloud();
  writePointCloud(path("scan.txt"), cloud);
  const PointCloud read = readPointCloud(path("scan.txt"));
  ASSERT_EQ(read.points.size(), cloud.points.size());
  for (std::size_t i = 0; i < cloud.points.size(); ++i) EXPECT_EQ(read.points[i], cloud.points[i]) << i;
  EXPECT_EQ(read.origin, cloud.origin);
  EXPECT_EQ(read.stamp, cloud.stamp);
}

TEST_F(PointCloudIo, BinaryPcdRoundTripReproducesPointsAndOrigin) {
  const PointCloud cloud = sampleCloud();
  writePointCloud(path("scan.pcd"), cloud);
  std::ifstream in(path("scan.pcd"));
  std::string header((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(header.find("DATA binary"), std::string::npos);
  const PointCloud read = readPointCloud(path("scan.pcd"));
  ASSERT_EQ(read.points.size(), cloud.points.size());
  for (std::size_t i = 0; i < cloud.points.size(); ++i) EXPECT_EQ(read.points[i], cloud.points[i]) << i;
  // PCD keeps the viewpoint in single precision and has no time stamp.
  EXPECT_TRUE(read.origin.isApprox(cloud.origin.cast<float>().cast<double>(), 0.0));
  EXPECT_EQ(read.stamp, 0.0);
}

TEST_F(PointCloudIo, ReadsAsciiPcdWithViewpointAndSkipsNoReturnPoints) {
  write("ascii.PCD",
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
        "COUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 1 2 3 1 0 0 0\nPOINTS 3\nDATA ascii\n"
        "1 2 3\nnan nan nan\n-4 5.5 6\n");
  const PointCloud read = readPointCloud(path("ascii.PCD"));
  ASSERT_EQ(read.points.size(), 2u);
  EXPECT_EQ(read.points[0], Eigen::Vector3f(1, 2, 3));
  EXPECT_EQ(read.points[1], Eigen::Vector3f(-4, 5.5f, 6));
  EXPECT_EQ(read.origin, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(readPointList(path("ascii.PCD")).size(), 2u);
}

// Found by fuzz_point_cloud (fuzz/regressions/fuzz_point_cloud/): a header whose FIELDS
// line runs into HEIGHT made PCL's parser throw std::out_of_range through readPointCloud,
// which ended `craneassist edf` with terminate. It is a PointCloudError naming the file.
TEST_F(PointCloudIo, APcdHeaderThatPclCannotConvertIsAnErrorNamingTheFile) {
  const std::string file = path("mangled.pcd");
  {
    // The NUL in the DATA line, byte for byte as the fuzzer found it.
    std::string content = "# .OCD v0.7 - Point Cloqd Data file format\nVERSION 0.7\nFIELDSHEIGHT 0zVIEW 0 0 0\nPOINTS 3\nDATA";
    content.push_back('\0');
    content += "ascii\n1 2 3\n4 5 6\nnan nan nan\n";
    std::ofstream(file, std::ios::binary | std::ios::trunc) << content;
  }
  const std::string e = cloudError("mangled.pcd");
  EXPECT_EQ(e.rfind(file, 0), 0u) << e;
  EXPECT_NE(e.find("PCD"), std::string::npos) << e;
}

TEST_F(PointCloudIo, TextAcceptsCommentsBlankLinesTabsAndCrLf) {
  write("ok.txt", "# a comment\n\n  1 2 3\r\n\t-1.5e2\t+0.25   4\n   # indented comment\n5 6 7");
  const PointCloud read = readPointCloud(path("ok.txt"));
  ASSERT_EQ(read.points.size(), 3u);
  EXPECT_EQ(read.points[1], Eigen::Vector3f(-150, 0.25f, 4));
  EXPECT_EQ(read.points[2], Eigen::Vector3f(5, 6, 7));
  EXPECT_EQ(read.origin, Eigen::Vector3d::Zero());
  EXPECT_EQ(read.stamp, 0.0);
}

TEST_F(PointCloudIo, PointListKeepsDoublePrecisionAndIgnoresHeaderComments) {
  write("query.txt", "# origin not numbers here\n0.12345678901234567 -2 1e300\n");
  const auto points = readPointList(path("query.txt"));
  ASSERT_EQ(points.size(), 1u);
  EXPECT_EQ(points[0], Eigen::Vector3d(0.12345678901234567, -2, 1e300));
}

TEST_F(PointCloudIo, NonNumericLineIsRefusedWithFileAndLineNumber) {
  write("cloud.txt", "# header\n0 0 0\n\n1 1 1\n2 2 2\n3 3 3\n1.0 abc 2\n4 4 4\n");
  EXPECT_EQ(cloudError("cloud.txt"), path("cloud.txt") + ":7: expected three numbers 'x y z', got '1.0 abc 2'");
}

TEST_F(PointCloudIo, WrongNumberOfValuesIsRefusedWithLineNumber) {
  write("two.txt", "1 2 3\n1 2\n");
  EXPECT_EQ(cloudError("two.txt"), path("two.txt") + ":2: expected three numbers 'x y z', got '1 2'");
  write("four.txt", "1 2 3 4\n");
  EXPECT_EQ(cloudError("four.txt"), path("four.txt") + ":1: expected three numbers 'x y z', got '1 2 3 4'");
}

TEST_F(PointCloudIo, TrailingGarbageAndDoubleSignsAreNotNumbers) {
  for (const char* line : {"1 2 3x", "1,0 2 3", "1 2 ++3", "1 2 +-3", "0x10 2 3", "1 2 3;"}) {
    write("bad.txt", std::string("0 0 0\n") + line + "\n");
    EXPECT_EQ(cloudError("bad.txt"), path("bad.txt") + ":2: expected three numbers 'x y z', got '" + line + "'");
  }
}

TEST_F(PointCloudIo, NanAndInfinityAreRefusedNamingTheLine) {
  for (const char* token : {"nan", "NaN", "inf", "-inf", "infinity"}) {
    write("nonfinite.txt", std::string("0 0 0\n0 0 0\n1 ") + token + " 2\n");
    const std::string message = cloudError("nonfinite.txt");
    EXPECT_EQ(message.rfind(path("nonfinite.txt") + ":3: non-finite number '" + token + "'", 0), 0u) << message;
    EXPECT_THROW(readPointList(path("nonfinite.txt")), PointCloudError);
  }
}

TEST_F(PointCloudIo, NumbersBeyondRangeAreRefusedNamingTheLine) {
  write("huge.txt", "1 2 1e400\n");
  EXPECT_EQ(cloudError("huge.txt"), path("huge.txt") + ":1: number '1e400' in '1 2 1e400' is out of range");
  EXPECT_THROW(readPointList(path("huge.txt")), PointCloudError);
  // Fine as a double query point, beyond the float a cloud stores.
  write("float.txt", "\n1 2 1e39\n");
  EXPECT_EQ(cloudError("float.txt"), path("float.txt") + ":2: number '1e39' in '1 2 1e39' is out of range");
  EXPECT_EQ(readPointList(path("float.txt"))[0].z(), 1e39);
  // The float boundary: what rounds to FLT_MAX is kept, what rounds to infinity refused.
  write("edge.txt", "0 0 3.4028235e38\n");
  EXPECT_EQ(readPointCloud(path("edge.txt")).points[0].z(), std::numeric_limits<float>::max());
  write("over.txt", "0 0 -3.4028236e38\n");
  EXPECT_EQ(cloudError("over.txt"), path("over.txt") + ":1: number '-3.4028236e38' in '0 0 -3.4028236e38' is out of range");
  // Underflow is not an error: it reads as (nearly) zero.
  write("tiny.txt", "1 2 1e-400\n");
  EXPECT_EQ(readPointCloud(path("tiny.txt")).points[0].z(), 0.0f);
}

TEST_F(PointCloudIo, MalformedHeaderCommentIsRefusedWithLineNumber) {
  write("header.txt", "# craneassist\n# origin 1 2\n1 2 3\n");
  EXPECT_EQ(cloudError("header.txt"), path("header.txt") + ":2: expected '# origin x y z', got '# origin 1 2'");
  write("stamp.txt", "1 2 3\n# stamp soon\n");
  EXPECT_EQ(cloudError("stamp.txt"), path("stamp.txt") + ":2: expected '# stamp t', got '# stamp soon'");
}

TEST_F(PointCloudIo, FileWithoutPointsIsRefused) {
  write("empty.txt", "");
  EXPECT_EQ(cloudError("empty.txt"), path("empty.txt") + ": no points");
  write("comments.txt", "# origin 0 0 1\n\n# nothing else\n");
  EXPECT_EQ(cloudError("comments.txt"), path("comments.txt") + ": no points");
  write("noreturn.pcd",
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA ascii\nnan nan nan\n");
  EXPECT_EQ(cloudError("noreturn.pcd"), path("noreturn.pcd") + ": no points");
  EXPECT_THROW(readPointList(path("empty.txt")), PointCloudError);
}

TEST_F(PointCloudIo, MissingFileIsRefusedNamingIt) {
  EXPECT_EQ(cloudError("missing.txt"), path("missing.txt") + ": cannot open file");
  EXPECT_EQ(cloudError("missing.pcd"), path("missing.pcd") + ": cannot open file");
  EXPECT_THROW(readPointList(path("missing.txt")), PointCloudError);
  fs::create_directories(dir_ / "folder.txt");
  EXPECT_EQ(cloudError("folder.txt"), path("folder.txt") + ": is a directory, not a point-cloud file");
}

TEST_F(PointCloudIo, CorruptPcdIsRefusedNamingTheFile) {
  write("corrupt.pcd", "this is not a pcd file\n1 2 3\n");
  EXPECT_EQ(cloudError("corrupt.pcd"), path("corrupt.pcd") + ": not a PCD file with fields x y z (no field 'x')");
  write("noz.pcd",
        "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2\n");
  EXPECT_EQ(cloudError("noz.pcd"), path("noz.pcd") + ": not a PCD file with fields x y z (no field 'z')");
  write("double.pcd",
        "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n"
        "DATA ascii\n1 2 3\n");
  EXPECT_EQ(cloudError("double.pcd"), path("double.pcd") + ": PCD field 'x' must be one float (TYPE F, SIZE 4, COUNT 1)");
}

TEST_F(PointCloudIo, EmptyCloudAndUnwritablePathAreRefused) {
  EXPECT_THROW(writePointCloud(path("empty.txt"), PointCloud{}), PointCloudError);
  EXPECT_THROW(writePointCloud(path("empty.pcd"), PointCloud{}), PointCloudError);
  EXPECT_THROW(writePointCloud(path("no/such/dir/scan.txt"), sampleCloud()), PointCloudError);
  EXPECT_THROW(writePointCloud(path("no/such/dir/scan.pcd"), sampleCloud()), PointCloudError);
}

}  // namespace
}  // namespace craneassist::perception
