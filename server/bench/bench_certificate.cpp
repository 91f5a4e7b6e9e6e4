#include "server/bench/bench_certificate.hpp"

#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <memory>
#include <stdexcept>

#include <stdlib.h>

#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>

namespace craneassist::bench {

namespace {

void check(bool ok, const char* step) {
  if (!ok) throw std::runtime_error(std::string("bench certificate: OpenSSL failed at ") + step);
}

void writePem(const std::string& path, const std::function<int(FILE*)>& write) {
  FILE* f = std::fopen(path.c_str(), "w");
  check(f != nullptr, "opening the PEM file");
  const int ok = write(f);
  check(std::fclose(f) == 0 && ok == 1, "writing the PEM file");
}

}  // namespace

BenchCertificate writeBenchCertificate() {
  char dir_template[] = "/tmp/craneassist-bench-tls-XXXXXX";
  check(::mkdtemp(dir_template) != nullptr, "making the folder");
  BenchCertificate out{dir_template, std::string(dir_template) + "/bench.crt", std::string(dir_template) + "/bench.key"};

  std::unique_ptr<EVP_PKEY, decltype(&EVP_PKEY_free)> key(EVP_EC_gen("P-256"), &EVP_PKEY_free);
  check(key != nullptr, "EVP_EC_gen");
  std::unique_ptr<X509, decltype(&X509_free)> cert(X509_new(), &X509_free);
  check(cert != nullptr, "X509_new");
  check(X509_set_version(cert.get(), 2) == 1, "X509_set_version");
  check(ASN1_INTEGER_set(X509_get_serialNumber(cert.get()), 1) == 1, "the serial number");
  check(X509_gmtime_adj(X509_getm_notBefore(cert.get()), 0) != nullptr, "notBefore");
  check(X509_gmtime_adj(X509_getm_notAfter(cert.get()), 24 * 3600) != nullptr, "notAfter");
  check(X509_set_pubkey(cert.get(), key.get()) == 1, "X509_set_pubkey");
  X509_NAME* name = X509_get_subject_name(cert.get());
  check(X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC, reinterpret_cast<const unsigned char*>("127.0.0.1"), -1, -1,
                                   0) == 1,
        "the subject");
  check(X509_set_issuer_name(cert.get(), name) == 1, "the issuer");
  X509V3_CTX ctx;
  X509V3_set_ctx_nodb(&ctx);
  X509V3_set_ctx(&ctx, cert.get(), cert.get(), nullptr, nullptr, 0);
  X509_EXTENSION* san = X509V3_EXT_conf_nid(nullptr, &ctx, NID_subject_alt_name, "IP:127.0.0.1");
  check(san != nullptr, "subjectAltName");
  const int added = X509_add_ext(cert.get(), san, -1);
  X509_EXTENSION_free(san);
  check(added == 1, "X509_add_ext");
  check(X509_sign(cert.get(), key.get(), EVP_sha256()) > 0, "X509_sign");
  writePem(out.private_key, [&](FILE* f) { return PEM_write_PrivateKey(f, key.get(), nullptr, nullptr, 0, nullptr, nullptr); });
  writePem(out.certificate, [&](FILE* f) { return PEM_write_X509(f, cert.get()); });
  return out;
}

}  // namespace craneassist::bench
