// libFuzzer target: a WebSocket text frame from a client, parsed and checked against the
// protocol's schemas. Every input must end in a message or a ParseError; an exception or
// a sanitizer report is a finding.
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <variant>

#include "protocol/messages.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace p = craneassist::protocol;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const p::ParseResult result = p::parseClientMessage(text);
  if (const auto* m = std::get_if<p::ClientMessage>(&result)) {
    // What the hub does next with a parsed message.
    (void)p::typeName(*m);
    (void)p::commandId(*m);
    (void)p::isCommand(*m);
  }
  return 0;
}
