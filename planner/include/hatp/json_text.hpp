#pragma once
// JSON text written straight into a string. Plan results are serialized with it: on the
// server's hot path, building an nlohmann tree for a result and tearing it down again cost
// more than the search. The trees that callers still want are parsed from this text, so there
// is one serializer of results, not two to keep in step.
#include <concepts>
#include <cstdint>
#include <string>
#include <string_view>

namespace hatp {

class JsonText {
 public:
  explicit JsonText(std::string& out) : out_(out) {}

  JsonText& beginObject();
  JsonText& endObject();
  JsonText& beginArray();
  JsonText& endArray();
  // An object member's name; the next call writes its value.
  JsonText& key(std::string_view name);
  // A name written in the source (plain ASCII, nothing to escape): copied as it is.
  template <size_t N>
  JsonText& key(const char (&name)[N]) {
    separate();
    out_ += '"';
    out_.append(name, N - 1);
    out_ += "\":";
    needComma_ = false;
    return *this;
  }

  JsonText& string(std::string_view s);
  JsonText& boolean(bool b);
  JsonText& null();
  template <std::integral T>
  requires(!std::same_as<T, bool>) JsonText& integer(T v) {
    separate();
    appendInteger(static_cast<int64_t>(v), std::is_signed_v<T> && v < 0);
    return *this;
  }
  // Whole numbers below 9e15 as integers (costs and durations are mostly whole), others in
  // the shortest form that reads back the same; NaN and infinities as null, like nlohmann.
  JsonText& number(double d);
  // A value that is already JSON text (e.g. an attachment's own serialization).
  JsonText& raw(std::string_view json);

 private:
  void separate() {
    if (needComma_) out_ += ',';
    needComma_ = true;
  }
  void appendInteger(int64_t v, bool negative);

  std::string& out_;
  bool needComma_ = false;
};

// The text of one object whose members `writeMembers(JsonText&)` writes.
template <class WriteMembers>
std::string jsonObjectText(WriteMembers&& writeMembers) {
  std::string text;
  JsonText w(text);
  w.beginObject();
  writeMembers(w);
  w.endObject();
  return text;
}

// Appends `s` as a JSON string literal: quotes, escapes as nlohmann writes them, and each byte
// that is not part of valid UTF-8 replaced by U+FFFD.
void appendJsonString(std::string& out, std::string_view s);

}  // namespace hatp
