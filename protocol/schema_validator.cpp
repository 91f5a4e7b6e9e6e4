#include "protocol/schema_validator.hpp"

#include <cmath>
#include <map>
#include <optional>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <variant>
#include <vector>

namespace craneassist::protocol::detail {

using nlohmann::json;

namespace {

enum TypeBit : unsigned {
  kNull = 1u << 0,
  kBoolean = 1u << 1,
  kObject = 1u << 2,
  kArray = 1u << 3,
  kNumber = 1u << 4,
  kInteger = 1u << 5,
  kString = 1u << 6,
};

constexpr const char* kDraft202012 = "https://json-schema.org/draft/2020-12/schema";
constexpr std::size_t kMaxDepth = 256;        // schema nesting during one validation
constexpr std::size_t kMaxKeyInMessage = 64;  // characters of an instance key quoted in an error

std::optional<unsigned> typeBit(std::string_view name) {
  if (name == "null") return kNull;
  if (name == "boolean") return kBoolean;
  if (name == "object") return kObject;
  if (name == "array") return kArray;
  if (name == "number") return kNumber;
  if (name == "integer") return kInteger;
  if (name == "string") return kString;
  return std::nullopt;
}

std::string formatNumber(double x) {
  std::ostringstream out;
  out.precision(15);
  out << x;
  return out.str();
}

std::size_t codePoints(const std::string& s) {
  std::size_t n = 0;
  for (unsigned char c : s) n += (c & 0xC0u) != 0x80u;  // count every byte but UTF-8 continuations
  return n;
}

// At most `limit` code points of `s`, cut on a code-point boundary, "…" when cut.
std::string shortened(std::string_view s, std::size_t limit) {
  std::size_t points = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if ((static_cast<unsigned char>(s[i]) & 0xC0u) != 0x80u) {
      if (points == limit) return std::string(s.substr(0, i)) + "…";
      ++points;
    }
  }
  return std::string(s);
}

bool isInteger(const json& v) {
  if (v.is_number_integer()) return true;  // signed and unsigned
  if (!v.is_number_float()) return false;
  const double x = v.get<double>();
  return std::isfinite(x) && std::trunc(x) == x;
}

const char* instanceTypeName(const json& v) {
  switch (v.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::object: return "an object";
    case json::value_t::array: return "an array";
    case json::value_t::string: return "a string";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
    case json::value_t::number_float: return "a number";
    default: return "binary";
  }
}

bool matchesType(unsigned types, const json& v) {
  if (types == 0) return true;
  if ((types & kNull) && v.is_null()) return true;
  if ((types & kBoolean) && v.is_boolean()) return true;
  if ((types & kObject) && v.is_object()) return true;
  if ((types & kArray) && v.is_array()) return true;
  if ((types & kNumber) && v.is_number()) return true;
  if ((types & kInteger) && isInteger(v)) return true;
  if ((types & kString) && v.is_string()) return true;
  return false;
}

std::string typeListText(unsigned types) {
  static constexpr std::pair<unsigned, const char*> kNames[] = {
      {kObject, "an object"}, {kArray, "an array"},    {kString, "a string"}, {kNumber, "a number"},
      {kInteger, "an integer"}, {kBoolean, "a boolean"}, {kNull, "null"}};
  std::vector<const char*> names;
  for (const auto& [bit, name] : kNames)
    if (types & bit) names.push_back(name);
  std::string text;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i > 0) text += (i + 1 == names.size()) ? " or " : ", ";
    text += names[i];
  }
  return text;
}

std::string valueListText(const std::vector<json>& values) {
  std::string text;
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (i > 0) text += ", ";
    text += values[i].dump();
  }
  return text;
}

}  // namespace

// One compiled schema object. Indices refer to Impl::nodes.
struct SchemaNode {
  enum class Kind { kTrue, kFalse, kSchema };
  Kind kind = Kind::kTrue;
  std::string label;  // "title", used to name oneOf / anyOf alternatives in errors

  std::optional<std::size_t> ref;
  unsigned types = 0;  // 0: any
  std::optional<json> const_value;
  std::optional<std::vector<json>> enum_values;
  std::optional<double> minimum, maximum, exclusive_minimum, exclusive_maximum;
  std::optional<std::size_t> min_length, max_length;
  std::optional<std::regex> pattern;
  std::string pattern_text;

  std::map<std::string, std::size_t, std::less<>> properties;
  std::optional<std::size_t> additional_properties, property_names, min_properties;
  std::vector<std::string> required;

