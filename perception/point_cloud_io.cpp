#include "perception/point_cloud_io.hpp"

// PCL's point types use anonymous structs, which -Wpedantic flags inside PCL's headers
// when they are not included as system headers.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpedantic"
#include <pcl/exceptions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#pragma GCC diagnostic pop

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdint>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <string_view>

namespace craneassist::perception {
namespace {

[[noreturn]] void failIn(const std::string& path, const std::string& problem) {
  throw PointCloudError(path + ": " + problem);
}

[[noreturn]] void failLine(const std::string& path, int line, const std::string& problem) {
  throw PointCloudError(path + ":" + std::to_string(line) + ": " + problem);
}

bool isPcd(const std::string& path) {
  if (path.size() < 4) return false;
  std::string ext = path.substr(path.size() - 4);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".pcd";
}

// Opens `path` for reading or fails with a message naming it.
std::ifstream openForReading(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) failIn(path, "is a directory, not a point-cloud file");
  std::ifstream in(path);
  if (!in) failIn(path, "cannot open file");
  return in;
}

// Long lines are quoted up to this many characters in error messages.
constexpr std::size_t kQuoteLimit = 80;

std::string quote(std::string_view line) {
  if (line.size() <= kQuoteLimit) return "'" + std::string(line) + "'";
  return "'" + std::string(line.substr(0, kQuoteLimit)) + "...'";
}

std::vector<std::string_view> splitBlanks(std::string_view s) {
  std::vector<std::string_view> tokens;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t')) ++i;
    const std::size_t start = i;
    while (i < s.size() && s[i] != ' ' && s[i] != '\t') ++i;
    if (i > start) tokens.push_back(s.substr(start, i - start));
  }
  return tokens;
}

std::string_view trim(std::string_view s) {
  const auto blank = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; };
  while (!s.empty() && blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && blank(s.back())) s.remove_suffix(1);
  return s;
}

// One token as a double: the whole token must be a number (a leading '+' is allowed).
// Returns nullopt for anything that is not a number; NaN and infinities parse and are
// left to the caller, which names them. A number too large for a double (1e400) sets
// `overflow`; one too small (1e-400) reads as the nearest double.
std::optional<double> parseNumber(std::string_view token, bool& overflow) {
  overflow = false;
  if (!token.empty() && token.front() == '+') {
    token.remove_prefix(1);
    if (!token.empty() && (token.front() == '+' || token.front() == '-')) return std::nullopt;
  }
  double value = 0;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (token.empty() || end != token.data() + token.size()) return std::nullopt;
  if (ec == std::errc::result_out_of_range) {
    // from_chars leaves `value` untouched here; strtod tells overflow from underflow.
    value = std::strtod(std::string(token).c_str(), nullptr);
    overflow = std::isinf(value);
    return value;
  }
  if (ec != std::errc()) return std::nullopt;
  return value;
}

// Parses exactly `count` finite numbers of magnitude below `limit` from `tokens`, or
// fails naming the line. `what` describes the expected content ("three numbers 'x y z'").
std::vector<double> finiteNumbers(const std::vector<std::string_view>& tokens, std::size_t count,
                                  const char* what, std::string_view line, const std::string& path,
                                  int line_number, double limit = std::numeric_limits<double>::infinity()) {
  const auto mismatch = [&] {
    failLine(path, line_number, std::string("expected ") + what + ", got " + quote(line));
  };
  if (tokens.size() != count) mismatch();
  std::vector<double> values;
  for (std::string_view token : tokens) {
    bool overflow = false;
    const std::optional<double> v = parseNumber(token, overflow);
    if (!v) mismatch();
    const auto outOfRange = [&] {
      failLine(path, line_number, "number " + quote(token) + " in " + quote(line) + " is out of range");
    };
    if (overflow) outOfRange();
    if (!std::isfinite(*v))
      failLine(path, line_number, "non-finite number " + quote(token) + " in " + quote(line) +
                                      " (coordinates must be finite)");
    if (std::abs(*v) >= limit) outOfRange();
    values.push_back(*v);
  }
  return values;
}

struct TextContent {
  std::vector<Eigen::Vector3d> points;
  std::optional<Eigen::Vector3d> origin;
  std::optional<double> stamp;
};

// The text format. With `headers`, "# origin x y z" and "# stamp t" are read (and must
// be well-formed); otherwise every '#' line is a comment. Point coordinates of
// magnitude `limit` or more are refused.
TextContent readText(const std::string& path, bool headers, double limit) {
  std::ifstream in = openForReading(path);
  TextContent content;
  std::string raw;
  int line_number = 0;
  while (std::getline(in, raw)) {
    ++line_number;
    const std::string_view line = trim(raw);
    if (line.empty()) continue;
    if (line.front() == '#') {
      if (!headers) continue;
      std::vector<std::string_view> tokens = splitBlanks(line.substr(1));
      if (tokens.empty()) continue;
      const std::string_view key = tokens.front();
      tokens.erase(tokens.begin());
      if (key == "origin") {
        const auto v = finiteNumbers(tokens, 3, "'# origin x y z'", line, path, line_number);
        content.origin = Eigen::Vector3d(v[0], v[1], v[2]);
      } else if (key == "stamp") {
        content.stamp = finiteNumbers(tokens, 1, "'# stamp t'", line, path, line_number)[0];
      }
      continue;
    }
    const auto v =
        finiteNumbers(splitBlanks(line), 3, "three numbers 'x y z'", line, path, line_number, limit);
    content.points.emplace_back(v[0], v[1], v[2]);
  }
  if (in.bad()) failIn(path, "read error after line " + std::to_string(line_number));
  if (content.points.empty()) failIn(path, "no points");
  return content;
}

