// HATP -> HDDL export (docs/hddl-export.md): round trips (the HATP original and its HDDL export
// planned with branch and bound give plans of the same cost, the exported plan replays as
// valid through the IPC plan verifier, the exported text compiles without a diagnostic), and
// constructs that cannot be exported are named with file:line:column.
#include "hatp/hddl_export.hpp"

#include <gtest/gtest.h>

#include <chrono>

#include "hatp/hddl.hpp"
#include "hatp/hddl_verify.hpp"
#include "test_util.hpp"

namespace hatp::test {
namespace {

SearchResult optimal(const Model& m, const Goal& g) {
  State s(m);
  SearchOptions o;
  o.mode = SearchMode::Optimal;
  o.timeLimit = std::chrono::milliseconds(20'000);
  return search(m, s, g, o);
}

// Plans both and compares; returns the cost (-1 when no plan).
double roundTrip(const std::string& domain, const std::string& state, const std::string& goal,
                 std::string* hddlPlan = nullptr) {
  auto m = compile(domain, state);
  Goal g = compileGoal(*m, goal);
  SearchResult a = optimal(*m, g);
  EXPECT_TRUE(a.status == PlanStatus::Optimal || a.status == PlanStatus::NoPlan)
      << statusName(a.status) << " " << a.error;
  HddlExport x = exportHddl(*m, g);
  HddlInput in;
  in.domainText = x.domain;
  in.problemText = x.problem;
  HddlProblem p;
  try {
    p = compileHddl(in);
  } catch (const DiagnosticError& e) {
    ADD_FAILURE() << e.diagnostics()[0].format() << "\n" << x.domain << "\n" << x.problem;
    return -2;
  }
  for (const auto& w : p.warnings) ADD_FAILURE() << w.format();
  SearchResult b = optimal(*p.model, p.goal);
  EXPECT_EQ(statusName(a.status), std::string(statusName(b.status))) << x.domain;
  if (!a.plan || !b.plan) {
    EXPECT_EQ(bool(a.plan), bool(b.plan));
    return -1;
  }
  EXPECT_EQ(a.plan->cost, b.plan->cost) << actionsText(*m, a) << "\n"
                                        << actionsText(*p.model, b) << "\n"
                                        << x.domain;
  std::string ipc = planToIpc(*p.model, *b.plan);
  VerifyResult v = verifyIpcPlan(*p.model, p.goal, ipc);
  EXPECT_TRUE(v.valid) << v.violation << "\n" << ipc;
  EXPECT_EQ(v.cost, b.plan->cost);
  if (hddlPlan) *hddlPlan = actionsText(*p.model, b);
  return a.plan->cost;
}

// The first error of exporting, formatted ("" when it exports).
std::string exportError(const std::string& domain, const std::string& state,
                        const std::string& goal) {
  auto m = compile(domain, state);
  Goal g = compileGoal(*m, goal);
  try {
    exportHddl(*m, g);
  } catch (const DiagnosticError& e) {
    return e.diagnostics().at(0).format();
  }
  return "";
}

TEST(HddlExport, DwrRoundTrip) {
  EXPECT_EQ(roundTrip(readSource("examples/dwr/dwr.hatp"), readSource("examples/dwr/problem.hatp"),
                      "Transport(C1,P21); Transport(C2,P22)"),
            21);
  EXPECT_EQ(roundTrip(readSource("examples/dwr/dwr.hatp"), readSource("examples/dwr/problem.hatp"),
                      "Transport(C2,P21)"),
            roundTrip(readSource("examples/dwr/dwr.hatp"), readSource("examples/dwr/problem.hatp"),
                      "Transport(C2,P21)"));
}

TEST(HddlExport, CleanTableRoundTrip) {
  // Social rules are not exported: the HATP side plans without a judge too.
  EXPECT_EQ(roundTrip(readSource("examples/cleantable/cleantable.hatp"),
                      readSource("examples/cleantable/problem.hatp"), "CleanTable(TABLE1)"),
            14);
}

// Sets, atoms (with NULL), strings, SELECT, goal blocks, constant and function costs.
const char* kCarry = R"(
factdatabase {
  define entityType Room, Box;
  define entityType Robot : Agent;
  define entityAttributes Agent { static atom string kind; dynamic atom Room at; dynamic atom Box holding; }
  define entityAttributes Room { static set Room doors; }
  define entityAttributes Box { dynamic atom Room in; }
}
HTN {
  function walkCost(Room A, Room B) = 2 + 1;
  action Go(Agent R, Room A, Room B) {
    preconditions { R.at == A; B >> A.doors; R.kind == "ROBOT"; };
    effects { R.at = B; };
    cost { walkCost(A, B) };
  }
  action Pick(Agent R, Box X, Room A) {
    preconditions { R.at == A; X.in == A; R.holding == NULL; };
    effects { R.holding = X; X.in = NULL; };
    cost { 1 };
  }
  action Drop(Agent R, Box X, Room A) {
    preconditions { R.at == A; R.holding == X; };
    effects { R.holding = NULL; X.in = A; };
  }
  method GoTo(Agent R, Room T) {
    goal { R.at == T; };
    { preconditions { T >> R.at.doors; }; subtasks { 1: Go(R, R.at, T); }; }
    {
      preconditions { T !>> R.at.doors; };
      subtasks {
        N = SELECT(Room, {N >> R.at.doors; EXIST(Room M, {M >> N.doors;}, {M == T;});});
        1: Go(R, R.at, N);
        2: Go(R, N, T) > 1;
      };
    }
  }
  method Bring(Box X, Room T) {
    goal { X.in == T; };
    {
      subtasks {
        R = SELECT(Agent, {R.kind == "ROBOT"; R.holding == NULL;});
        S = SELECT(Room, {X.in == S;});
        1: GoTo(R, S);
        2: Pick(R, X, S) > 1;
        3: GoTo(R, T) > 2;
        4: Drop(R, X, T) > 3;
      };
    }
  }
}
)";
const char* kCarryState = R"(
  R1, R2, H = new Robot;  A, B, C, D = new Room;  X1, X2 = new Box;
  R1.kind = "ROBOT"; R2.kind = "ROBOT"; H.kind = "HUMAN";
  R1.at = A; R2.at = D; H.at = C;
  A.doors = {B}; B.doors = {A, C}; C.doors = {B, D}; D.doors = {C};
  X1.in = C; X2.in = B;
)";

TEST(HddlExport, SetsAtomsSelectAndCosts) {
  EXPECT_EQ(roundTrip(kCarry, kCarryState, "Bring(X1, A)"), 11);  // R2: D-C, pick, C-B-A, drop
  EXPECT_GT(roundTrip(kCarry, kCarryState, "Bring(X1, A); Bring(X2, D)"), 0);
  EXPECT_EQ(roundTrip(kCarry, kCarryState, "Bring(X1, C)"), 0);   // goal block: nothing to do
  EXPECT_EQ(roundTrip(kCarry, kCarryState, "Go(R1, A, C)"), -1);  // no plan either side
}

// SELECTONCE keeps only the first candidate: the exported method must not find the cheaper
// second one.
const char* kOnce = R"(
factdatabase {
  define entityType Tool;
  define entityAttributes Tool { static atom int weight; static atom bool usable; }
  define entityAttributes Agent { dynamic set Tool used; }
}
HTN {
  action Use(Agent A, Tool T) { preconditions { T.usable == true; }; effects { A.used <<= T; }; cost { 1 }; }
  action Heavy(Agent A, Tool T) { preconditions { T.weight == 5; }; effects { A.used <<= T; }; cost { 10 }; }
  method Work(Agent A) {
    { subtasks { T = SELECTONCE(Tool, {T.weight != 1;}); 1: Heavy(A, T); }; }
    { subtasks { T = SELECTONCE(Tool, {T.usable == true;}); 1: Use(A, T); }; }
  }
}
)";

