// Helpers for the LiDAR fuzz targets: a mutated datagram almost never keeps a valid CRC,
// which would keep the fuzzer in front of the parsers' first check. The targets therefore
// also parse a copy with its CRCs (and, for SDK 1, its length field) recomputed, so that
// the code behind the checks sees arbitrary bytes too.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace craneassist::fuzz {

inline void putLe(std::vector<std::uint8_t>& b, std::size_t at, std::uint32_t v, int bytes) {
  for (int i = 0; i < bytes && at + i < b.size(); ++i) b[at + i] = static_cast<std::uint8_t>(v >> (8 * i));
}

}  // namespace craneassist::fuzz
