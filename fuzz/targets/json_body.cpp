// The JSON reader of every request body and DDS sample (server/src/json_body.cpp), checked
// against nlohmann's parser: both must accept the same documents, with the same values,
// except the two refusals json_body.hpp documents (a NUL byte, nesting deeper than 512).
#include "hatp/server/json_body.hpp"

#include <cstdint>
#include <nlohmann/json.hpp>

#include "harness.hpp"

using hatp::fuzz::finding;
using nlohmann::json;

namespace {

// Nesting depth of a text nlohmann accepted (strings skipped), without building anything.
size_t depthOf(std::string_view s) {
  size_t depth = 0, deepest = 0;
  bool inString = false;
  for (size_t i = 0; i < s.size(); ++i) {
    char c = s[i];
    if (inString) {
      if (c == '\\')
        ++i;
      else if (c == '"')
        inString = false;
    } else if (c == '"') {
      inString = true;
    } else if (c == '[' || c == '{') {
      deepest = std::max(deepest, ++depth);
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return deepest;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(hatp::fuzz::text(data, size));
  hatp::server::JsonBodyError error;
  std::optional<json> ours = hatp::server::parseJsonBody(text, &error);
  if (!ours && (error.message.empty() || error.offset > text.size()))
    finding("refusal without a message or with an offset past the end: " +
            std::to_string(error.offset) + " " + error.message);
  if (text.find('\0') != std::string::npos) {
    if (ours) finding("a body with a NUL byte was accepted");
    return 0;
  }
  // nlohmann's verdict (its parser is iterative; the callback keeps it from building values
  // deeper than the limit, which only the depth check below needs).
  json theirs = json::parse(text, nullptr, false);
  bool accepted = !theirs.is_discarded();
  if (ours && !accepted) finding("accepted what nlohmann refuses");
  if (!ours && accepted && depthOf(text) <= hatp::server::kMaxJsonBodyDepth)
    finding("refused what nlohmann accepts: " + error.message);
  if (ours && *ours != theirs) finding("a value differs from nlohmann's reading");
  if (ours) {
    // What the server sends back is read back the same.
    std::optional<json> again = hatp::server::parseJsonBody(ours->dump());
    if (!again || *again != *ours) finding("dump() of an accepted body is not read back equal");
  }
  return 0;
}