TEST(HddlExport, SelectOnceFirstCandidateOnly) {
  // Heavy takes the first tool that is not light (T1), Use the first usable one (T2).
  std::string state =
      "P = new Agent; T0, T1, T2, T3 = new Tool; T0.weight = 1; T1.weight = 5;"
      " T2.weight = 5; T2.usable = true; T3.usable = true;";
  EXPECT_EQ(roundTrip(kOnce, state, "Work(P)"), 1);
  std::string state2 =
      "P = new Agent; T0, T1 = new Tool; T0.weight = 2; T1.weight = 5;"
      " T1.usable = true;";
  // Heavy: first non-light tool is T0 (weight 2): Heavy fails. Use: first usable is T1: 1.
  EXPECT_EQ(roundTrip(kOnce, state2, "Work(P)"), 1);
  std::string state3 = "P = new Agent; T0, T1 = new Tool; T0.weight = 2; T1.weight = 5;";
  // Nothing usable, and SELECTONCE stops at T0 for Heavy: no plan (SELECT would find T1).
  EXPECT_EQ(roundTrip(kOnce, state3, "Work(P)"), -1);
}

// IF/ELSE and FORALL effects, effects that read what earlier ones wrote (sets, bools),
// possibly equal arguments, partial order.
const char* kLamps = R"(
factdatabase {
  define entityType Lamp, Room;
  define entityAttributes Lamp { static atom Room room; dynamic atom bool on; }
  define entityAttributes Agent { dynamic atom Room at; dynamic set Lamp seen; dynamic atom Lamp hand; }
}
HTN {
  action Toggle(Agent A, Lamp L) {
    preconditions { A.at == L.room; };
    effects { IF{L.on == true;}{L.on = false;} ELSE {L.on = true;} A.seen <<= L; };
    cost { 2 };
  }
  action AllOff(Agent A, Room R) {
    preconditions { A.at == R; };
    effects { FORALL(Lamp L, {L.room == R;}, {L.on = false;}); };
    cost { 3 };
  }
  action Walk(Agent A, Room R) { effects { A.at = R; A.seen <<= NULL_LAMP; IF{NULL_LAMP >> A.seen;}{A.hand = NULL_LAMP;} }; cost { 1 }; }
  action Forget(Agent A, Lamp L, Lamp M) {
    effects { A.seen <<= L; A.seen =>> M; IF{L >> A.seen;}{A.hand = L;} };
    cost { 1 };
  }
  action Pass(Agent A, Agent B, Lamp L) {
    preconditions { A.hand == L; };
    effects { A.hand = NULL; B.hand = L; };
    cost { 1 };
  }
  method LightOnly(Agent A, Lamp L) {
    goal { L.on == true; FORALL(Lamp M, {M.room == L.room; M != L;}, {M.on == false;}); };
    {
      preconditions { A.at == L.room; };
      subtasks {
        1: AllOff(A, L.room);
        2: Toggle(A, L) > 1;
      };
    }
    {
      preconditions { A.at != L.room; };
      subtasks { 1: Walk(A, L.room); 2: LightOnly(A, L) > 1; };
    }
  }
  method Both(Agent A, Lamp L, Lamp M) {
    {
      subtasks { 1: Walk(A, L.room); 2: Toggle(A, L) > 1; 3: Walk(A, M.room); 4: Toggle(A, M) > 3; };
    }
  }
  method Unordered(Agent A, Lamp L, Lamp M) {
    { subtasks { 1: Visit(A, L); 2: Visit(A, M); 3: Walk(A, K1); 4: Done(A) > 1, > 2; }; }
  }
  method Visit(Agent A, Lamp L) {
    goal { L >> A.seen; };
    { preconditions { A.at == L.room; }; subtasks { 1: Toggle(A, L); }; }
    { preconditions { A.at != L.room; }; subtasks { 1: Walk(A, L.room); 2: Toggle(A, L) > 1; }; }
  }
  method Done(Agent A) { { preconditions { A.at == K2; }; subtasks {}; } }
}
)";
const char* kLampsState = R"(
  P, Q = new Agent; K1, K2 = new Room; L1, L2, L3, NULL_LAMP = new Lamp;
  L1.room = K1; L2.room = K1; L3.room = K2; NULL_LAMP.room = K2;
  L2.on = true; P.at = K2; Q.at = K1; P.hand = L3;
)";

