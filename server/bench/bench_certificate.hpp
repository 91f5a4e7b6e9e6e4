// A throw-away certificate for the benchmarks' TLS runs: an ECDSA P-256 key and a
// self-signed certificate for 127.0.0.1, valid for a day, written as PEM into a fresh
// temporary folder (removed by the caller). The same kind deploy/make-cert.sh makes,
// built with OpenSSL's API so that an installed binary needs no script.
#pragma once

#include <string>

namespace craneassist::bench {

struct BenchCertificate {
  std::string dir, certificate, private_key;
};

// Throws std::runtime_error naming the OpenSSL step that failed.
BenchCertificate writeBenchCertificate();

}  // namespace craneassist::bench
