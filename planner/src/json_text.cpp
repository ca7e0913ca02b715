#include "hatp/json_text.hpp"

#include <charconv>
#include <cmath>
#include <cstring>

namespace hatp {

JsonText& JsonText::beginObject() {
  separate();
  out_ += '{';
  needComma_ = false;
  return *this;
}

JsonText& JsonText::endObject() {
  out_ += '}';
  needComma_ = true;
  return *this;
}

JsonText& JsonText::beginArray() {
  separate();
  out_ += '[';
  needComma_ = false;
  return *this;
}

JsonText& JsonText::endArray() {
  out_ += ']';
  needComma_ = true;
  return *this;
}

JsonText& JsonText::key(std::string_view name) {
  separate();
  appendJsonString(out_, name);
  out_ += ':';
  needComma_ = false;
  return *this;
}

JsonText& JsonText::string(std::string_view s) {
  separate();
  appendJsonString(out_, s);
  return *this;
}

JsonText& JsonText::boolean(bool b) {
  separate();
  out_ += b ? "true" : "false";
  return *this;
}

JsonText& JsonText::null() {
  separate();
  out_ += "null";
  return *this;
}

JsonText& JsonText::raw(std::string_view json) {
  separate();
  out_ += json;
  return *this;
}

void JsonText::appendInteger(int64_t v, bool negative) {
  char buf[24];
  // An unsigned value above INT64_MAX arrives wrapped: print it as unsigned.
  auto r = negative ? std::to_chars(buf, buf + sizeof buf, v)
                    : std::to_chars(buf, buf + sizeof buf, static_cast<uint64_t>(v));
  out_.append(buf, r.ptr);
}

JsonText& JsonText::number(double d) {
  if (!std::isfinite(d)) return null();
  separate();
  char buf[32];
  std::to_chars_result r;
  if (std::floor(d) == d && std::fabs(d) < 9e15)
    r = std::to_chars(buf, buf + sizeof buf, static_cast<int64_t>(d));
  else
    r = std::to_chars(buf, buf + sizeof buf, d);
  out_.append(buf, r.ptr);
  return *this;
}

namespace {

// Length of the valid UTF-8 sequence at p (at most n bytes), 0 when it is not valid.
size_t utf8Length(const unsigned char* p, size_t n) {
  unsigned c = p[0];
  size_t len = c >= 0xF0 ? 4 : c >= 0xE0 ? 3 : 2;
  if (c < 0xC2 || c > 0xF4 || len > n) return 0;
  uint32_t cp = c & (len == 2 ? 0x1F : len == 3 ? 0x0F : 0x07);
  for (size_t k = 1; k < len; ++k) {
    if ((p[k] & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (p[k] & 0x3F);
  }
  bool overlong = (len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000);
  if (overlong || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  return len;
}

constexpr uint64_t kOnes = 0x0101010101010101ULL, kHighs = 0x8080808080808080ULL;

constexpr bool hasZeroByte(uint64_t w) {
  return ((w - kOnes) & ~w & kHighs) != 0;
}

// Whether one of the eight bytes is below 0x20, a quote, a backslash or not ASCII: the bytes
// a string literal cannot copy as they are (the usual bit tricks; exact as a yes/no answer).
constexpr bool needsCare(uint64_t w) {
  bool control = ((w - kOnes * 0x20) & ~w & kHighs) != 0;
  return control || (w & kHighs) != 0 || hasZeroByte(w ^ (kOnes * '"')) ||
         hasZeroByte(w ^ (kOnes * '\\'));
}

}  // namespace

void appendJsonString(std::string& out, std::string_view s) {
  static constexpr char kHex[] = "0123456789abcdef";
  out += '"';
  const auto* p = reinterpret_cast<const unsigned char*>(s.data());
  const size_t n = s.size();
  size_t plain = 0;  // start of the run of bytes copied as they are
  for (size_t i = 0; i < n;) {
    uint64_t word;
    if (i + 8 <= n && (std::memcpy(&word, p + i, 8), !needsCare(word))) {
      i += 8;
      continue;
    }
    unsigned c = p[i];
    if (c >= 0x20 && c != '"' && c != '\\' && c < 0x80) {
      ++i;
      continue;
    }
    if (c >= 0x80) {
      if (size_t len = utf8Length(p + i, n - i)) {
        i += len;
        continue;
      }
    }
    out.append(s.data() + plain, i - plain);
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\b':
        out += "\\b";
        break;
      case '\f':
        out += "\\f";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\r':
        out += "\\r";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (c < 0x20) {
          out += "\\u00";
          out += kHex[c >> 4];
          out += kHex[c & 15];
        } else {
          out += "\xEF\xBF\xBD";  // not UTF-8: the replacement character
        }
    }
    plain = ++i;
  }
  out.append(s.data() + plain, n - plain);
  out += '"';
}

}  // namespace hatp
