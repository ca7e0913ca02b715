// Scene JSON (schemas/scene.schema.json) through the GTP's loader, as `hatp plan --scene` and
// sessions with a scene read it: parseSceneText, structural checks with JSON-pointer errors.
// URDF file names resolve against gtp/models (the example scenes' robots and humans). Refusals
// are SceneError whose path is a JSON pointer into the document; nothing else may escape.
#include <cstdint>
#include <nlohmann/json.hpp>

#include "harness.hpp"
#include "hatp/gtp/scene.hpp"

using hatp::fuzz::finding;
using nlohmann::json;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(hatp::fuzz::text(data, size));
  hatp::gtp::SceneLoadOptions options;
  options.baseDir = HATP_FUZZ_GTP_MODELS;
  try {
    hatp::gtp::SceneDesc scene = hatp::gtp::parseSceneText(text, options);
    (void)scene;
  } catch (const hatp::gtp::SceneError& e) {
    if (e.message().empty()) finding("scene error without a message at " + e.path());
    if (e.path().empty()) return 0;  // the document itself (not JSON, not an object)
    json doc = json::parse(text, nullptr, false);
    try {
      json::json_pointer at(e.path());
      // The path names the offending value, or the object it is missing from.
      if (!doc.is_discarded() && !doc.contains(at) && !doc.contains(at.parent_pointer()))
        finding("scene error path " + e.path() + " names nothing in the document");
    } catch (const json::exception& x) {
      finding("scene error path " + e.path() + " is no JSON pointer: " + x.what());
    }
  }
  return 0;
}
