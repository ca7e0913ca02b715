#pragma once
// Helpers for the tests of the HDDL translation: inputs from text, planning with the HDDL
// search defaults, and translated conditions as short text.
#include <chrono>
#include <cstdint>
#include <string>

#include "hatp/hddl.hpp"
#include "hatp/state.hpp"

namespace hatp::hddltest {

// Every compile-time transformation on, or every one off (as `--transform all|none`).
inline HddlOptions transforms(bool on) {
  HddlOptions o;
  setHddlTransforms(o, on ? "all" : "none");
  return o;
}

inline HddlInput input(const std::string& domain, const std::string& problem) {
  HddlInput in;
  in.domainText = domain;
  in.problemText = problem;
  return in;
}

inline SearchResult plan(const HddlProblem& p, uint64_t nodeLimit = 5'000'000) {
  State state(*p.model);
  SearchOptions o;
  applyHddlSearchDefaults(o);
  o.depthLimit = 1000;
  o.nodeLimit = nodeLimit;
  o.timeLimit = std::chrono::milliseconds(20'000);
  return search(*p.model, state, p.goal, o);
}

// A condition as text: `(on ?r ?o)` for `?o >> ?r.on`, `!(...)`, `a == b`.
inline std::string text(const ast::Expr& e) {
  switch (e.kind) {
    case ast::Expr::Kind::Name:
      return e.text;
    case ast::Expr::Kind::Attr:
      return "(" + e.text + " " + text(*e.args[0]) + ")";
    case ast::Expr::Kind::Unary:
      return e.op + text(*e.args[0]);
    case ast::Expr::Kind::Binary:
      if (e.op == ">>" && e.args[1]->kind == ast::Expr::Kind::Attr)
        return "(" + e.args[1]->text + " " + text(*e.args[1]->args[0]) + " " + text(*e.args[0]) +
               ")";
      return text(*e.args[0]) + " " + e.op + " " + text(*e.args[1]);
    default:
      return "?";
  }
}

inline std::string texts(const ast::Block& block) {
  std::string s;
  for (const auto& e : block) s += (s.empty() ? "" : ", ") + text(*e);
  return s;
}

}  // namespace hatp::hddltest
