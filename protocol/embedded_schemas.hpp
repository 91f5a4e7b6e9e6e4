// Internal to protocol/: the schema files of protocol/schema/, compiled into the library by
// embed_schemas.cmake (the generated embedded_schemas.cpp in the build tree).
#pragma once

#include <span>
#include <string_view>

namespace craneassist::protocol::detail {

struct EmbeddedSchema {
  std::string_view type;  // file name without ".schema.json"
  std::string_view text;  // the file's bytes
};

// Every protocol/schema/*.schema.json, sorted by type.
std::span<const EmbeddedSchema> embeddedSchemas();

}  // namespace craneassist::protocol::detail
