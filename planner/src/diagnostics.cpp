#include "hatp/diagnostics.hpp"

namespace hatp {

std::string Diagnostic::format() const {
  std::string out = file.empty() ? "<input>" : file;
  if (line > 0) out += ":" + std::to_string(line) + ":" + std::to_string(column);
  out += severity == Severity::Error ? ": error: " : ": warning: ";
  out += message;
  return out;
}

static std::string joinMessages(const std::vector<Diagnostic>& ds) {
  std::string s;
  for (const auto& d : ds) {
    if (d.severity != Severity::Error) continue;
    if (!s.empty()) s += "\n";
    s += d.format();
  }
  return s.empty() ? "invalid input" : s;
}

DiagnosticError::DiagnosticError(std::vector<Diagnostic> diagnostics)
    : std::runtime_error(joinMessages(diagnostics)), diagnostics_(std::move(diagnostics)) {}

void DiagnosticSink::add(Severity severity, SourceLoc loc, std::string message) {
  Diagnostic d;
  d.severity = severity;
  if (sources_ && loc.file < sources_->names.size()) d.file = sources_->names[loc.file];
  d.line = loc.line;
  d.column = loc.column;
  d.message = std::move(message);
  diagnostics_.push_back(std::move(d));
  if (severity == Severity::Error) ++errors_;
}

void DiagnosticSink::error(SourceLoc loc, std::string message) {
  add(Severity::Error, loc, std::move(message));
}

void DiagnosticSink::warning(SourceLoc loc, std::string message) {
  add(Severity::Warning, loc, std::move(message));
}

void DiagnosticSink::throwIfErrors() const {
  if (errors_ > 0) throw DiagnosticError(diagnostics_);
}

}  // namespace hatp
