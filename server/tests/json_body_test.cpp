// parseJsonBody must accept exactly what nlohmann's parser accepts, with the same document.
#include "hatp/server/json_body.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "hatp/server/validation.hpp"

using hatp::server::JsonBodyError;
using hatp::server::parseJsonBody;
using nlohmann::json;

namespace {

// Same verdict and same document as nlohmann; returns whether it was accepted.
bool agrees(const std::string& text) {
  json expected = json::parse(text, nullptr, false);
  JsonBodyError why;
  auto got = parseJsonBody(text, &why);
  EXPECT_EQ(got.has_value(), !expected.is_discarded())
      << "text: " << text.substr(0, 200) << "\nour error: " << why.message << " at " << why.offset;
  if (got && !expected.is_discarded()) {
    EXPECT_EQ(*got, expected) << "text: " << text.substr(0, 200);
    // Same kinds of numbers too (integers stay integers).
    EXPECT_EQ(got->dump(), expected.dump());
  }
  return got.has_value();
}

json randomValue(std::mt19937& rng, int depth) {
  std::uniform_int_distribution<int> kind(0, depth > 4 ? 5 : 7);
  switch (kind(rng)) {
    case 0:
      return nullptr;
    case 1:
      return rng() % 2 == 0;
    case 2:
      return static_cast<int64_t>(rng()) - (1ll << 31);
    case 3:
      return static_cast<uint64_t>(rng()) << 32 | rng();
    case 4:
      return std::ldexp(static_cast<double>(rng()), static_cast<int>(rng() % 80) - 40);
    case 5: {
      static const char* pieces[] = {"a",
                                     "Transport(C1, P21)",
                                     "\xC3\xA9",
                                     "\xE2\x80\x9C",
                                     "\xF0\x9F\x98\x80",
                                     "\"",
                                     "\\",
                                     "\n",
                                     "\t",
                                     "/",
                                     "\x01"};
      std::string s;
      for (int i = rng() % 6; i > 0; --i) s += pieces[rng() % std::size(pieces)];
      return s;
    }
    case 6: {
      json a = json::array();
      for (int i = rng() % 5; i > 0; --i) a.push_back(randomValue(rng, depth + 1));
      return a;
    }
    default: {
      json o = json::object();
      for (int i = rng() % 5; i > 0; --i) {
        std::string key = "k";
        key += std::to_string(rng() % 7);
        o[key] = randomValue(rng, depth + 1);
      }
      return o;
    }
  }
}

}  // namespace

TEST(JsonBody, AcceptsWhatNlohmannAccepts) {
  std::mt19937 rng(7);
  for (int i = 0; i < 2000; ++i) {
    json v = randomValue(rng, 0);
    ASSERT_TRUE(agrees(v.dump())) << v.dump();
    ASSERT_TRUE(agrees(v.dump(2)));
  }
}

TEST(JsonBody, MutatedTextsGetTheSameVerdict) {
  std::mt19937 rng(11);
  const std::string bytes = "{}[]\",:0123456789.eE+-tfnul \\\x80\xC3\xED\xF4\xFF\x00";
  int rejected = 0;
  for (int i = 0; i < 4000; ++i) {
    std::string text = randomValue(rng, 0).dump();
    for (int m = 1 + rng() % 3; m > 0; --m) {
      size_t at = text.empty() ? 0 : rng() % text.size();
      switch (rng() % 3) {
        case 0:
          text.insert(at, 1, bytes[rng() % bytes.size()]);
          break;
        case 1:
          if (!text.empty()) text.erase(at, 1);
          break;
        default:
          if (!text.empty()) text[at] = bytes[rng() % bytes.size()];
      }
    }
    if (!agrees(text)) ++rejected;
  }
  EXPECT_GT(rejected, 1000);  // the mutations do break most texts
}

TEST(JsonBody, EdgeCases) {
  for (const char* t : {"",
                        " ",
                        "{}",
                        "[]",
                        "0",
                        "-0",
                        "1e400",
                        "18446744073709551615",
                        "18446744073709551616",
                        "-9223372036854775808",
                        "-9223372036854775809",
                        "1.5e-320",
                        "\"\\u00e9\"",
                        "\"\\ud83d\\ude00\"",
                        "\"\\ud800\"",
                        "\"\\udc00\"",
                        "\"\\ud800x\"",
                        "\"\xED\xA0\x80\"",
                        "\"\xC0\xAF\"",
                        "\"\xF4\x90\x80\x80\"",
                        "\xEF\xBB\xBF{}",
                        "{} x",
                        "{}\n",
                        "[1,]",
                        "{\"a\":1,}",
                        "NaN",
                        "Infinity",
                        "01",
                        "1.",
                        ".5",
                        "\"\t\"",
                        "{\"a\":1,\"a\":2}",
                        "// c\n{}",
                        "[1] [2]"})
    agrees(std::string(t));
}

