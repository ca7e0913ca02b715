// The malformed-input corpus: planner/tests/malformed/*.hatp, each a small domain with one
// mistake. The first line of each file says where the first error must be and what its
// message must contain:
//   // expect: LINE:COL: SUBSTRING
// optionally followed by what a better diagnostic would say (checked only by the disabled
// test below, which documents known weaknesses):
//   // expect: LINE:COL: SUBSTRING // better: LINE:COL: SUBSTRING
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "hatp/model.hpp"

namespace hatp {
namespace {

namespace fs = std::filesystem;

struct Expectation {
  uint32_t line = 0, column = 0;
  std::string substring;
};

struct CorpusFile {
  std::string name;  // file name, e.g. "lex_bad_byte.hatp"
  std::string text;
  std::optional<Expectation> expect, better;
};

std::optional<Expectation> parseExpectation(const std::string& s) {
  static const std::regex re(R"(^(\d+):(\d+): (.+)$)");
  std::smatch m;
  if (!std::regex_match(s, m, re)) return std::nullopt;
  return Expectation{static_cast<uint32_t>(std::stoul(m[1])),
                     static_cast<uint32_t>(std::stoul(m[2])), m[3]};
}

std::vector<CorpusFile> corpus() {
  std::vector<CorpusFile> files;
  fs::path dir = fs::path(HATP_SOURCE_DIR) / "planner" / "tests" / "malformed";
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".hatp") continue;
    CorpusFile f;
    f.name = entry.path().filename().string();
    std::ifstream in(entry.path(), std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    f.text = ss.str();
    std::string first = f.text.substr(0, f.text.find('\n'));
    if (!first.empty() && first.back() == '\r') first.pop_back();
    const std::string prefix = "// expect: ", betterMark = " // better: ";
    if (first.rfind(prefix, 0) == 0) {
      std::string rest = first.substr(prefix.size());
      size_t b = rest.find(betterMark);
      if (b != std::string::npos) {
        f.better = parseExpectation(rest.substr(b + betterMark.size()));
        rest = rest.substr(0, b);
      }
      f.expect = parseExpectation(rest);
    }
    files.push_back(std::move(f));
  }
  std::sort(files.begin(), files.end(),
            [](const CorpusFile& a, const CorpusFile& b) { return a.name < b.name; });
  return files;
}

// The diagnostics of compiling the file as a domain; empty when it compiles. Any exception
// other than DiagnosticError is a test failure.
std::vector<Diagnostic> diagnosticsOf(const CorpusFile& f) {
  ModelInput in;
  in.domainName = f.name;
  in.domainText = f.text;
  try {
    compileModel(in, FunctionRegistry());
  } catch (const DiagnosticError& e) {
    return e.diagnostics();
  } catch (const std::exception& e) {
    ADD_FAILURE() << f.name << ": threw " << typeid(e).name() << ": " << e.what();
  }
  return {};
}

const Diagnostic* firstError(const std::vector<Diagnostic>& ds) {
  for (const auto& d : ds)
    if (d.severity == Severity::Error) return &d;
  return nullptr;
}

void checkAgainst(const CorpusFile& f, const Expectation& want) {
  std::vector<Diagnostic> ds = diagnosticsOf(f);
  const Diagnostic* d = firstError(ds);
  if (!d) {
    ADD_FAILURE() << f.name << ": compiles, but expected an error at " << want.line << ":"
                  << want.column << " containing \"" << want.substring << "\"";
    return;
  }
  EXPECT_EQ(d->file, f.name) << f.name;
  EXPECT_EQ(d->line, want.line) << f.name << ": " << d->format();
  EXPECT_EQ(d->column, want.column) << f.name << ": " << d->format();
  EXPECT_NE(d->message.find(want.substring), std::string::npos)
      << f.name << ": expected the message to contain \"" << want.substring << "\", got "
      << d->format();
}

TEST(Malformed, CorpusIsLargeAndEveryFileHasAnExpectation) {
  std::vector<CorpusFile> files = corpus();
  EXPECT_GE(files.size(), 30u);
  for (const auto& f : files) {
    EXPECT_TRUE(f.expect.has_value())
        << f.name << ": first line must be '// expect: LINE:COL: SUBSTRING'";
  }
}

TEST(Malformed, FirstErrorHasTheExpectedPositionAndMessage) {
  for (const auto& f : corpus()) {
    if (!f.expect) continue;
    SCOPED_TRACE(f.name);
    checkAgainst(f, *f.expect);
  }
}

TEST(Malformed, EveryDiagnosticIsPositionedAndFormatted) {
  for (const auto& f : corpus()) {
    SCOPED_TRACE(f.name);
    std::set<std::pair<uint32_t, uint32_t>> errorPlaces;
    for (const auto& d : diagnosticsOf(f)) {
      EXPECT_EQ(d.file, f.name);
      EXPECT_GT(d.line, 0u) << d.message;
      EXPECT_GT(d.column, 0u) << d.message;
      EXPECT_FALSE(d.message.empty());
      std::string prefix = f.name + ":" + std::to_string(d.line) + ":" + std::to_string(d.column) +
                           ": " + (d.severity == Severity::Error ? "error" : "warning") + ": ";
      EXPECT_EQ(d.format().rfind(prefix, 0), 0u) << d.format();
      // One mistake, one error per place: no duplicated report of the same problem.
      if (d.severity == Severity::Error) {
        EXPECT_TRUE(errorPlaces.insert({d.line, d.column}).second)
            << "two errors at " << d.line << ":" << d.column << ": " << d.format();
      }
    }
  }
}

// Known weaknesses of the diagnostics: what a better message or position would be. Run with
// --gtest_also_run_disabled_tests to see them.
TEST(Malformed, DISABLED_BetterDiagnostics) {
  for (const auto& f : corpus()) {
    if (!f.better) continue;
    SCOPED_TRACE(f.name);
    checkAgainst(f, *f.better);
  }
}

}  // namespace
}  // namespace hatp
