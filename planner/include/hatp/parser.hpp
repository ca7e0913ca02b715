#pragma once
// Text to syntax tree. Errors are reported to the sink with file:line:column; the parser never
// crashes or loops on any byte sequence (nesting is bounded).
#include <string_view>

#include "hatp/ast.hpp"
#include "hatp/diagnostics.hpp"

namespace hatp {

// A domain file: `factdatabase {...} HTN {...} timePart {...}` (blocks in any order).
void parseDomainText(const SourceSet& sources, uint32_t file, ast::Program& out,
                     DiagnosticSink& sink);

// A state ("problem") file: the body of a factdatabase block.
void parseStateText(const SourceSet& sources, uint32_t file, ast::Program& out,
                    DiagnosticSink& sink);

// A goal: `Task(a, b); Task2(c)`; tasks are totally ordered as written.
std::vector<ast::TaskCall> parseGoalText(const SourceSet& sources, uint32_t file,
                                         DiagnosticSink& sink);

// Social rules given apart from the domain (a request's): the items of a `socialRules` block
// (`humans {...}`, rules), with or without the `socialRules { }` wrapper.
void parseSocialRulesText(const SourceSet& sources, uint32_t file, ast::Program& out,
                          DiagnosticSink& sink);

// `name=value` from the command line: either a constant (`cost1=2`) or a full definition
// (`dist(Location A, Location B)=size(A.adjacent)`).
bool parseFunctionBinding(const SourceSet& sources, uint32_t file, ast::Program& out,
                          DiagnosticSink& sink);

}  // namespace hatp