TEST(HddlExport, ConditionalEffectsAndPartialOrder) {
  EXPECT_EQ(roundTrip(kLamps, kLampsState, "LightOnly(P, L1)"), 1 + 3 + 2);
  EXPECT_EQ(roundTrip(kLamps, kLampsState, "LightOnly(Q, L1)"), 3 + 2);
  EXPECT_EQ(roundTrip(kLamps, kLampsState, "LightOnly(Q, L2)"), 0);
  EXPECT_EQ(roundTrip(kLamps, kLampsState, "Both(P, L1, L2); Toggle(P, L2)"), 1 + 2 + 1 + 2 + 2);
  // Two visits in either order, Done (at K2) after both, a walk to K1 anywhere.
  EXPECT_GT(roundTrip(kLamps, kLampsState, "Unordered(P, L3, L1)"), 0);
  EXPECT_GT(roundTrip(kLamps, kLampsState, "Unordered(P, L1, L3)"), 0);
  // Sets written then read (Forget: add L, remove M, then test L): with L == M the test fails.
  EXPECT_EQ(roundTrip(kLamps, kLampsState, "Forget(P, L1, L1); Pass(P, Q, L3)"), 2);
  EXPECT_EQ(roundTrip(kLamps, kLampsState, "Forget(P, L1, L2); Pass(P, Q, L1)"), 2);
  EXPECT_EQ(roundTrip(kLamps, kLampsState, "Forget(P, L1, L1); Pass(P, Q, L1)"), -1);
  // Pass to oneself: A == B, the later assignment wins (B.hand = L).
  EXPECT_EQ(roundTrip(kLamps, kLampsState, "Pass(P, P, L3); Pass(P, Q, L3)"), 2);
  EXPECT_EQ(roundTrip(kLamps, kLampsState, "Walk(P, K1); Pass(P, Q, NULL_LAMP)"), 2);
}

