// Samples as hatpd decodes them (dds_common.cpp): DDS strings are any bytes, the request bodies
// hatpd applies, the answers and the events are JSON. Reproducers found by fuzz/targets/
// dds_sample.cpp are in samples/ (first byte: bit 0 the topic, 1 ActionStatus; then CDR).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "dds_decode.hpp"  // fuzz/targets: Cyclone's reading of a received sample

using namespace hatp::dds;
using nlohmann::json;
namespace fs = std::filesystem;

TEST(SampleDecode, FuzzReproducersAreRefusedNamingTheField) {
  size_t files = 0;
  for (const auto& entry :
       fs::directory_iterator(fs::path(HATP_SOURCE_DIR) / "server" / "dds" / "tests" / "samples")) {
    SCOPED_TRACE(entry.path().filename().string());
    std::ifstream in(entry.path(), std::ios::binary);
    std::stringstream bytes;
    bytes << in.rdbuf();
    std::string data = bytes.str();
    ASSERT_FALSE(data.empty());
    bool status = data[0] & 1;
    const dds_topic_descriptor_t& desc =
        status ? hatp_dds_ActionStatus_desc : hatp_dds_WorldUpdate_desc;
    std::vector<char> sample(desc.m_size);
    ASSERT_TRUE(hatp::fuzz::deserialize(std::string_view(data).substr(1), data[0] & 2, desc,
                                        sample.data()));
    json body, printed;
    std::string error;
    if (status) {
      const auto& s = *reinterpret_cast<const hatp_dds_ActionStatus*>(sample.data());
      EXPECT_FALSE(actionStatusToRequest(s, body, error));
      printed = actionStatusToJson(s);
      EXPECT_NO_THROW(json({{"sample", describeSample(s)}, {"error", error}}).dump());
    } else {
      const auto& s = *reinterpret_cast<const hatp_dds_WorldUpdate*>(sample.data());
      EXPECT_FALSE(worldUpdateToRequest(s, body, error));
      printed = worldUpdateToJson(s);
      EXPECT_NO_THROW(json({{"sample", describeSample(s)}, {"error", error}}).dump());
    }
    EXPECT_NE(error.find("not UTF-8"), std::string::npos) << error;
    EXPECT_NO_THROW(printed.dump());  // hatp-dds watch prints it
    hatp::fuzz::freeSample(sample.data(), desc);
    ++files;
  }
  EXPECT_GE(files, 1u);
}

TEST(SampleDecode, StringsThatAreNotUtf8AreRefusedWithTheirPath) {
  char bad[] = "R\xb9";
  char ok[] = "at";
  char value[] = "\"L2\"";
  hatp_dds_Change change{};
  change.entity = bad;
  change.attribute = ok;
  change.value = value;
  hatp_dds_WorldUpdate u{};
  u.session = ok;
  u.source = ok;
  u.changes._buffer = &change;
  u.changes._length = u.changes._maximum = 1;
  json body;
  std::string error;
  EXPECT_FALSE(worldUpdateToRequest(u, body, error));
  EXPECT_EQ(error, "/changes/0/entity: not UTF-8: 'R\xEF\xBF\xBD'");
  change.entity = ok;
  u.source = bad;
  EXPECT_FALSE(worldUpdateToRequest(u, body, error));
  EXPECT_EQ(error.substr(0, 18), "/source: not UTF-8");
  u.source = ok;
  EXPECT_TRUE(worldUpdateToRequest(u, body, error)) << error;
  EXPECT_EQ(body["changes"][0]["value"], "L2");
  EXPECT_EQ(printable("a\xff\xc3\xa9z"), "a\xEF\xBF\xBD\xC3\xA9z");
}

TEST(SampleDecode, PublishInputOutOfRangeOrMistypedIsRefused) {
  SampleArena arena;
  json u = {{"session", "s"}, {"source_seq", 18446744073709551615ULL}};
  try {
    worldUpdateSample(u, arena);
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).substr(0, 26), "/source_seq: out of range ");
  }
  std::istringstream lines("{\"topic\": \"update\", \"session\": \"s\"}\n\n{\"topic\": 3}\n");
  try {
    readPublishLines(lines);
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "stdin:3: /topic must be update or status");
  }
}

// `hatp-dds publish` lines found by fuzz/targets/dds_publish.cpp (publish_lines/): a string
// holding NUL reached hatpd cut at it (another session), and the tool waited for an answer
// that never matched.
TEST(SampleDecode, PublishLinesWithNulAreRefusedNamingTheField) {
  size_t files = 0;
  for (const auto& entry : fs::directory_iterator(fs::path(HATP_SOURCE_DIR) / "server" / "dds" /
                                                  "tests" / "publish_lines")) {
    SCOPED_TRACE(entry.path().filename().string());
    std::ifstream in(entry.path());
    PublishLines lines = readPublishLines(in);
    ASSERT_EQ(lines.updates.size(), 1u);
    SampleArena arena;
    try {
      worldUpdateSample(lines.updates[0], arena);
      ADD_FAILURE() << "accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("must not contain NUL"), std::string::npos) << e.what();
      EXPECT_EQ(e.what()[0], '/') << e.what();
    }
    ++files;
  }
  EXPECT_GE(files, 2u);
}
