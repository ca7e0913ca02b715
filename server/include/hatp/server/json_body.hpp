#pragma once
// Request bodies parsed into nlohmann::json by RapidJSON's reader: the same documents accepted
// and rejected as nlohmann's parser (strict RFC 8259, UTF-8 checked, nothing after the value),
// about five times faster on bodies that carry a whole domain's text. Two differences, both
// refusals: a NUL byte anywhere (nlohmann stops reading there) and nesting past
// kMaxJsonBodyDepth, on every path through either parser.
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

namespace hatp::server {

struct JsonBodyError {
  size_t offset = 0;    // byte offset of the error in the body
  std::string message;  // what was wrong there
};

// Deeper documents are refused (the validator and the handlers walk them recursively, and
// nlohmann::json copies recursively): time, memory and stack stay bounded by the text's length.
inline constexpr size_t kMaxJsonBodyDepth = 512;

// Whether `s` is UTF-8 as RFC 3629 defines it (no surrogates, no overlong forms): what every
// string of an accepted body is. For texts from elsewhere (DDS samples) that become JSON.
bool validUtf8(std::string_view s);

// The parsed body, or the error (nothing else: never throws on bad input).
std::optional<nlohmann::json> parseJsonBody(const std::string& text,
                                            JsonBodyError* error = nullptr);

}  // namespace hatp::server
