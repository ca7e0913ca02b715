// The s-expression lexer of the HDDL front end (sexpr.hpp).
#include <cstdio>
#include <string>

#include "hddl/sexpr.hpp"

namespace hatp::hddl {

namespace {

constexpr uint32_t kMaxParenDepth = 10000;  // s-expression nesting

bool isSpace(unsigned char c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
}

}  // namespace

// One pass over the text; lists are closed with an explicit stack, so any input is handled in
// linear time without recursion.
bool lexSexprs(std::string_view text, uint32_t file, SExprs& out, DiagnosticSink& sink) {
  out.text = text;
  out.file = file;
  out.nodes.reserve(text.size() / 4 + 16);
  out.kids.reserve(text.size() / 4 + 16);
  std::vector<uint32_t> open;     // list nodes not yet closed
  std::vector<size_t> openStart;  // where each open list's children start in `pending`
  std::vector<uint32_t> pending;  // children of the open lists (and top-level nodes)
  uint32_t line = 1;
  size_t lineStart = 0;
  size_t i = 0;
  const size_t n = text.size();
  auto col = [&](size_t at) { return static_cast<uint32_t>(at - lineStart + 1); };
  while (i < n) {
    unsigned char c = static_cast<unsigned char>(text[i]);
    if (c == '\n') {
      ++line;
      lineStart = ++i;
      continue;
    }
    if (isSpace(c)) {
      ++i;
      continue;
    }
    if (c == ';') {
      while (i < n && text[i] != '\n') ++i;
      continue;
    }
    if (c == '(') {
      if (open.size() >= kMaxParenDepth) {
        sink.error({file, line, col(i)}, "parentheses nested more than " +
                                             std::to_string(kMaxParenDepth) + " levels deep");
        return false;
      }
      SNode node;
      node.list = true;
      node.line = line;
      node.column = col(i);
      open.push_back(static_cast<uint32_t>(out.nodes.size()));
      openStart.push_back(pending.size());
      out.nodes.push_back(node);
      ++i;
      continue;
    }
    if (c == ')') {
      if (open.empty()) {
        sink.error({file, line, col(i)}, "unexpected ')' (no '(' is open here)");
        return false;
      }
      uint32_t id = open.back();
      size_t start = openStart.back();
      open.pop_back();
      openStart.pop_back();
      SNode& node = out.nodes[id];
      node.begin = static_cast<uint32_t>(out.kids.size());
      node.count = static_cast<uint32_t>(pending.size() - start);
      out.kids.insert(out.kids.end(), pending.begin() + static_cast<std::ptrdiff_t>(start),
                      pending.end());
      pending.resize(start);
      pending.push_back(id);
      ++i;
      continue;
    }
    if (c < 0x20 || c == 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "0x%02x", c);
      sink.error({file, line, col(i)}, std::string("unexpected control character ") + buf);
      return false;
    }
    size_t begin = i;
    while (i < n) {
      unsigned char d = static_cast<unsigned char>(text[i]);
      if (isSpace(d) || d == '(' || d == ')' || d == ';') break;
      if (d < 0x20 || d == 0x7f) break;
      ++i;
    }
    SNode node;
    node.begin = static_cast<uint32_t>(begin);
    node.count = static_cast<uint32_t>(i - begin);
    node.line = line;
    node.column = col(begin);
    pending.push_back(static_cast<uint32_t>(out.nodes.size()));
    out.nodes.push_back(node);
  }
  if (!open.empty()) {
    const SNode& o = out.nodes[open.back()];
    sink.error({file, line, col(i)}, "unexpected end of file: the '(' at line " +
                                         std::to_string(o.line) + ", column " +
                                         std::to_string(o.column) + " is not closed");
    return false;
  }
  out.top = std::move(pending);
  return true;
}

}  // namespace hatp::hddl