  std::vector<std::size_t> prefix_items;
  std::optional<std::size_t> items, min_items, max_items;

  std::vector<std::size_t> all_of, any_of, one_of;
  std::optional<std::size_t> if_schema, then_schema, else_schema;
};

struct CompiledSchema::Impl {
  std::string name;
  std::vector<SchemaNode> nodes;  // nodes[0] is the root
};

namespace {

class Compiler {
 public:
  Compiler(const json& root, std::string_view name, std::vector<SchemaNode>& nodes)
      : root_(root), name_(name), nodes_(nodes) {}

  void compileRoot() {
    if (!root_.is_object()) fail("", "the root must be a schema object");
    if (!root_.contains("$schema")) fail("", "\"$schema\" is missing");
    compile(root_, "", true);
    // Definitions nobody references must still be made of supported keywords.
    if (const auto defs = root_.find("$defs"); defs != root_.end())
      for (const auto& [key, value] : defs->items()) resolve("#/$defs/" + key, "/$defs/" + key);
  }

 private:
  [[noreturn]] void fail(const std::string& pointer, const std::string& problem) const {
    throw std::invalid_argument(name_ + ": " + (pointer.empty() ? "(root)" : pointer) + ": " + problem);
  }

  std::size_t reserve() {
    nodes_.emplace_back();
    return nodes_.size() - 1;
  }

  std::size_t compile(const json& schema, const std::string& pointer, bool is_root = false) {
    const std::size_t index = reserve();
    fill(index, schema, pointer, is_root);
    return index;
  }

  std::size_t resolve(const std::string& ref, const std::string& pointer) {
    static const std::string kPrefix = "#/$defs/";
    if (ref.rfind(kPrefix, 0) != 0)
      fail(pointer, "$ref \"" + ref + "\" is not supported (only \"#/$defs/<name>\" within the same file)");
    const std::string def = ref.substr(kPrefix.size());
    const auto defs = root_.find("$defs");
    if (defs == root_.end() || !defs->is_object() || !defs->contains(def))
      fail(pointer, "$ref \"" + ref + "\" names no entry of $defs");
    if (const auto known = refs_.find(def); known != refs_.end()) return known->second;
    const std::size_t index = reserve();
    refs_[def] = index;  // before filling: a definition may refer to itself
    fill(index, (*defs)[def], "/$defs/" + def, false);
    return index;
  }

  std::size_t subschema(const json& value, const std::string& pointer) { return compile(value, pointer); }

  std::vector<std::size_t> schemaList(const json& value, const std::string& pointer, const char* keyword) {
    if (!value.is_array() || value.empty()) fail(pointer, std::string(keyword) + " must be a non-empty array of schemas");
    std::vector<std::size_t> list;
    for (std::size_t i = 0; i < value.size(); ++i) list.push_back(subschema(value[i], pointer + "/" + std::to_string(i)));
    return list;
  }

  double number(const json& value, const std::string& pointer, const char* keyword) const {
    if (!value.is_number()) fail(pointer, std::string(keyword) + " must be a number");
    return value.get<double>();
  }

  std::size_t count(const json& value, const std::string& pointer, const char* keyword) const {
    if (!isInteger(value) || value.get<double>() < 0)
      fail(pointer, std::string(keyword) + " must be a non-negative integer");
    return static_cast<std::size_t>(value.get<double>());
  }

