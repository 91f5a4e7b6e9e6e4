#include "server/paths.hpp"

#include <cstdlib>
#include <filesystem>
#include <vector>

namespace craneassist::server {

namespace fs = std::filesystem;

std::string findDataFile(const std::string& relative) {
  std::vector<fs::path> roots;
  if (const char* env = std::getenv("CRANEASSIST_DATA_DIR")) roots.emplace_back(env);
  roots.emplace_back("deploy");
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) roots.push_back(exe.parent_path().parent_path() / "share" / "craneassist");
#ifdef CRANEASSIST_SOURCE_DIR
  roots.push_back(fs::path(CRANEASSIST_SOURCE_DIR) / "deploy");
#endif
  for (const fs::path& root : roots) {
    if (fs::exists(root / relative, ec)) return (root / relative).string();
  }
  return relative;
}

}  // namespace craneassist::server
