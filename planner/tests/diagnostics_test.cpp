// Messages for careless input (issue 16, defect 10; defect 6 for integers): the root cause
// once, what a truncated file left open, and integers out of range said to be so.
#include <gmock/gmock.h>

#include "test_util.hpp"

namespace hatp {
namespace {

using ::testing::HasSubstr;

std::vector<Diagnostic> errorsOf(const std::string& domain) {
  try {
    test::compile(domain);
  } catch (const DiagnosticError& e) {
    return e.diagnostics();
  }
  return {};
}

// Sally-Anne with the declaration of Object misspelt: every attribute, entity and parameter of
// that type used to be reported too (27 errors here, 55 in a larger domain).
TEST(Diagnostics, AnUndeclaredTypeIsReportedOnceWithItsLikelyName) {
  std::string text = test::readSource("examples/beliefs/sally_anne.hatp");
  const std::string decl = "define entityType Object;";
  ASSERT_NE(text.find(decl), std::string::npos);
  text.replace(text.find(decl), decl.size(), "define entityType Objectt;");
  std::vector<Diagnostic> ds = errorsOf(text);
  ASSERT_EQ(ds.size(), 1u) << (ds.size() > 1 ? ds[1].format() : "");
  EXPECT_THAT(ds[0].message, HasSubstr("unknown type 'Object': did you mean 'Objectt'?"));
  EXPECT_THAT(ds[0].message, HasSubstr("its other uses are not reported"));
  EXPECT_EQ(ds[0].line, 19u);  // its first use: `dynamic atom Object holds;`
}

TEST(Diagnostics, TwoUnknownTypesAreTwoErrors) {
  std::vector<Diagnostic> ds = errorsOf(
      "factdatabase { define entityAttributes Agent { dynamic atom Place at; dynamic atom Thing "
      "holds; } A = new Agent; P = new Place; T = new Thing; A.at = P; A.holds = T; }");
  ASSERT_EQ(ds.size(), 2u);
  EXPECT_THAT(ds[0].message, HasSubstr("'Place'"));
  EXPECT_THAT(ds[1].message, HasSubstr("'Thing'"));
}

// A file cut short says what it left open, innermost first, each where it opened.
TEST(Diagnostics, ATruncatedFileNamesWhatItLeftOpen) {
  std::string text = test::readSource("examples/beliefs/sally_anne.hatp");
  text = text.substr(0, text.find("2: Enter(H) > 1;"));  // inside the second decomposition
  std::string error = test::compileError(text);
  EXPECT_THAT(error, HasSubstr("found end of input (the file ends inside 'subtasks' opened at"));
  EXPECT_THAT(error, HasSubstr("inside method 'SallyAnne' opened at 95:3"));
  EXPECT_THAT(error, HasSubstr("inside 'HTN' opened at 36:1: a '}' is missing)"));
}

TEST(Diagnostics, IntegerLiteralsUpToTheLargest) {
  const std::string head =
      "factdatabase { define entityAttributes Agent { dynamic atom int n; } "
      "X = new Agent; X.n = ";
  EXPECT_EQ(test::compileError(head + "9223372036854775807; }"), "");
  EXPECT_EQ(test::compileError(head + "-9223372036854775807; }"), "");
  EXPECT_THAT(test::compileError(head + "9223372036854775808; }"),
              HasSubstr("integer literal 9223372036854775808 is out of range"));
}

// Integer arithmetic that leaves the 64-bit range is a run-time error of the domain (it
// wrapped silently before): the search stops with an error naming the place.
TEST(Diagnostics, IntegerOverflowIsARunTimeError) {
  auto model = test::compile(
      "factdatabase { define entityAttributes Agent { dynamic atom int n; } X = new Agent; "
      "X.n = 9223372036854775807; }\n"
      "HTN { action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; } }");
  SearchResult r = test::plan(*model, "step(X)");
  EXPECT_EQ(r.status, PlanStatus::Error);
  EXPECT_THAT(r.error, HasSubstr("integer overflow: 9223372036854775807 + 1"));
  EXPECT_THAT(r.error, HasSubstr("test.hatp:2:"));
  auto fits = test::compile(
      "factdatabase { define entityAttributes Agent { dynamic atom int n; } X = new Agent; "
      "X.n = 9223372036854775806; }\n"
      "HTN { action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; } }");
  EXPECT_NE(test::plan(*fits, "step(X)").status, PlanStatus::Error);
}

}  // namespace
}  // namespace hatp