  void fill(std::size_t index, const json& schema, const std::string& pointer, bool is_root) {
    SchemaNode node;
    if (schema.is_boolean()) {
      node.kind = schema.get<bool>() ? SchemaNode::Kind::kTrue : SchemaNode::Kind::kFalse;
      nodes_[index] = std::move(node);
      return;
    }
    if (!schema.is_object()) fail(pointer, "a schema must be an object or a boolean");
    node.kind = SchemaNode::Kind::kSchema;

    for (const auto& [key, value] : schema.items()) {
      const std::string at = pointer + "/" + key;
      if (key == "$schema") {
        if (!is_root) fail(at, "$schema is only allowed at the root");
        if (value != kDraft202012) fail(at, std::string("must be \"") + kDraft202012 + "\"");
      } else if (key == "$id" || key == "$comment" || key == "description") {
        if (!value.is_string()) fail(at, key + " must be a string");
      } else if (key == "title") {
        if (!value.is_string()) fail(at, "title must be a string");
        node.label = value.get<std::string>();
      } else if (key == "examples") {
        if (!value.is_array()) fail(at, "examples must be an array");
      } else if (key == "default") {
        // an annotation only
      } else if (key == "$defs") {
        if (!is_root) fail(at, "$defs is only supported at the root");
        if (!value.is_object()) fail(at, "$defs must be an object");
      } else if (key == "$ref") {
        if (!value.is_string()) fail(at, "$ref must be a string");
        node.ref = resolve(value.get<std::string>(), at);
      } else if (key == "type") {
        const auto add = [&](const json& name) {
          const auto bit = name.is_string() ? typeBit(name.get<std::string>()) : std::nullopt;
          if (!bit) fail(at, "unknown type " + name.dump());
          node.types |= *bit;
        };
        if (value.is_array()) {
          if (value.empty()) fail(at, "type must not be an empty array");
          for (const auto& name : value) add(name);
        } else {
          add(value);
        }
      } else if (key == "const") {
        node.const_value = value;
      } else if (key == "enum") {
        if (!value.is_array() || value.empty()) fail(at, "enum must be a non-empty array");
        node.enum_values = value.get<std::vector<json>>();
      } else if (key == "minimum") {
        node.minimum = number(value, at, "minimum");
      } else if (key == "maximum") {
        node.maximum = number(value, at, "maximum");
      } else if (key == "exclusiveMinimum") {
        node.exclusive_minimum = number(value, at, "exclusiveMinimum");
      } else if (key == "exclusiveMaximum") {
        node.exclusive_maximum = number(value, at, "exclusiveMaximum");
      } else if (key == "minLength") {
        node.min_length = count(value, at, "minLength");
      } else if (key == "maxLength") {
        node.max_length = count(value, at, "maxLength");
      } else if (key == "pattern") {
        if (!value.is_string()) fail(at, "pattern must be a string");
        node.pattern_text = value.get<std::string>();
        try {
          node.pattern.emplace(node.pattern_text, std::regex::ECMAScript);
        } catch (const std::regex_error& e) {
          fail(at, "pattern " + value.dump() + " does not compile: " + e.what());
        }
      } else if (key == "properties") {
        if (!value.is_object()) fail(at, "properties must be an object");
        for (const auto& [name, sub] : value.items()) node.properties[name] = subschema(sub, at + "/" + name);
      } else if (key == "additionalProperties") {
        node.additional_properties = subschema(value, at);
      } else if (key == "propertyNames") {
        node.property_names = subschema(value, at);
      } else if (key == "required") {
        if (!value.is_array()) fail(at, "required must be an array of strings");
        for (const auto& name : value) {
          if (!name.is_string()) fail(at, "required must be an array of strings");
          node.required.push_back(name.get<std::string>());
        }
      } else if (key == "minProperties") {
        node.min_properties = count(value, at, "minProperties");
      } else if (key == "prefixItems") {
        node.prefix_items = schemaList(value, at, "prefixItems");
      } else if (key == "items") {
        node.items = subschema(value, at);
      } else if (key == "minItems") {
        node.min_items = count(value, at, "minItems");
      } else if (key == "maxItems") {
        node.max_items = count(value, at, "maxItems");
      } else if (key == "allOf") {
        node.all_of = schemaList(value, at, "allOf");
      } else if (key == "anyOf") {
        node.any_of = schemaList(value, at, "anyOf");
      } else if (key == "oneOf") {
        node.one_of = schemaList(value, at, "oneOf");
      } else if (key == "if") {
        node.if_schema = subschema(value, at);
      } else if (key == "then") {
        node.then_schema = subschema(value, at);
      } else if (key == "else") {
        node.else_schema = subschema(value, at);
      } else {
        fail(at, "unsupported keyword \"" + key + "\" (protocol/schema_validator.hpp lists the supported subset)");
      }
    }
    if ((node.then_schema || node.else_schema) && !node.if_schema) fail(pointer, "then / else without if");
    if (node.pattern && (!node.max_length || *node.max_length > kMaxPatternLength))
      fail(pointer, "a pattern needs maxLength ≤ " + std::to_string(kMaxPatternLength) + " beside it");
    nodes_[index] = std::move(node);
  }

  const json& root_;
  std::string name_;
  std::vector<SchemaNode>& nodes_;
  std::map<std::string, std::size_t> refs_;  // $defs name -> node
};

// Where the validation is in the instance, rendered only when an error is reported.
class Path {
 public:
  void push(std::string_view key) { segments_.emplace_back(key); }
  void push(std::size_t index) { segments_.emplace_back(index); }
  void pop() { segments_.pop_back(); }

