#include "responses.hpp"

#include <chrono>

namespace hatp::server {

using nlohmann::json;

int64_t nowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

Response errorResponse(int status, const std::string& code, const std::string& message,
                       json details) {
  Response r;
  r.status = status;
  r.body = {{"error", {{"code", code}, {"message", message}, {"details", std::move(details)}}}};
  return r;
}

Response ok(json body, int status) {
  Response r;
  r.status = status;
  r.body = std::move(body);
  return r;
}

json diagnosticsJson(const std::vector<Diagnostic>& ds) {
  json out = json::array();
  for (const auto& d : ds)
    out.push_back({{"severity", d.severity == Severity::Error ? "error" : "warning"},
                   {"file", d.file},
                   {"line", d.line},
                   {"column", d.column},
                   {"message", d.message},
                   {"text", d.format()}});
  return out;
}

Response invalidBody(const SchemaViolation& v) {
  return errorResponse(400, "invalid_request",
                       "request body does not match its schema at '" +
                           (v.path.empty() ? std::string("/") : v.path) + "': " + v.message,
                       {{"path", v.path.empty() ? "/" : v.path}, {"expected", v.message}});
}

}  // namespace hatp::server
