// Request bodies as the server's routes take them (server/src/routes.cpp): the body read by
// parseJsonBody, then validated against its route's schema (schemas/*.schema.json, valijson).
// Input: a schema name on the first line, then the body. A refusal must name, as a JSON
// pointer, a value the body holds; nothing may throw.
#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>

#include "harness.hpp"
#include "hatp/server/json_body.hpp"
#include "hatp/server/validation.hpp"

using hatp::fuzz::finding;
using nlohmann::json;

namespace {
// Every schema a route or the DDS bridge validates with (server/src/routes.cpp).
constexpr std::array<const char*, 7> kSchemas = {
    "domain_request",         "plan_options",   "plan_request", "session_request",
    "stateless_plan_request", "update_request", "scene"};
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string_view in = hatp::fuzz::text(data, size);
  size_t eol = in.find('\n');
  std::string_view name = in.substr(0, eol);
  std::string body(eol == std::string_view::npos ? std::string_view() : in.substr(eol + 1));
  const char* schema = kSchemas[name.size() % kSchemas.size()];
  for (const char* s : kSchemas)
    if (name == s) schema = s;
  std::optional<json> parsed = hatp::server::parseJsonBody(body);
  if (!parsed) return 0;
  std::optional<hatp::server::SchemaViolation> v = hatp::server::validateRequest(schema, *parsed);
  if (!v) return 0;
  if (v->message.empty()) finding("violation without a message at " + v->path);
  if (v->path.empty()) return 0;
  // The path names a value of the body (the offending one, or the object missing a key).
  try {
    if (!parsed->contains(json::json_pointer(v->path)))
      finding("violation path " + v->path + " names nothing in the body");
  } catch (const json::exception& e) {
    finding("violation path " + v->path + " is no JSON pointer: " + e.what());
  }
  return 0;
}