  std::string text() const {
    if (segments_.empty()) return "message";
    std::string out;
    for (const auto& segment : segments_) {
      if (const auto* key = std::get_if<std::string_view>(&segment)) {
        if (!out.empty()) out += '.';
        out += shortened(*key, kMaxKeyInMessage);
      } else {
        out += '[' + std::to_string(std::get<std::size_t>(segment)) + ']';
      }
    }
    return out;
  }

 private:
  std::vector<std::variant<std::string_view, std::size_t>> segments_;
};

struct Failure {
  std::string path, problem;
  std::string text() const { return path + ": " + problem; }
};

class Validator {
 public:
  explicit Validator(const std::vector<SchemaNode>& nodes) : nodes_(nodes) {}

  // False on the first violation; `failure` (when not null) then says where and what.
  bool check(std::size_t index, const json& v, Path& path, Failure* failure, std::size_t depth = 0) const {
    const SchemaNode& n = nodes_[index];
    const auto refuse = [&](std::string problem) {
      if (failure) *failure = Failure{path.text(), std::move(problem)};
      return false;
    };
    if (n.kind == SchemaNode::Kind::kTrue) return true;
    if (n.kind == SchemaNode::Kind::kFalse) return refuse("not allowed here");
    if (depth > kMaxDepth) return refuse("schema nested too deeply (a $ref loop?)");

    if (n.ref && !check(*n.ref, v, path, failure, depth + 1)) return false;

    if (v.is_number_float() && !std::isfinite(v.get<double>())) return refuse("must be a finite number");
    if (!matchesType(n.types, v))
      return refuse("must be " + typeListText(n.types) + ", not " + instanceTypeName(v));
    if (n.const_value && v != *n.const_value) return refuse("must be " + n.const_value->dump());
    if (n.enum_values) {
      bool found = false;
      for (const auto& option : *n.enum_values) found = found || v == option;
      if (!found) return refuse("must be one of " + valueListText(*n.enum_values));
    }

    if (v.is_number()) {
      const double x = v.get<double>();
      if (n.minimum && x < *n.minimum) return refuse("must be ≥ " + formatNumber(*n.minimum));
      if (n.maximum && x > *n.maximum) return refuse("must be ≤ " + formatNumber(*n.maximum));
      if (n.exclusive_minimum && x <= *n.exclusive_minimum) return refuse("must be > " + formatNumber(*n.exclusive_minimum));
      if (n.exclusive_maximum && x >= *n.exclusive_maximum) return refuse("must be < " + formatNumber(*n.exclusive_maximum));
    }

    if (v.is_string()) {
      const auto& s = v.get_ref<const std::string&>();
      const std::size_t length = codePoints(s);
      if (n.min_length && length < *n.min_length)
        return refuse("must be at least " + std::to_string(*n.min_length) + " character(s) long");
      if (n.max_length && length > *n.max_length)
        return refuse("must be at most " + std::to_string(*n.max_length) + " characters long (is " +
                      std::to_string(length) + ")");
      if (n.pattern && !std::regex_search(s, *n.pattern)) return refuse("must match the pattern " + n.pattern_text);
    }

    if (v.is_object() && !checkObject(n, v, path, failure, depth)) return false;
    if (v.is_array() && !checkArray(n, v, path, failure, depth)) return false;

    for (const std::size_t sub : n.all_of)
      if (!check(sub, v, path, failure, depth + 1)) return false;
    if (!n.any_of.empty() && !checkAlternatives(n.any_of, false, v, path, failure, depth)) return false;
    if (!n.one_of.empty() && !checkAlternatives(n.one_of, true, v, path, failure, depth)) return false;
    if (n.if_schema) {
      if (check(*n.if_schema, v, path, nullptr, depth + 1)) {
        if (n.then_schema && !check(*n.then_schema, v, path, failure, depth + 1)) return false;
      } else if (n.else_schema && !check(*n.else_schema, v, path, failure, depth + 1)) {
        return false;
      }
    }
    return true;
  }