TEST(HddlExport, ExportedTextShape) {
  auto m = compile(kCarry, kCarryState);
  HddlExport x = exportHddl(*m, compileGoal(*m, "Bring(X1, A)"));
  EXPECT_NE(x.domain.find("(holding ?e - object ?v - object)"), std::string::npos);
  EXPECT_NE(x.domain.find("(increase (total-cost) 3)"), std::string::npos);
  EXPECT_NE(x.domain.find("str_ROBOT - hatp_string"), std::string::npos);
  EXPECT_NE(x.problem.find("(holding R1 null)"), std::string::npos);
  EXPECT_NE(x.problem.find("(doors B C)"), std::string::npos);
  EXPECT_NE(x.problem.find("(:htn :ordered-subtasks (and (g0 (Bring X1 A))))"), std::string::npos);
  EXPECT_NE(x.problem.find("(:metric minimize (total-cost))"), std::string::npos);
}

TEST(HddlExport, UnexportableConstructsNamed) {
  const char* head = R"(factdatabase {
  define entityType Place;
  define entityAttributes Place { static atom int pos; }
  define entityAttributes Agent { dynamic atom Place at; dynamic atom Place last; }
}
HTN {
)";
  std::string state = "R = new Agent; P1, P2 = new Place; P1.pos = 1; P2.pos = 4; R.at = P1;";
  // A cost that depends on the arguments.
  EXPECT_EQ(exportError(std::string(head) + R"(  function d(Place A, Place B) = abs(A.pos - B.pos);
  action Go(Agent R, Place A, Place B) { effects { R.at = B; }; cost { d(A, B) }; }
})",
                        state, "Go(R, P1, P2)"),
            "test.hatp:8:72: error: the cost of 'Go' depends on the arguments or the state: only "
            "constant costs can be exported");
  // Arithmetic in a precondition.
  EXPECT_EQ(exportError(std::string(head) + R"(  action Go(Agent R, Place B) {
    preconditions { B.pos > R.at.pos; };
    effects { R.at = B; };
  }
})",
                        state, "Go(R, P2)"),
            "test.hatp:8:27: error: an order comparison (<, <=, >, >=) of values that depend on "
            "the state or the arguments cannot be exported: HDDL has no arithmetic");
  // An effect reading an atom an earlier effect wrote.
  std::string e = exportError(std::string(head) + R"(  action Go(Agent R, Place B) {
    effects { R.at = B; R.last = R.at; };
  }
})",
                              state, "Go(R, P2)");
  EXPECT_EQ(e.substr(0, e.find(": error")), "test.hatp:8:25");
  EXPECT_NE(e.find("reads 'at' after an earlier effect"), std::string::npos) << e;
  // A C++ (or bound) function as an evaluable predicate.
  auto m = compile(std::string(head) + R"(  action Go(Agent R, Place B) {
    preconditions { free(B); };
    effects { R.at = B; };
  }
})",
                   state, {"free=1"});
  try {
    exportHddl(*m, compileGoal(*m, "Go(R, P2)"));
    ADD_FAILURE() << "exported";
  } catch (const DiagnosticError& err) {
    EXPECT_EQ(err.diagnostics().at(0).format().substr(0, 18), "test.hatp:8:21: er")
        << err.diagnostics().at(0).format();
    EXPECT_NE(err.diagnostics().at(0).format().find("function 'free'"), std::string::npos)
        << err.diagnostics().at(0).format();
  }
  // size() other than emptiness (emptiness itself exports).
  const char* sized =
      R"(factdatabase { define entityAttributes Agent { dynamic set Agent friends; } }
HTN { action Meet(Agent R, Agent S) { preconditions { size(R.friends) == 2; }; effects { R.friends <<= S; }; } }
)";
  EXPECT_NE(exportError(sized, "R, S = new Agent;", "Meet(R, S)").find("test.hatp:2:"),
            std::string::npos);
  EXPECT_EQ(
      roundTrip(R"(factdatabase { define entityAttributes Agent { dynamic set Agent friends; } }
HTN { action Meet(Agent R, Agent S) { preconditions { size(R.friends) == 0; }; effects { R.friends <<= S; }; } }
)",
                "R, S = new Agent;", "Meet(R, S); Meet(S, R)"),
      2);
}

}  // namespace
}  // namespace hatp::test
