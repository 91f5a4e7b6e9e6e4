// The tokens that open a role (server.json `tokens.operator`, `tokens.viewer`). A token is
// stored as a salted SHA-256 hash, which is what `craneassist token add` writes, or as
// plain text: the shipped simulation's demo tokens, warned about at start. A presented
// token is hashed with each entry's salt and compared with every entry in constant time,
// so neither the comparison nor the list's order tells an attacker how close a guess came.
//
// Why one SHA-256 and not a slow password hash: a token that `token add` makes is 256
// random bits, which no offline search can guess, so a slow hash would protect nothing and
// would let a flood of hellos buy CPU time on the crane's computer. A person's chosen
// password would need the slow hash; tokens here are never chosen by a person.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace craneassist::server {

struct StoredToken {
  std::string label;                       // whom it was given to ("cab tablet 2"); may be empty
  std::optional<std::string> plain;        // a demo token in clear text; empty for a hashed one
  std::array<unsigned char, 16> salt{};    // random, one per token
  std::array<unsigned char, 32> sha256{};  // SHA-256(salt || token)
};

constexpr std::size_t kMinTokenLength = 16;  // characters, for plain tokens (token add makes 43)

// Whether `token` opens one of `stored`. Every entry is computed and compared whatever the
// outcome (no early exit), each comparison in constant time.
bool tokenOpens(const std::vector<StoredToken>& stored, std::string_view token);

// A new token: 32 bytes from OpenSSL's random generator, base64url without padding (43
// characters, safe in JSON, a header and a form field). Throws std::runtime_error if the
// generator fails.
std::string newToken();

// `token` hashed under a fresh random salt.
StoredToken hashedToken(std::string_view token, std::string label);
StoredToken plainToken(std::string token);

// JSON forms: a string is a plain token; {"salt": 32 hex digits, "sha256": 64 hex digits,
// "label": text (optional)} a hashed one. parseStoredToken throws crane::ConfigError
// naming `path`.
StoredToken parseStoredToken(const nlohmann::json& j, const std::string& path);
nlohmann::json storedTokenJson(const StoredToken& t);

// SHA-256 of `data`, as 64 lowercase hexadecimal digits.
std::string sha256Hex(std::string_view data);

// How many of `stored` are plain (start-up warns about them).
std::size_t plainTokenCount(const std::vector<StoredToken>& stored);

// The first plain token of `stored`, for the benchmarks and the tests, which log in with the
// shipped demo tokens; throws std::runtime_error if there is none.
std::string firstPlainToken(const std::vector<StoredToken>& stored);

}  // namespace craneassist::server