 private:
  bool checkObject(const SchemaNode& n, const json& v, Path& path, Failure* failure, std::size_t depth) const {
    const auto refuse = [&](std::string where, std::string problem) {
      if (failure) *failure = Failure{std::move(where), std::move(problem)};
      return false;
    };
    if (n.property_names) {
      for (const auto& [key, value] : v.items()) {
        Path name_path;
        Failure name_failure;
        if (!check(*n.property_names, json(key), name_path, failure ? &name_failure : nullptr, depth + 1))
          return refuse(path.text(), "field name \"" + shortened(key, kMaxKeyInMessage) + "\" " + name_failure.problem);
      }
    }
    // Unknown fields first: a misspelt key then reads as itself, not as a missing one.
    if (n.additional_properties) {
      for (const auto& [key, value] : v.items()) {
        if (n.properties.count(key)) continue;
        path.push(key);
        if (nodes_[*n.additional_properties].kind == SchemaNode::Kind::kFalse) {
          std::string known;
          for (const auto& [name, sub] : n.properties) known += (known.empty() ? "" : ", ") + name;
          const std::string where = path.text();
          path.pop();
          return refuse(where, known.empty() ? "unknown field" : "unknown field (known: " + known + ")");
        }
        const bool ok = check(*n.additional_properties, value, path, failure, depth + 1);
        path.pop();
        if (!ok) return false;
      }
    }
    for (const auto& name : n.required) {
      if (v.contains(name)) continue;
      path.push(name);
      const std::string where = path.text();
      path.pop();
      return refuse(where, "is required");
    }
    if (n.min_properties && v.size() < *n.min_properties)
      return refuse(path.text(), "must have at least " + std::to_string(*n.min_properties) + " field(s)");
    for (const auto& [key, value] : v.items()) {
      const auto sub = n.properties.find(key);
      if (sub == n.properties.end()) continue;
      path.push(key);
      const bool ok = check(sub->second, value, path, failure, depth + 1);
      path.pop();
      if (!ok) return false;
    }
    return true;
  }

  bool checkArray(const SchemaNode& n, const json& v, Path& path, Failure* failure, std::size_t depth) const {
    if (n.min_items && v.size() < *n.min_items) {
      if (failure) *failure = Failure{path.text(), "must have at least " + std::to_string(*n.min_items) + " item(s), has " + std::to_string(v.size())};
      return false;
    }
    if (n.max_items && v.size() > *n.max_items) {
      if (failure) *failure = Failure{path.text(), "must have at most " + std::to_string(*n.max_items) + " item(s), has " + std::to_string(v.size())};
      return false;
    }
    for (std::size_t i = 0; i < v.size(); ++i) {
      std::optional<std::size_t> sub;
      if (i < n.prefix_items.size()) sub = n.prefix_items[i];
      else sub = n.items;
      if (!sub) continue;
      path.push(i);
      const bool ok = check(*sub, v[i], path, failure, depth + 1);
      path.pop();
      if (!ok) return false;
    }
    return true;
  }

  // anyOf (exactly_one false) and oneOf (true). Alternatives are named by their title.
  bool checkAlternatives(const std::vector<std::size_t>& alternatives, bool exactly_one, const json& v, Path& path,
                         Failure* failure, std::size_t depth) const {
    std::vector<Failure> failures(alternatives.size());
    std::vector<std::size_t> matched;
    for (std::size_t i = 0; i < alternatives.size(); ++i)
      if (check(alternatives[i], v, path, failure ? &failures[i] : nullptr, depth + 1)) matched.push_back(i);
    if (matched.size() == 1 || (!exactly_one && !matched.empty())) return true;
    if (!failure) return false;
    const auto name = [&](std::size_t i) {
      const std::string& label = nodes_[alternatives[i]].label;
      return label.empty() ? "alternative " + std::to_string(i + 1) : label;
    };
    std::string problem;
    if (matched.empty()) {
      problem = std::string(exactly_one ? "must match exactly one" : "must match at least one") + " of: ";
      for (std::size_t i = 0; i < alternatives.size(); ++i)
        problem += (i ? "; or " : "") + name(i) + " (" + failures[i].text() + ")";
    } else {
      problem = "must match exactly one alternative, matches ";
      for (std::size_t k = 0; k < matched.size(); ++k)
        problem += (k ? (k + 1 == matched.size() ? " and " : ", ") : "") + name(matched[k]);
    }
    *failure = Failure{path.text(), std::move(problem)};
    return false;
  }

  const std::vector<SchemaNode>& nodes_;
};

}  // namespace

CompiledSchema CompiledSchema::compile(const json& schema, std::string_view name) {
  auto impl = std::make_shared<Impl>();
  impl->name = std::string(name);
  Compiler(schema, name, impl->nodes).compileRoot();
  return CompiledSchema(std::move(impl));
}

std::string CompiledSchema::validate(const json& instance) const {
  Path path;
  Failure failure;
  if (Validator(impl_->nodes).check(0, instance, path, &failure)) return {};
  return failure.text();
}

}  // namespace craneassist::protocol::detail
