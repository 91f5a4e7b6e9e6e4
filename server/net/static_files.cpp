#include "server/net/static_files.hpp"

#include <algorithm>
#include <system_error>

namespace craneassist::server::net {

namespace fs = std::filesystem;

namespace {

// The request path, checked character by character and segment by segment; the
// relative file name under the root, or nullopt.
std::optional<std::string> relativeName(std::string_view target) {
  if (const auto q = target.find_first_of("?#"); q != std::string_view::npos) target = target.substr(0, q);
  if (target.empty() || target.front() != '/') return std::nullopt;
  for (const char c : target) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x21 || u > 0x7E || c == '%' || c == '\\') return std::nullopt;
  }
  if (target == "/") return "index.html";
  if (target == "/dashboard" || target == "/dashboard/") return "dashboard.html";
  if (target == "/fleet" || target == "/fleet/") return "fleet.html";
  const std::string_view rel = target.substr(1);
  std::size_t start = 0;
  while (start <= rel.size()) {
    const std::size_t end = std::min(rel.find('/', start), rel.size());
    const std::string_view segment = rel.substr(start, end - start);
    if (segment.empty() || segment.front() == '.') return std::nullopt;  // "//", "/x/", "..", ".env"
    start = end + 1;
  }
  return std::string(rel);
}

fs::path canonicalOrEmpty(const fs::path& p) {
  std::error_code ec;
  fs::path c = fs::canonical(p, ec);
  return ec ? fs::path() : c;
}

}  // namespace

std::optional<std::string> servedMimeType(const fs::path& file) {
  std::string e = file.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (e == ".html") return "text/html; charset=utf-8";
  if (e == ".js" || e == ".mjs") return "text/javascript; charset=utf-8";
  if (e == ".css") return "text/css; charset=utf-8";
  if (e == ".svg") return "image/svg+xml";
  if (e == ".png") return "image/png";
  if (e == ".ico") return "image/x-icon";
  if (e == ".woff2") return "font/woff2";
  if (e == ".webmanifest") return "application/manifest+json";
  if (e == ".map") return "application/json";
  return std::nullopt;
}

bool isInside(const fs::path& path, const fs::path& dir) {
  std::error_code ec;
  const fs::path p = fs::weakly_canonical(path, ec);
  if (ec) return false;
  const fs::path d = fs::weakly_canonical(dir, ec);
  if (ec || d.empty()) return false;
  auto pi = p.begin();
  for (auto di = d.begin(); di != d.end(); ++di, ++pi) {
    if (di->empty() && std::next(di) == d.end()) break;  // a trailing separator
    if (pi == p.end() || *pi != *di) return false;
  }
  return true;
}

StaticFiles::StaticFiles(const std::string& web_root) {
  if (web_root.empty()) return;
  std::error_code ec;
  const fs::path c = fs::canonical(web_root, ec);
  if (!ec && fs::is_directory(c, ec)) root_ = c;
}

std::optional<StaticFile> StaticFiles::resolve(std::string_view target) const {
  if (root_.empty()) return std::nullopt;
  const std::optional<std::string> rel = relativeName(target);
  if (!rel) return std::nullopt;
  std::optional<std::string> mime = servedMimeType(*rel);
  if (!mime) return std::nullopt;
  const fs::path file = canonicalOrEmpty(root_ / *rel);  // symlinks resolved: the real file
  if (file.empty() || !isInside(file, root_)) return std::nullopt;
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) return std::nullopt;
  // The real file's own name decides its type too (a link "x.js" to "y.txt" is refused).
  if (servedMimeType(file) != mime) return std::nullopt;
  return StaticFile{file, std::move(*mime)};
}

}  // namespace craneassist::server::net