struct PcdContent {
  std::vector<Eigen::Vector3d> points;
  Eigen::Vector3d origin;
};

PcdContent readPcd(const std::string& path) {
  { std::ifstream probe = openForReading(path); }  // a clear message before PCL's own
  // Check the header first: PCL 1.13 crashes on some malformed files (no FIELDS, no
  // POINTS), and silently reads zeros for x y z fields of another type.
  pcl::PCDReader reader;
  pcl::PCLPointCloud2 header;
  pcl::PointCloud<pcl::PointXYZ> cloud;
  try {
    if (reader.readHeader(path, header) < 0) failIn(path, "cannot read the PCD header");
    for (const char* name : {"x", "y", "z"}) {
      const auto field = std::find_if(header.fields.begin(), header.fields.end(),
                                      [&](const pcl::PCLPointField& f) { return f.name == name; });
      if (field == header.fields.end())
        failIn(path, std::string("not a PCD file with fields x y z (no field '") + name + "')");
      if (field->datatype != pcl::PCLPointField::FLOAT32 || field->count != 1)
        failIn(path, std::string("PCD field '") + name + "' must be one float (TYPE F, SIZE 4, COUNT 1)");
    }
    if (static_cast<std::uint64_t>(header.width) * header.height == 0) failIn(path, "no points");
    if (pcl::io::loadPCDFile<pcl::PointXYZ>(path, cloud) < 0) failIn(path, "cannot read the PCD data");
  } catch (const PointCloudError&) {
    throw;
  } catch (const pcl::PCLException& e) {
    failIn(path, std::string("cannot read PCD: ") + e.what());
  } catch (const std::exception& e) {
    // PCL's header parser lets the standard library's conversions throw through it (a
    // malformed HEIGHT gave std::out_of_range; found by fuzz_point_cloud).
    failIn(path, std::string("cannot read the PCD header: ") + e.what());
  }
  PcdContent content;
  content.origin = cloud.sensor_origin_.head<3>().cast<double>();
  content.points.reserve(cloud.size());
  for (const pcl::PointXYZ& p : cloud.points)
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) content.points.emplace_back(p.x, p.y, p.z);
  if (content.points.empty()) failIn(path, "no points");
  return content;
}

void writePcd(const std::string& path, const PointCloud& cloud) {
  pcl::PointCloud<pcl::PointXYZ> out;
  out.points.reserve(cloud.points.size());
  for (const Eigen::Vector3f& p : cloud.points) out.points.emplace_back(p.x(), p.y(), p.z());
  out.width = static_cast<std::uint32_t>(out.points.size());
  out.height = 1;
  out.is_dense = true;
  out.sensor_origin_ = Eigen::Vector4f(static_cast<float>(cloud.origin.x()), static_cast<float>(cloud.origin.y()),
                                       static_cast<float>(cloud.origin.z()), 0.0f);
  out.sensor_orientation_ = Eigen::Quaternionf::Identity();
  try {
    if (pcl::io::savePCDFileBinary(path, out) < 0) failIn(path, "cannot write PCD file");
  } catch (const pcl::PCLException& e) {
    failIn(path, std::string("cannot write PCD file: ") + e.what());
  }
}

void writeText(const std::string& path, const PointCloud& cloud) {
  std::FILE* file = std::fopen(path.c_str(), "w");
  if (!file) failIn(path, "cannot open file for writing");
  bool ok = std::fprintf(file, "# craneassist point cloud: x y z a line, world frame, m\n") > 0;
  ok = ok && std::fprintf(file, "# origin %.17g %.17g %.17g\n# stamp %.17g\n", cloud.origin.x(), cloud.origin.y(),
                          cloud.origin.z(), cloud.stamp) > 0;
  // %.9g prints a float exactly enough to read back the same float.
  for (std::size_t i = 0; ok && i < cloud.points.size(); ++i) {
    const Eigen::Vector3f& p = cloud.points[i];
    ok = std::fprintf(file, "%.9g %.9g %.9g\n", static_cast<double>(p.x()), static_cast<double>(p.y()),
                      static_cast<double>(p.z())) > 0;
  }
  ok = (std::fclose(file) == 0) && ok;
  if (!ok) failIn(path, "write error");
}

}  // namespace

PointCloud readPointCloud(const std::string& path) {
  PointCloud cloud;
  std::vector<Eigen::Vector3d> points;
  if (isPcd(path)) {
    PcdContent content = readPcd(path);
    points = std::move(content.points);
    cloud.origin = content.origin;
  } else {
    // The cloud stores floats: refuse what would round to infinity, i.e. from FLT_MAX plus
    // half its ulp (2^128 - 2^103) on.
    const double float_limit = std::ldexp(1.0, 128) - std::ldexp(1.0, 103);
    TextContent content = readText(path, true, float_limit);
    points = std::move(content.points);
    cloud.origin = content.origin.value_or(Eigen::Vector3d::Zero());
    cloud.stamp = content.stamp.value_or(0.0);
  }
  cloud.points.reserve(points.size());
  for (const Eigen::Vector3d& p : points) cloud.points.push_back(p.cast<float>());
  return cloud;
}

void writePointCloud(const std::string& path, const PointCloud& cloud) {
  if (cloud.points.empty()) failIn(path, "refusing to write an empty cloud (it would not read back)");
  if (isPcd(path)) writePcd(path, cloud);
  else writeText(path, cloud);
}

std::vector<Eigen::Vector3d> readPointList(const std::string& path) {
  if (isPcd(path)) return readPcd(path).points;
  return readText(path, false, std::numeric_limits<double>::infinity()).points;
}

}  // namespace craneassist::perception
