// The web pages' files over HTTP: a request target resolves to a regular file under the
// web root, or to nothing (the server answers 404 and says no more).
//
// Rules, in order (each refusal is a plain "not found"):
// - the query is cut off; the path must start with one '/' and hold only printable ASCII
//   without '%', '\\' or control characters (the pages need no escaped names, so an
//   encoded or double-encoded "..", a NUL or a backslash never reaches the file system);
// - no empty segment ("//"), no segment that starts with '.' (so "..", ".git", ".env");
// - "/" is index.html, "/dashboard" and "/dashboard/" are dashboard.html;
// - the file's type is one the pages use (html, js, css, svg, png, ico, woff2, json
//   manifest, source maps);
// - the canonical path (symlinks resolved) lies under the canonical root, component by
//   component, and is a regular file.
// Configuration files are never under the web root: loadServerConfig refuses a root that
// holds the configuration (server_config.cpp).
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

namespace craneassist::server::net {

struct StaticFile {
  std::filesystem::path file;  // canonical
  std::string mime;            // Content-Type
};

class StaticFiles {
 public:
  // `web_root` may be empty or missing: then every request is 404.
  explicit StaticFiles(const std::string& web_root);
  bool available() const { return !root_.empty(); }
  const std::filesystem::path& root() const { return root_; }

  std::optional<StaticFile> resolve(std::string_view target) const;

 private:
  std::filesystem::path root_;  // canonical, empty when there is none
};

// The Content-Type of a served file type, nullopt for a type that is not served.
std::optional<std::string> servedMimeType(const std::filesystem::path& file);

// True when `path` (canonical or not) lies inside `dir` (both made canonical as far as
// they exist).
bool isInside(const std::filesystem::path& path, const std::filesystem::path& dir);

}  // namespace craneassist::server::net
