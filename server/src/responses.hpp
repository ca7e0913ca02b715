#pragma once
// The shapes of the service's answers: successes, errors ({"error": {code, message, details}})
// and located diagnostics.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "hatp/diagnostics.hpp"
#include "hatp/server/service.hpp"
#include "hatp/server/validation.hpp"

namespace hatp::server {

int64_t nowMs();  // wall clock, as the journal and the records store it
Response errorResponse(int status, const std::string& code, const std::string& message,
                       nlohmann::json details = nlohmann::json::object());
Response ok(nlohmann::json body, int status = 200);
nlohmann::json diagnosticsJson(const std::vector<Diagnostic>& ds);
// 400 invalid_request naming the JSON path where the body leaves its schema.
Response invalidBody(const SchemaViolation& v);

}  // namespace hatp::server
