#include "server/tokens.hpp"

#include <stdexcept>

#include <nlohmann/json.hpp>
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/rand.h>

#include "control/crane/json_reader.hpp"

namespace craneassist::server {

namespace {

using Digest = std::array<unsigned char, 32>;

Digest saltedSha256(const std::array<unsigned char, 16>& salt, std::string_view token) {
  Digest out{};
  unsigned int length = 0;
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  const bool ok = ctx != nullptr && EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr) == 1 &&
                  EVP_DigestUpdate(ctx, salt.data(), salt.size()) == 1 &&
                  EVP_DigestUpdate(ctx, token.data(), token.size()) == 1 &&
                  EVP_DigestFinal_ex(ctx, out.data(), &length) == 1 && length == out.size();
  EVP_MD_CTX_free(ctx);
  if (!ok) throw std::runtime_error("tokens: SHA-256 failed in OpenSSL");
  return out;
}

// Plain tokens are compared through their SHA-256 too, so both kinds cost the same and a
// comparison of unequal lengths takes no shortcut.
Digest plainDigest(std::string_view token) { return saltedSha256({}, token); }

void randomBytes(unsigned char* out, std::size_t n) {
  if (RAND_bytes(out, static_cast<int>(n)) != 1) throw std::runtime_error("tokens: OpenSSL's random generator failed");
}

template <std::size_t N>
std::string hex(const std::array<unsigned char, N>& bytes) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string s;
  s.reserve(2 * N);
  for (const unsigned char b : bytes) {
    s.push_back(kDigits[b >> 4]);
    s.push_back(kDigits[b & 15]);
  }
  return s;
}

template <std::size_t N>
std::array<unsigned char, N> unhex(const std::string& s, const std::string& path) {
  if (s.size() != 2 * N) config::fail(path, "must be " + std::to_string(2 * N) + " hexadecimal digits");
  auto digit = [&](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    config::fail(path, "must be " + std::to_string(2 * N) + " hexadecimal digits");
  };
  std::array<unsigned char, N> out{};
  for (std::size_t i = 0; i < N; ++i) out[i] = static_cast<unsigned char>(digit(s[2 * i]) * 16 + digit(s[2 * i + 1]));
  return out;
}

}  // namespace

bool tokenOpens(const std::vector<StoredToken>& stored, std::string_view token) {
  const Digest plain = plainDigest(token);
  int matches = 0;
  for (const StoredToken& t : stored) {
    const Digest mine = t.plain ? plainDigest(*t.plain) : t.sha256;
    const Digest theirs = t.plain ? plain : saltedSha256(t.salt, token);
    matches += CRYPTO_memcmp(mine.data(), theirs.data(), mine.size()) == 0 ? 1 : 0;
  }
  return matches > 0;
}

std::string newToken() {
  std::array<unsigned char, 32> bytes{};
  randomBytes(bytes.data(), bytes.size());
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  std::string s;
  unsigned bits = 0, pending = 0;
  for (const unsigned char b : bytes) {
    pending = (pending << 8) | b;
    bits += 8;
    while (bits >= 6) {
      bits -= 6;
      s.push_back(kAlphabet[(pending >> bits) & 63]);
    }
  }
  if (bits > 0) s.push_back(kAlphabet[(pending << (6 - bits)) & 63]);
  return s;
}

StoredToken hashedToken(std::string_view token, std::string label) {
  StoredToken t;
  t.label = std::move(label);
  randomBytes(t.salt.data(), t.salt.size());
  t.sha256 = saltedSha256(t.salt, token);
  return t;
}

StoredToken plainToken(std::string token) {
  StoredToken t;
  t.plain = std::move(token);
  return t;
}

StoredToken parseStoredToken(const nlohmann::json& j, const std::string& path) {
  if (j.is_string()) {
    const std::string s = j.get<std::string>();
    if (s.size() < kMinTokenLength) {
      config::fail(path, "a token must have at least " + std::to_string(kMinTokenLength) + " characters");
    }
    return plainToken(s);
  }
  if (!j.is_object()) {
    config::fail(path, "must be a token (a string) or its hash ({\"salt\", \"sha256\", \"label\"}, as `craneassist token add` writes it)");
  }
  config::Reader r(j, path);
  StoredToken t;
  t.salt = unhex<16>(r.string("salt"), r.pathOf("salt"));
  t.sha256 = unhex<32>(r.string("sha256"), r.pathOf("sha256"));
  if (r.has("label")) t.label = r.string("label");
  r.finish();
  return t;
}

nlohmann::json storedTokenJson(const StoredToken& t) {
  if (t.plain) return *t.plain;
  nlohmann::json j = {{"salt", hex(t.salt)}, {"sha256", hex(t.sha256)}};
  if (!t.label.empty()) j["label"] = t.label;
  return j;
}

std::string sha256Hex(std::string_view data) {
  Digest d{};
  unsigned int length = 0;
  if (EVP_Digest(data.data(), data.size(), d.data(), &length, EVP_sha256(), nullptr) != 1 || length != d.size()) {
    throw std::runtime_error("SHA-256 failed in OpenSSL");
  }
  return hex(d);
}

std::size_t plainTokenCount(const std::vector<StoredToken>& stored) {
  std::size_t n = 0;
  for (const StoredToken& t : stored) n += t.plain ? 1 : 0;
  return n;
}

std::string firstPlainToken(const std::vector<StoredToken>& stored) {
  for (const StoredToken& t : stored) {
    if (t.plain) return *t.plain;
  }
  throw std::runtime_error("the configuration holds no plain token for this role (its tokens are hashed)");
}

}  // namespace craneassist::server
