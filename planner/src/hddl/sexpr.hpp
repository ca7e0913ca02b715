#pragma once
// S-expressions of an HDDL file: the nodes of one file in flat arrays (lists point into
// `kids`), each with its line and column, read by one pass of the lexer (lexer.cpp).
#include <cctype>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "hatp/diagnostics.hpp"

namespace hatp::hddl {

struct SNode {
  uint32_t begin = 0, count = 0;  // list: children in SExprs::kids; atom: bytes of the text
  uint32_t line = 0, column = 0;
  bool list = false;
};

struct SExprs {
  std::string_view text;
  uint32_t file = 0;
  std::vector<SNode> nodes;
  std::vector<uint32_t> kids;
  std::vector<uint32_t> top;

  bool isList(uint32_t n) const { return nodes[n].list; }
  std::string_view atom(uint32_t n) const {
    const SNode& s = nodes[n];
    return s.list ? std::string_view() : text.substr(s.begin, s.count);
  }
  uint32_t size(uint32_t n) const { return nodes[n].list ? nodes[n].count : 0; }
  uint32_t child(uint32_t n, uint32_t i) const { return kids[nodes[n].begin + i]; }
  SourceLoc loc(uint32_t n) const { return {file, nodes[n].line, nodes[n].column}; }
  // The first element of a list when it is an atom, else "".
  std::string_view head(uint32_t n) const {
    if (!isList(n) || size(n) == 0 || isList(child(n, 0))) return {};
    return atom(child(n, 0));
  }
};

// Reads `text` (file number `file` in the diagnostics); false, with an error at the place, on
// unbalanced parentheses, control characters or nesting over 10000 levels.
bool lexSexprs(std::string_view text, uint32_t file, SExprs& out, DiagnosticSink& sink);

// Case-insensitive equality (HDDL keywords and connectives).
inline bool ieq(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i])))
      return false;
  return true;
}

inline bool isVariable(std::string_view s) {
  return !s.empty() && s[0] == '?';
}

inline std::string quoted(std::string_view s) {
  std::string q;
  q.reserve(s.size() + 2);
  q += '\'';
  q += s;
  q += '\'';
  return q;
}

}  // namespace hatp::hddl
