#include "server/token_command.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "server/server_config.hpp"
#include "server/tokens.hpp"

namespace craneassist::server {

namespace fs = std::filesystem;

namespace {

nlohmann::ordered_json readOrdered(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the server configuration");
  try {
    return nlohmann::ordered_json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": invalid JSON: " + e.what());
  }
}

// Writes `text` to `path` through a file beside it: written, flushed to disk, then renamed
// over the old one, so a crash leaves either the old file or the new one.
void replaceFile(const std::string& path, const std::string& text, mode_t mode) {
  const std::string tmp = path + ".token-add.tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, mode);
  if (fd < 0) throw std::runtime_error(tmp + ": cannot create: " + std::strerror(errno));
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      throw std::runtime_error(tmp + ": cannot write: " + std::strerror(err));
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fchmod(fd, mode) != 0 || ::fsync(fd) != 0 || ::close(fd) != 0) {
    ::unlink(tmp.c_str());
    throw std::runtime_error(tmp + ": cannot finish: " + std::strerror(errno));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw std::runtime_error(path + ": cannot replace: " + std::strerror(err));
  }
}

}  // namespace

int runTokenAddCommand(const TokenAddOptions& o) {
  if (o.role != "operator" && o.role != "viewer") throw std::runtime_error("--role must be operator or viewer");
  loadServerConfig(o.config_file);  // the file as it is must be valid: nothing is added to a broken one
  nlohmann::ordered_json j = readOrdered(o.config_file);
  nlohmann::ordered_json& list = j["tokens"][o.role];
  const std::string token = newToken();
  list.push_back(nlohmann::ordered_json::parse(storedTokenJson(hashedToken(token, o.label)).dump()));
  const std::string text = j.dump(2) + "\n";
  // The new file checked as the service will read it, before it replaces the old one.
  const std::string base = fs::absolute(o.config_file).parent_path().string();
  const ServerConfig check = parseServerConfig(nlohmann::json::parse(text), base);
  checkWebRootHoldsNoConfiguration(check, fs::absolute(o.config_file).string());
  if (!tokenOpens(o.role == "operator" ? check.operator_tokens : check.viewer_tokens, token)) {
    throw std::logic_error("the new token does not open its role in the file written");
  }
  struct stat st{};
  const mode_t mode = ::stat(o.config_file.c_str(), &st) == 0 ? (st.st_mode & 07777) : 0600;
  replaceFile(o.config_file, text, mode);
  std::fprintf(stderr,
               "craneassist token add: a new %s token%s%s%s, its hash written to %s (%zu %s token%s now, %zu plain).\n"
               "craneassist token add: the token is shown this once; give it to its holder now.\n",
               o.role.c_str(), o.label.empty() ? "" : " for \"", o.label.c_str(), o.label.empty() ? "" : "\"",
               o.config_file.c_str(), list.size(), o.role.c_str(), list.size() == 1 ? "" : "s",
               plainTokenCount(o.role == "operator" ? check.operator_tokens : check.viewer_tokens));
  std::printf("%s\n", token.c_str());
  return 0;
}

}  // namespace craneassist::server