// nlohmann's lexer ends the input at a NUL byte, so "{}\0..." would be accepted with whatever
// follows ignored (issue 16, defect 7): every NUL is refused, with its offset.
TEST(JsonBody, NulBytesAreRefusedWhereverTheyAre) {
  for (const std::string& t : {std::string("{\"a\":\"b\0c\"}", 11), std::string("{}\0", 3),
                               std::string("{}\0{\"x\": 1}", 11), std::string("\0", 1)}) {
    JsonBodyError why;
    EXPECT_FALSE(parseJsonBody(t, &why)) << t;
    EXPECT_EQ(why.offset, t.find('\0'));
    EXPECT_NE(why.message.find("NUL"), std::string::npos) << why.message;
  }
}

TEST(JsonBody, NestingUpToTheLimitIsKept) {
  size_t n = hatp::server::kMaxJsonBodyDepth;
  EXPECT_TRUE(agrees(std::string(n, '[') + std::string(n, ']')));
}

TEST(JsonBody, DeeperNestingIsRefusedWithoutACrash) {
  for (size_t n : {hatp::server::kMaxJsonBodyDepth + 1, size_t(200000)}) {
    JsonBodyError why;
    EXPECT_FALSE(parseJsonBody(std::string(n, '[') + std::string(n, ']'), &why));
    EXPECT_NE(why.message.find("nested deeper than"), std::string::npos) << why.message;
    std::string open = "{\"a\":";
    open.append(n, '[');
    EXPECT_FALSE(parseJsonBody(open, &why));
  }
}

// The reproductions of issue 16, defects 1 and 2: RapidJSON refuses the text for another
// reason before the deep part (a number too big for nlohmann, a NUL byte), and the fallback
// parser must keep the same limit (it had none: a stack overflow in hatpd).
TEST(JsonBody, DeepNestingAfterAnotherErrorIsRefusedToo) {
  const size_t n = 100000;
  for (const std::string& head :
       {std::string("[0e999999,"), std::string("{\"a\": 0e999999, \"b\":")}) {
    std::string text = head + std::string(n, '[') + std::string(n, ']') + "]";
    if (head[0] == '{') text.back() = '}';
    JsonBodyError why;
    EXPECT_FALSE(parseJsonBody(text, &why)) << head;
    EXPECT_NE(why.message.find("nested deeper than"), std::string::npos) << why.message;
  }
  std::string withNul = std::string(n, '[') + std::string(n, ']');
  withNul.push_back('\0');
  EXPECT_FALSE(parseJsonBody(withNul));
  std::string megabytes(8 << 20, '[');
  megabytes.back() = '\0';
  JsonBodyError why;
  EXPECT_FALSE(parseJsonBody(megabytes, &why));
  EXPECT_EQ(why.offset, megabytes.size() - 1);
}

// Through the fallback parser, the limit is the same as through RapidJSON: 512 levels kept,
// 513 refused (0e999999 sends the text to nlohmann, which reads it as 0).
TEST(JsonBody, TheFallbackParserKeepsTheSameLimit) {
  const size_t n = hatp::server::kMaxJsonBodyDepth;
  auto nested = [](size_t levels) {
    return std::string(levels, '[') + "0e999999" + std::string(levels, ']');
  };
  EXPECT_TRUE(parseJsonBody(nested(n)));
  JsonBodyError why;
  EXPECT_FALSE(parseJsonBody(nested(n + 1), &why));
  EXPECT_NE(why.message.find("nested deeper than"), std::string::npos) << why.message;
}

TEST(JsonBody, ErrorNamesTheByte) {
  JsonBodyError why;
  EXPECT_FALSE(parseJsonBody("{\"goal\": tru}", &why));
  EXPECT_GE(why.offset, 9u);  // within the broken literal
  EXPECT_LE(why.offset, 12u);
  EXPECT_FALSE(why.message.empty());
}

TEST(JsonBody, TheSchemasThemselvesParseAlike) {
  for (const char* name : {"plan_request", "update_request", "session_request", "domain_request"})
    EXPECT_TRUE(agrees(hatp::server::schemaDocument(name).dump()));
}

// Bodies the fuzzer found read differently (server/tests/json_bodies/README.md).
TEST(JsonBody, FuzzReproducersReadAlike) {
  namespace fs = std::filesystem;
  size_t files = 0;
  for (const auto& entry :
       fs::directory_iterator(fs::path(HATP_SOURCE_DIR) / "server" / "tests" / "json_bodies")) {
    if (entry.path().extension() != ".json") continue;
    std::ifstream in(entry.path(), std::ios::binary);
    std::stringstream text;
    text << in.rdbuf();
    SCOPED_TRACE(entry.path().filename().string());
    agrees(text.str());
    ++files;
  }
  EXPECT_GE(files, 3u);
}

TEST(JsonBody, NumbersConvertLikeNlohmann) {
  for (const char* text : {"[0e99]", "[-0e-5]", "[1844674407370955161551615]", "[1e-400]",
                           "[4.9e-324]", "[18446744073709551615]", "[18446744073709551616]",
                           "[-9223372036854775808]", "[-9223372036854775809]", "[1e309]",
                           "[123456789012345678901234567890e-350]", "[0.1]", "[-0]"})
    agrees(text);
}
