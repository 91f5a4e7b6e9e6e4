// Internal to protocol/: a validator for the subset of JSON Schema (draft 2020-12) that the
// protocol's schema files use.
//
// Supported keywords:
//   assertions  type (one name or an array; "integer" is any number without fraction),
//               enum, const, minimum, maximum, exclusiveMinimum, exclusiveMaximum,
//               minLength, maxLength (in Unicode code points), pattern (std::regex,
//               ECMAScript, unanchored search), minItems, maxItems, minProperties, required
//   applicators properties, additionalProperties, propertyNames, prefixItems, items,
//               allOf, anyOf, oneOf, if / then / else, $ref ("#/$defs/<name>" only)
//   annotations $schema (must be draft 2020-12), $id, $defs, $comment, title,
//               description, examples, default (ignored when validating)
// Boolean schemas (true, false) are accepted anywhere a schema is.
// Any other keyword makes compile() throw: the subset cannot drift silently from what the
// files use. A pattern needs a maxLength of at most kMaxPatternLength beside it (std::regex
// recurses per character, so an unbounded string could exhaust the stack).
//
// Errors name the place from the message root: "pose.x: must be ≤ 50", "force[3]: ...",
// "message: must be an object" for the root itself; validation stops at the first error.
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace craneassist::protocol::detail {

inline constexpr std::size_t kMaxPatternLength = 4096;

class CompiledSchema {
 public:
  // Throws std::invalid_argument "<name>: <JSON pointer>: <problem>" for an unsupported
  // keyword, a malformed keyword value or an unresolvable $ref.
  static CompiledSchema compile(const nlohmann::json& schema, std::string_view name);

  // Empty when `instance` conforms, else "field path: problem".
  std::string validate(const nlohmann::json& instance) const;

 private:
  struct Impl;
  explicit CompiledSchema(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

}  // namespace craneassist::protocol::detail
