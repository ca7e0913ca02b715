#pragma once
// Request bodies are checked against the JSON Schemas in schemas/ (embedded at build time).
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

namespace hatp::server {

struct SchemaViolation {
  std::string path;     // JSON pointer of the offending value, "" for the root
  std::string message;  // what was expected
};

// Validates `body` against the schema named e.g. "update_request". Throws std::logic_error
// for an unknown schema name (a programming error).
std::optional<SchemaViolation> validateRequest(const std::string& schema, const nlohmann::json& body);

// The schema document, with references to sibling schemas inlined.
const nlohmann::json& schemaDocument(const std::string& schema);

}  // namespace hatp::server
