// Request validation (schemas/*.schema.json): the JSON pointer of a refusal names the value.
#include "hatp/server/validation.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

using hatp::server::validateRequest;
using nlohmann::json;

TEST(RequestValidation, InvalidBodies) {
  namespace fs = std::filesystem;
  size_t files = 0;
  for (const auto& entry :
       fs::directory_iterator(fs::path(HATP_SOURCE_DIR) / "server" / "tests" / "invalid_bodies")) {
    if (entry.path().extension() != ".txt") continue;
    SCOPED_TRACE(entry.path().filename().string());
    std::ifstream in(entry.path());
    std::string schema, path;
    in >> schema >> path;
    std::stringstream body;
    body << in.rdbuf();
    json j = json::parse(body.str());
    auto v = validateRequest(schema, j);
    ASSERT_TRUE(v.has_value());
    EXPECT_EQ(v->path, path) << v->message;
    EXPECT_FALSE(v->message.empty());
    EXPECT_TRUE(j.contains(json::json_pointer(v->path)));
    ++files;
  }
  EXPECT_GE(files, 4u);
}
