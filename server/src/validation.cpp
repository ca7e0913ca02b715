#include "hatp/server/validation.hpp"

#include <cmath>
#include <map>
#include <mutex>
#include <stdexcept>
#include <valijson/adapters/nlohmann_json_adapter.hpp>
#include <valijson/schema.hpp>
#include <valijson/schema_parser.hpp>
#include <valijson/validation_results.hpp>
#include <valijson/validator.hpp>

#include "embedded_schemas.hpp"

namespace hatp::server {
namespace {

// Replaces {"$ref": "name"} where name is another embedded schema by that schema's body.
nlohmann::json inlineRefs(const nlohmann::json& j, int depth = 0) {
  if (depth > 16) throw std::logic_error("schema references nest too deep");
  if (j.is_object()) {
    if (j.size() == 1 && j.contains("$ref") && j["$ref"].is_string()) {
      std::string ref = j["$ref"].get<std::string>();
      if (!ref.empty() && ref[0] != '#') {
        auto it = embeddedSchemas().find(ref);
        if (it == embeddedSchemas().end())
          throw std::logic_error("unknown schema reference " + ref);
        nlohmann::json target = inlineRefs(nlohmann::json::parse(it->second), depth + 1);
        target.erase("$schema");
        target.erase("$id");
        return target;
      }
    }
    nlohmann::json out = nlohmann::json::object();
    for (auto& [k, v] : j.items()) out[k] = inlineRefs(v, depth + 1);
    return out;
  }
  if (j.is_array()) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& v : j) out.push_back(inlineRefs(v, depth + 1));
    return out;
  }
  return j;
}

struct Compiled {
  nlohmann::json document;
  valijson::Schema schema;
};

Compiled& compiled(const std::string& name) {
  static std::mutex mutex;
  static std::map<std::string, std::unique_ptr<Compiled>> cache;
  std::lock_guard lock(mutex);
  auto it = cache.find(name);
  if (it != cache.end()) return *it->second;
  auto src = embeddedSchemas().find(name);
  if (src == embeddedSchemas().end()) throw std::logic_error("unknown schema " + name);
  auto c = std::make_unique<Compiled>();
  c->document = inlineRefs(nlohmann::json::parse(src->second));
  valijson::SchemaParser parser;
  valijson::adapters::NlohmannJsonAdapter adapter(c->document);
  parser.populateSchema(adapter, c->schema);
  return *cache.emplace(name, std::move(c)).first->second;
}

// valijson's context is like ["<root>", "[changes]", "[0]"]: make a JSON pointer.
std::string pointer(const std::vector<std::string>& context) {
  std::string p;
  for (const auto& part : context) {
    if (part == "<root>") continue;
    std::string s = part;
    if (s.size() >= 2 && s.front() == '[' && s.back() == ']') s = s.substr(1, s.size() - 2);
    if (s.size() >= 2 && s.front() == '"' && s.back() == '"') s = s.substr(1, s.size() - 2);
    // RFC 6901: a key holding '~' or '/' is written with ~0 and ~1.
    p += '/';
    for (char c : s) {
      if (c == '~')
        p += "~0";
      else if (c == '/')
        p += "~1";
      else
        p += c;
    }
  }
  return p;
}

}  // namespace

const nlohmann::json& schemaDocument(const std::string& schema) {
  return compiled(schema).document;
}

std::optional<SchemaViolation> validateRequest(const std::string& schema,
                                               const nlohmann::json& body) {
  Compiled& c = compiled(schema);
  valijson::Validator validator(valijson::Validator::kStrongTypes);
  valijson::ValidationResults results;
  valijson::adapters::NlohmannJsonAdapter adapter(body);
  if (validator.validate(c.schema, adapter, &results)) return std::nullopt;
  // The deepest error is the most precise one.
  valijson::ValidationResults::Error error, best;
  size_t bestDepth = 0;
  bool have = false;
  while (results.popError(error)) {
    if (!have || error.context.size() > bestDepth) {
      best = error;
      bestDepth = error.context.size();
      have = true;
    }
  }
  std::string path = pointer(best.context);
  // A number written as an integer but too big for 64 bits is read as a double: say what is
  // wrong with it rather than what valijson saw ("type not permitted", "must be >= 1").
  try {
    const nlohmann::json& value = body.at(nlohmann::json::json_pointer(path));
    if (value.is_number_float() && std::nearbyint(value.get<double>()) == value.get<double>() &&
        std::fabs(value.get<double>()) >= 9223372036854775807.0)
      return SchemaViolation{path,
                             "integer out of range (from -9223372036854775807 to "
                             "9223372036854775807)"};
  } catch (const nlohmann::json::exception&) {
  }
  return SchemaViolation{path, best.description};
}

}  // namespace hatp::server
