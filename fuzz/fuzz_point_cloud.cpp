// libFuzzer target: a point-cloud file as `craneassist edf --occupied/--query` reads it.
// The first byte picks the format (even: text, odd: PCD through PCL), the rest is the
// file. Every input must end in a cloud or a PointCloudError naming the file.
#include <cstddef>
#include <cstdint>
#include <fstream>
#include <string>
#include <unistd.h>

#include "perception/point_cloud_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace pc = craneassist::perception;
  if (size < 1) return 0;
  static const std::string base = "/tmp/craneassist_fuzz_cloud_" + std::to_string(::getpid());
  const std::string path = base + ((data[0] & 1) ? ".pcd" : ".txt");
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data) + 1, static_cast<std::streamsize>(size - 1));
  }
  try {
    (void)pc::readPointCloud(path);
  } catch (const pc::PointCloudError&) {
  }
  try {
    (void)pc::readPointList(path);
  } catch (const pc::PointCloudError&) {
  }
  return 0;
}
