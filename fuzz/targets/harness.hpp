#pragma once
// What the fuzz targets share: splitting one input into the parts a reader takes, and the
// checks that turn a wrong-but-not-crashing answer into a finding (abort: libFuzzer keeps the
// input as a crash).
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

namespace hatp::fuzz {

// The input as text.
inline std::string_view text(const uint8_t* data, size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

// Splits at each line holding only "%%" (the seeds are domain, state and goal texts joined
// so), into at most `maxParts` parts; the last part keeps any further separators.
inline std::vector<std::string> splitParts(std::string_view in, size_t maxParts) {
  constexpr std::string_view kSep = "\n%%\n";
  std::vector<std::string> parts;
  while (parts.size() + 1 < maxParts) {
    size_t at = in.find(kSep);
    if (at == std::string_view::npos) break;
    parts.emplace_back(in.substr(0, at + 1));  // keeps the line's newline
    in.remove_prefix(at + kSep.size());
  }
  parts.emplace_back(in);
  return parts;
}

// A broken promise of the code under test, not a crash of it: reported like one.
[[noreturn]] inline void finding(const std::string& what) {
  std::fprintf(stderr, "FINDING: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}

}  // namespace hatp::fuzz
