// `craneassist token add --role ROLE --config FILE [--label TEXT]`: makes a new token,
// prints it once on stdout, and writes only its salted hash into FILE's tokens.ROLE. The
// file is first checked as a whole (loadServerConfig), the new one written beside it,
// checked again and renamed over it, with the old file's permissions; nothing is written
// when either check fails.
#pragma once

#include <string>

namespace craneassist::server {

struct TokenAddOptions {
  std::string config_file;
  std::string role;   // operator or viewer
  std::string label;  // whom it is for; kept beside the hash
};

// Returns the process exit code; errors throw (the CLI prints them).
int runTokenAddCommand(const TokenAddOptions& options);

}  // namespace craneassist::server
