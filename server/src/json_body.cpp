#include "hatp/server/json_body.hpp"

// SSE2 is in every x86-64 processor: the reader then copies unescaped runs of a string 16
// bytes at a time (most of a plan request is the domain text, one long string). Those loads
// are 16-byte aligned, so the last one may read up to 15 bytes past the text's end within
// its aligned block (never across a page: harmless), which AddressSanitizer reports; the
// sanitized build (fuzz/, HATP_FUZZ) reads byte by byte instead.
#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define HATP_JSON_BODY_ASAN
#endif
#endif
#if defined(__SSE2__) && !defined(RAPIDJSON_SSE2) && !defined(HATP_JSON_BODY_ASAN) && \
    !defined(__SANITIZE_ADDRESS__)
#define RAPIDJSON_SSE2
#endif
#include <rapidjson/error/en.h>
#include <rapidjson/reader.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <vector>

namespace hatp::server {

namespace {

using nlohmann::json;

// RapidJSON lets a lone low surrogate escape (\udc00) through as an encoded surrogate, which
// is not UTF-8 and which nlohmann's parser (and the rest of the server) rejects: strings are
// checked again, cheaply, when they hold non-ASCII bytes.
bool strictUtf8(const char* s, size_t n) {
  const auto* p = reinterpret_cast<const unsigned char*>(s);
  for (size_t i = 0; i < n;) {
    // Plain ASCII eight bytes at a time: most strings of a request are.
    uint64_t word;
    if (i + 8 <= n && (std::memcpy(&word, p + i, 8), (word & 0x8080808080808080ULL) == 0)) {
      i += 8;
      continue;
    }
    unsigned c = p[i];
    if (c < 0x80) {
      ++i;
      continue;
    }
    size_t len = c >= 0xF0 ? 4 : c >= 0xE0 ? 3 : 2;
    if (c < 0xC2 || c > 0xF4 || i + len > n) return false;
    uint32_t cp = c & (len == 2 ? 0x1F : len == 3 ? 0x0F : 0x07);
    for (size_t k = 1; k < len; ++k) {
      if ((p[i + k] & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (p[i + k] & 0x3F);
    }
    bool overlong = (len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000);
    if (overlong || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += len;
  }
  return true;
}

}  // namespace

bool validUtf8(std::string_view s) {
  return strictUtf8(s.data(), s.size());
}

namespace {

// Builds the nlohmann document from the reader's events. Containers being filled are kept on
// an explicit stack (the iterative reader and this stack keep deep nesting off the C++ stack).
class Builder : public rapidjson::BaseReaderHandler<rapidjson::UTF8<>, Builder> {
 public:
  json root;

  bool Null() { return add(json(nullptr)); }
  bool Bool(bool b) { return add(json(b)); }
  bool Int(int i) { return add(json(static_cast<int64_t>(i))); }
  bool Uint(unsigned u) { return add(json(static_cast<uint64_t>(u))); }
  bool Int64(int64_t i) { return add(json(i)); }
  bool Uint64(uint64_t u) { return add(json(u)); }
  bool Double(double d) { return add(json(d)); }
  // Numbers arrive as their text (kParseNumbersAsStringsFlag) and are converted as nlohmann's
  // lexer converts them: an integer that fits 64 bits stays one (unsigned when not negative),
  // anything else is the correctly rounded double. RapidJSON 1.1's own conversion (Debian 12)
  // reads past the end of its table of cached powers of ten for some long mantissas with large
  // exponents, and calls clz(0) on zero ones (both found by fuzz/targets/json_body.cpp).
  bool RawNumber(const char* s, rapidjson::SizeType n, bool) {
    const char* end = s + n;
    if (std::none_of(s, end, [](char c) { return c == '.' || c == 'e' || c == 'E'; })) {
      if (*s == '-') {
        int64_t v;
        auto [ptr, ec] = std::from_chars(s, end, v);
        if (ec == std::errc() && ptr == end) return add(json(v));
      } else {
        uint64_t v;
        auto [ptr, ec] = std::from_chars(s, end, v);
        if (ec == std::errc() && ptr == end) return add(json(v));
      }
    }
    double d;
    auto [ptr, ec] = std::from_chars(s, end, d);
    // Out of range (1e999 overflows, 1e-999 underflows): nlohmann's parser gives the verdict.
    if (ec != std::errc() || ptr != end || !std::isfinite(d)) return false;
    return add(json(d));
  }
  bool String(const char* s, rapidjson::SizeType n, bool) {
    return strictUtf8(s, n) && add(json(std::string(s, n)));
  }
  bool Key(const char* s, rapidjson::SizeType n, bool) {
    key_.assign(s, n);
    return strictUtf8(s, n);
  }
  bool tooDeep = false;

  bool StartObject() { return open(json::object()); }
  bool EndObject(rapidjson::SizeType) { return close(); }
  bool StartArray() { return open(json::array()); }
  bool EndArray(rapidjson::SizeType) { return close(); }

 private:
  // Where the next value goes; a pointer stays valid while its container is the innermost
  // open one (nothing is appended to its parent until it is closed).
  json* place(json&& v) {
    if (open_.empty()) {
      root = std::move(v);
      return &root;
    }
    json& top = *open_.back();
    if (top.is_array()) {
      auto& items = top.get_ref<json::array_t&>();
      items.push_back(std::move(v));
      return &items.back();
    }
    // Like nlohmann's parser, a repeated key keeps the last value.
    json& slot = top.get_ref<json::object_t&>()[key_];
    slot = std::move(v);
    return &slot;
  }
  bool add(json&& v) {
    place(std::move(v));
    return true;
  }
  bool open(json&& container) {
    if (open_.size() >= kMaxJsonBodyDepth) {
      tooDeep = true;
      return false;
    }
    open_.push_back(place(std::move(container)));
    return true;
  }
  bool close() {
    open_.pop_back();
    return true;
  }

  std::vector<json*> open_;
  std::string key_;
};

}  // namespace

std::optional<json> parseJsonBody(const std::string& text, JsonBodyError* error) {
  auto refuse = [&](size_t offset, std::string message) -> std::optional<json> {
    if (error) *error = {offset, std::move(message)};
    return std::nullopt;
  };
  // A NUL byte is never valid JSON (inside a string it must be written \u0000). Refused before
  // any parser sees it: nlohmann's lexer takes it for the end of the input and would accept
  // "{}\0anything", and RapidJSON's string stream stops at it.
  if (const void* nul = std::memchr(text.data(), '\0', text.size()))
    return refuse(static_cast<const char*>(nul) - text.data(),
                  "NUL byte (a NUL inside a string must be written \\u0000)");
  // No encoding check here: strictUtf8 checks every string and key, and RapidJSON refuses
  // raw bytes below 0x20 anyway.
  constexpr unsigned kFlags =
      rapidjson::kParseIterativeFlag | rapidjson::kParseNumbersAsStringsFlag;
  const char* start = text.c_str();
  // nlohmann's parser skips a UTF-8 byte order mark; so do we.
  if (text.size() >= 3 && std::memcmp(start, "\xEF\xBB\xBF", 3) == 0) start += 3;
  const std::string tooDeep =
      "nested deeper than " + std::to_string(kMaxJsonBodyDepth) + " arrays and objects";
  rapidjson::StringStream in(start);
  rapidjson::Reader reader;
  Builder builder;
  rapidjson::ParseResult r = reader.Parse<kFlags>(in, builder);
  if (!r.IsError()) return std::move(builder.root);
  if (builder.tooDeep) return refuse(r.Offset(), tooDeep);
  // Bad input is rare: nlohmann's parser gives the verdict, so both readers agree on the
  // corners where RapidJSON is stricter (0e999999 is 0 there, too big here). RapidJSON may
  // have stopped before the deep part of the text, so the same depth limit holds here: the
  // callback sees each container open with the number of containers around it.
  struct TooDeep {};
  const int maxDepth = static_cast<int>(kMaxJsonBodyDepth);
  json slow;
  try {
    slow = json::parse(
        text.begin(), text.end(),
        [&](int depth, json::parse_event_t event, json&) {
          if (depth >= maxDepth && (event == json::parse_event_t::object_start ||
                                    event == json::parse_event_t::array_start))
            throw TooDeep{};
          return true;
        },
        false);
  } catch (const TooDeep&) {
    // RapidJSON's offset: the first place the text is known to be wrong.
    return refuse(r.Offset(), tooDeep);
  }
  if (!slow.is_discarded()) return std::optional<json>(std::move(slow));
  return refuse(r.Offset(), rapidjson::GetParseError_En(r.Code()));
}

}  // namespace hatp::server
