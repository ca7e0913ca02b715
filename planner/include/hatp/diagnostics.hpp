#pragma once
// Diagnostics: every message names its place (file:line:column) and what was expected.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace hatp {

struct SourceLoc {
  uint32_t file = 0;  // index into SourceSet::names
  uint32_t line = 0;  // 1-based; 0 means "no position"
  uint32_t column = 0;
};

enum class Severity { Error, Warning };

struct Diagnostic {
  Severity severity = Severity::Error;
  std::string file;
  uint32_t line = 0;
  uint32_t column = 0;
  std::string message;

  // "file:line:column: error: message"
  std::string format() const;
};

// The files a model was built from, so a SourceLoc can be printed.
struct SourceSet {
  std::vector<std::string> names;
  std::vector<std::string> texts;
  uint32_t add(std::string name, std::string text) {
    names.push_back(std::move(name));
    texts.push_back(std::move(text));
    return static_cast<uint32_t>(names.size() - 1);
  }
};

// Thrown by the front end when input cannot be accepted. Carries every error found.
class DiagnosticError : public std::runtime_error {
 public:
  explicit DiagnosticError(std::vector<Diagnostic> diagnostics);
  const std::vector<Diagnostic>& diagnostics() const { return diagnostics_; }

 private:
  std::vector<Diagnostic> diagnostics_;
};

class DiagnosticSink {
 public:
  explicit DiagnosticSink(const SourceSet* sources) : sources_(sources) {}
  void error(SourceLoc loc, std::string message);
  void warning(SourceLoc loc, std::string message);
  bool hasErrors() const { return errors_ > 0; }
  const std::vector<Diagnostic>& all() const { return diagnostics_; }
  // Throws DiagnosticError if any error was reported.
  void throwIfErrors() const;

 private:
  void add(Severity severity, SourceLoc loc, std::string message);
  const SourceSet* sources_;
  std::vector<Diagnostic> diagnostics_;
  int errors_ = 0;
};

}  // namespace hatp
