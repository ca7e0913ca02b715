// The HATP language as docs/language.md describes it: every construct is accepted and means
// what the page says. Meanings are checked on the compiled Model, on the initial State, by
// applying effects, or by planning tiny domains.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "hatp/eval.hpp"
#include "hatp/state.hpp"
#include "test_util.hpp"

namespace hatp {
namespace {

using test::allPlans;
using test::actionsText;
using test::compile;
using test::compileError;
using test::plan;

// ------------------------------------------------------------------ helpers

// The value of `entity.attr` in the model's initial state.
Value initialAtom(const Model& m, const std::string& entity, const std::string& attr) {
  EntityId e = m.findEntity(entity);
  EXPECT_NE(e, kNone) << entity;
  if (e == kNone) return kNull;
  AttrId a = m.findAttribute(m.entities[e].type, attr);
  EXPECT_NE(a, kNone) << entity << "." << attr;
  if (a == kNone) return kNull;
  State s(m);
  return s.atom(a, e);
}

// `entity.attr` as text ("R1", "\"ROBOT\"", "3", "true", "NULL") in a state.
std::string atomText(const Model& m, const State& s, const std::string& entity,
                     const std::string& attr) {
  EntityId e = m.findEntity(entity);
  AttrId a = m.findAttribute(m.entities[e].type, attr);
  return m.valueText(m.attributes[a].valueType, s.atom(a, e));
}

std::string atomText(const Model& m, const std::string& entity, const std::string& attr) {
  State s(m);
  return atomText(m, s, entity, attr);
}

// The elements of a set attribute as text, sorted by value ("{R1, R2}").
std::string setText(const Model& m, const State& s, const std::string& entity,
                    const std::string& attr) {
  EntityId e = m.findEntity(entity);
  AttrId a = m.findAttribute(m.entities[e].type, attr);
  std::string out = "{";
  for (Value v : s.set(a, e)) {
    if (out.size() > 1) out += ", ";
    out += m.valueText(m.attributes[a].valueType, v);
  }
  return out + "}";
}

std::string setText(const Model& m, const std::string& entity, const std::string& attr) {
  State s(m);
  return setText(m, s, entity, attr);
}

// A small world shared by the expression and effect tests.
const char* const kWorldTypes = R"(
factdatabase {
  define entityType Room, Item;
  define entityType Box : Item;
  define entityAttributes Room {
    static set Room adj;
    dynamic atom int count;
    dynamic atom string label;
  }
  define entityAttributes Item {
    dynamic atom int n;
    dynamic atom bool flag;
    dynamic atom Room in;
    dynamic set Item near;
    dynamic set int numbers;
  }
}
)";

const char* const kWorldState = R"(
R1, R2, R3 = new Room;
I1 = new Item;
B1 = new Box;
I2 = new Item;
R1.adj = {R2, R3};
R2.adj <<= R1;
R1.count = 1; R2.count = 5; R3.count = 3;
R1.label = "one";
I1.in = R1; I1.n = 4;
B1.in = R2;
I1.near <<= B1;
)";

// Compiles the world with one extra HTN item list and an optional extra state.
std::shared_ptr<const Model> world(const std::string& htn, const std::string& moreState = "") {
  return compile(std::string(kWorldTypes) + "HTN {\n" + htn + "\n}\n",
                 std::string(kWorldState) + moreState);
}

// Does the condition block body `cond` hold in the world's initial state? (It is the
// precondition of an action Check(), planned as the goal.)
bool holds(const std::string& cond, const std::string& functions = "") {
  auto m = world(functions + "\naction Check() { preconditions { " + cond + " }; effects {}; }");
  SearchResult r = plan(*m, "Check()");
  EXPECT_TRUE(r.status == PlanStatus::Optimal || r.status == PlanStatus::NoPlan)
      << cond << ": " << r.error;
  return r.plan.has_value();
}

// Applies the effects of action Do() (no parameters) to the world's initial state.
struct Applied {
  std::shared_ptr<const Model> model;
  State state;
  std::string atom(const std::string& e, const std::string& a) const {
    return atomText(*model, state, e, a);
  }
  std::string set(const std::string& e, const std::string& a) const {
    return setText(*model, state, e, a);
  }
};

Applied applyDo(const std::string& effects, const std::string& moreState = "") {
  auto m = world("action Do() { effects { " + effects + " }; }", moreState);
  Applied out{m, State(*m)};
  const ActionSchema& a = m->actions[m->findAction("Do")];
  std::vector<Value> frame(std::max<uint32_t>(a.frameSize, 1), kNull);
  Evaluator ev(*m, out.state);
  ev.applyEffects(a.effectsBegin, a.effectsEnd, frame.data());
  return out;
}

std::string firstPlan(const Model& m, const std::string& goal) {
  SearchOptions o;
  o.mode = SearchMode::First;
  return actionsText(m, plan(m, goal, o));
}

bool contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

// ------------------------------------------------------------------ file structure

TEST(Parser, BlocksInAnyOrderAndRepeated) {
  auto m = compile(R"(
timePart { }
HTN {
  action A(T x) { preconditions { x.v == 1; }; effects { x.v = 2; }; }
}
factdatabase { define entityType T; }
HTN {
  method M(T x) { { subtasks { A(x); }; } }
}
factdatabase {
  define entityAttributes T { dynamic atom int v; }
  X = new T;
  X.v = 1;
}
)");
  EXPECT_NE(m->findType("T"), kNone);
  EXPECT_NE(m->findAction("A"), kNone);
  EXPECT_NE(m->findCompound("M", 1), kNone);
  EXPECT_EQ(atomText(*m, "X", "v"), "1");
  EXPECT_EQ(actionsText(*m, plan(*m, "M(X)")), "A(X)");
}

TEST(Parser, TimePartAbsentEmptyOrWithSettings) {
  const std::string base = "factdatabase { define entityType T; } HTN { }";
  EXPECT_TRUE(compile(base)->settings.empty());
  EXPECT_TRUE(compile(base + " timePart { }")->settings.empty());
  EXPECT_TRUE(compile("timePart {} " + base + " timePart {};")->settings.empty());
  auto m =
      compile(base + R"( timePart { horizon = 100; mode = "fast"; strict = true; unit = s; })");
  std::vector<std::pair<std::string, std::string>> expected{
      {"horizon", "100"}, {"mode", "fast"}, {"strict", "true"}, {"unit", "s"}};
  EXPECT_EQ(m->settings, expected);
}

TEST(Parser, EmptyFileAndEmptyBlocksAreAValidDomain) {
  auto m = compile("");
  EXPECT_EQ(m->types.size(), 1u);  // Agent only
  EXPECT_EQ(m->types[0].name, "Agent");
  EXPECT_TRUE(compile("factdatabase {} HTN {}")->actions.empty());
}

TEST(Parser, LineAndBlockComments) {
  auto m = compile(R"(// a comment before anything
/* a block comment
   spanning lines, with } and { and "quotes" and // inside */
factdatabase { // after a brace
  define entityType /* in the middle */ T;
  define entityAttributes T { dynamic atom int v; /* } */ }
  X = new T; X.v = 7; // X.v = 8;
  /* X.v = 9; */
}
HTN {
  action A() { preconditions { 1 /* inline */ + 2 == 3; // trailing
  }; }
}
// a comment at the end without a newline)");
  EXPECT_EQ(atomText(*m, "X", "v"), "7");
  EXPECT_EQ(actionsText(*m, plan(*m, "A()")), "A()");
}

TEST(Parser, CommentsKeepLineNumbers) {
  try {
    compile("/* one\ntwo\nthree */ factdatabase {\n  // four\n  X = new Nope;\n}");
    FAIL() << "expected an error";
  } catch (const DiagnosticError& e) {
    ASSERT_FALSE(e.diagnostics().empty());
    const Diagnostic& d = e.diagnostics()[0];
    EXPECT_EQ(d.line, 5u);
    EXPECT_EQ(d.column, 3u);
    EXPECT_TRUE(contains(d.message, "Nope")) << d.message;
  }
}

TEST(Parser, TypographicQuotesAreStrings) {
  auto m = compile(R"(
factdatabase {
  define entityAttributes Agent { static atom string type; static atom string kind; }
  R1, R2, R3 = new Agent;
  R1.type = ``ROBOT'';
  R2.type = “ROBOT”;
  R3.type = "ROBOT";
  R1.kind = ``two words'';
}
HTN {
  action IsRobot(Agent A) { preconditions { A.type == ``ROBOT''; A.type == “ROBOT”; }; }
}
)");
  SymbolId robot = m->findSymbol("ROBOT");
  ASSERT_NE(robot, kNone);
  EXPECT_EQ(initialAtom(*m, "R1", "type"), Value(robot));
  EXPECT_EQ(initialAtom(*m, "R2", "type"), Value(robot));
  EXPECT_EQ(initialAtom(*m, "R3", "type"), Value(robot));
  EXPECT_EQ(atomText(*m, "R1", "kind"), "\"two words\"");
  EXPECT_EQ(actionsText(*m, plan(*m, "IsRobot(R2)")), "IsRobot(R2)");
}

// ------------------------------------------------------------------ types and attributes

TEST(Parser, EntityTypesAndSubtypes) {
  auto m = compile(R"(
factdatabase {
  define entityType Crane, Location, Pile;
  define entityType Robot : Agent;
  define entityType Big, Small : Pile;
  define entityType Huge : Big;
  define entityAttributes Pile { dynamic atom int height; }
  define entityAttributes Big { dynamic atom int width; }
  P = new Pile; B = new Big; H = new Huge; S = new Small; R = new Robot; A = new Agent;
  H.height = 3; H.width = 4;
}
)");
  for (const char* t : {"Crane", "Location", "Pile", "Robot", "Big", "Small", "Huge"})
    EXPECT_NE(m->findType(t), kNone) << t;
  TypeId pile = m->findType("Pile"), big = m->findType("Big"), huge = m->findType("Huge");
  EXPECT_EQ(m->types[m->findType("Crane")].parent, kNone);
  EXPECT_EQ(m->types[m->findType("Robot")].parent, m->agentType);
  EXPECT_EQ(m->types[big].parent, pile);
  EXPECT_EQ(m->types[m->findType("Small")].parent, pile);
  EXPECT_EQ(m->types[huge].parent, big);
  EXPECT_TRUE(m->types[m->findType("Robot")].isAgent);
  EXPECT_FALSE(m->types[pile].isAgent);
  EXPECT_TRUE(m->isAgent(m->findEntity("R")));
  // Attributes of a type exist on all its subtypes (the same attribute).
  AttrId height = m->findAttribute(pile, "height");
  ASSERT_NE(height, kNone);
  EXPECT_EQ(m->findAttribute(huge, "height"), height);
  EXPECT_EQ(m->findAttribute(pile, "width"), kNone);
  EXPECT_EQ(atomText(*m, "H", "height"), "3");
  EXPECT_EQ(atomText(*m, "H", "width"), "4");
  // Members include subtypes, in declaration order.
  std::vector<std::string> members;
  for (EntityId e : m->types[pile].members) members.push_back(m->entities[e].name);
  EXPECT_EQ(members, (std::vector<std::string>{"P", "B", "H", "S"}));
  EXPECT_TRUE(m->isInstance(m->findEntity("H"), pile));
  EXPECT_FALSE(m->isInstance(m->findEntity("S"), big));
  std::vector<std::string> agents;
  for (EntityId e : m->types[m->agentType].members) agents.push_back(m->entities[e].name);
  EXPECT_EQ(agents, (std::vector<std::string>{"R", "A"}));
}

TEST(Parser, SubtypeAgentIsActor) {
  auto m = compile(R"(
factdatabase { define entityType Robot : Agent; define entityType Thing;
  R = new Robot; H = new Agent; T = new Thing; }
HTN { action Give(Robot R, Thing T, Agent H) { } }
)");
  const ActionSchema& a = m->actions[m->findAction("Give")];
  EXPECT_EQ(a.agentParams, (std::vector<uint32_t>{0, 2}));
}

TEST(Parser, AttributeDeclarations) {
  auto m = compile(R"(
factdatabase {
  define entityType Thing;
  define entityAttributes Thing {
    static atom int si;   dynamic atom int di;
    static atom bool sb;  dynamic atom bool db;
    static atom string ss; dynamic atom string ds;
    static atom Thing se; dynamic atom Thing de;
    static set int zi;    dynamic set bool zb;
    static set string zs; dynamic set Thing ze;
  }
  X = new Thing;
}
)");
  TypeId thing = m->findType("Thing");
  struct Want {
    const char* name;
    bool isStatic, isSet;
    BaseKind kind;
  };
  const Want wants[] = {
      {"si", true, false, BaseKind::Int},    {"di", false, false, BaseKind::Int},
      {"sb", true, false, BaseKind::Bool},   {"db", false, false, BaseKind::Bool},
      {"ss", true, false, BaseKind::String}, {"ds", false, false, BaseKind::String},
      {"se", true, false, BaseKind::Entity}, {"de", false, false, BaseKind::Entity},
      {"zi", true, true, BaseKind::Int},     {"zb", false, true, BaseKind::Bool},
      {"zs", true, true, BaseKind::String},  {"ze", false, true, BaseKind::Entity},
  };
  for (const Want& w : wants) {
    AttrId a = m->findAttribute(thing, w.name);
    ASSERT_NE(a, kNone) << w.name;
    const AttributeInfo& info = m->attributes[a];
    EXPECT_EQ(info.isStatic, w.isStatic) << w.name;
    EXPECT_EQ(info.isSet, w.isSet) << w.name;
    EXPECT_EQ(info.valueType.kind, w.kind) << w.name;
    if (w.kind == BaseKind::Entity) {
      EXPECT_EQ(info.valueType.entityType, thing) << w.name;
    }
  }
  // Defaults: 0 for int, false for bool, NULL otherwise, sets empty.
  EXPECT_EQ(atomText(*m, "X", "si"), "0");
  EXPECT_EQ(atomText(*m, "X", "db"), "false");
  EXPECT_EQ(atomText(*m, "X", "ss"), "NULL");
  EXPECT_EQ(atomText(*m, "X", "de"), "NULL");
  EXPECT_EQ(setText(*m, "X", "zi"), "{}");
  EXPECT_EQ(setText(*m, "X", "ze"), "{}");
}

TEST(Parser, EntityCreation) {
  auto m =
      compile("factdatabase { define entityType T; X, Y = new T; Z = new T; A1 = new Agent; }");
  ASSERT_EQ(m->entities.size(), 4u);
  EXPECT_EQ(m->entities[0].name, "X");
  EXPECT_EQ(m->entities[1].name, "Y");
  EXPECT_EQ(m->entities[2].name, "Z");
  EXPECT_EQ(m->entities[0].type, m->findType("T"));
  EXPECT_EQ(m->entities[1].type, m->findType("T"));
  EXPECT_EQ(m->entities[3].type, m->agentType);
}

TEST(Parser, InitialAssignments) {
  auto m = compile(R"(
factdatabase {
  define entityType T;
  define entityAttributes T {
    dynamic atom int i; dynamic atom int neg; dynamic atom bool b; dynamic atom bool f;
    dynamic atom string s; dynamic atom T e; dynamic atom T none;
    dynamic set T many; dynamic set T one; dynamic set T lit; dynamic set T emptied;
    dynamic set int nums; dynamic set string words;
  }
  X, Y, Z = new T;
  X.i = 42; X.neg = -3; X.b = true; X.f = false; X.s = "hello"; X.e = Y; X.none = NULL;
  X.many <<= Z; X.many <<= Y; X.many <<= Z;
  X.one = Y;
  X.lit = {Y, Z};
  X.emptied = {Y}; X.emptied = {};
  X.nums = {3, -1, 2};
  X.words <<= "a"; X.words <<= ``b'';
  Y.i = 1; Y.i = 2;
  Y.e = X; Y.e = NULL;
}
)");
  EXPECT_EQ(atomText(*m, "X", "i"), "42");
  EXPECT_EQ(atomText(*m, "X", "neg"), "-3");
  EXPECT_EQ(initialAtom(*m, "X", "neg"), -3);
  EXPECT_EQ(atomText(*m, "X", "b"), "true");
  EXPECT_EQ(atomText(*m, "X", "f"), "false");
  EXPECT_EQ(atomText(*m, "X", "s"), "\"hello\"");
  EXPECT_EQ(atomText(*m, "X", "e"), "Y");
  EXPECT_EQ(atomText(*m, "X", "none"), "NULL");
  EXPECT_EQ(setText(*m, "X", "many"), "{Y, Z}");  // duplicates kept once
  EXPECT_EQ(setText(*m, "X", "one"), "{Y}");
  EXPECT_EQ(setText(*m, "X", "lit"), "{Y, Z}");
  EXPECT_EQ(setText(*m, "X", "emptied"), "{}");
  EXPECT_EQ(setText(*m, "X", "nums"), "{-1, 2, 3}");
  EXPECT_EQ(setText(*m, "X", "words"), "{\"a\", \"b\"}");
  EXPECT_EQ(atomText(*m, "Y", "i"), "2");  // the later assignment wins
  EXPECT_EQ(atomText(*m, "Y", "e"), "NULL");
}

TEST(Parser, StateFilesSeparately) {
  const std::string domain = R"(
factdatabase {
  define entityType Room;
  define entityAttributes Room { dynamic atom int v; dynamic set Room adj; }
}
HTN { action Go(Room R) { preconditions { R.v == costOf(R); }; cost { costOf(R) }; } }
)";
  ModelInput in;
  in.domainName = "d.hatp";
  in.domainText = domain;
  in.states.push_back({"s1.hatp", "R1, R2 = new Room; R1.v = 1; R1.adj <<= R2;"});
  // A second state file sees the first one's entities; its values override, sets add up.
  // It may also wrap its content in factdatabase { } and define functions.
  in.states.push_back({"s2.hatp",
                       "factdatabase { R3 = new Room; R1.v = 5; R1.adj <<= R3; }\n"
                       "function costOf(Room R) = R.v;"});
  auto m = compileModel(in, FunctionRegistry());
  EXPECT_EQ(m->entities.size(), 3u);
  EXPECT_EQ(atomText(*m, "R1", "v"), "5");
  EXPECT_EQ(setText(*m, "R1", "adj"), "{R2, R3}");
  SearchResult r = plan(*m, "Go(R1)");
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(r.plan->cost, 5);
  ASSERT_EQ(m->sources.names.size(), 3u);
  EXPECT_EQ(m->sources.names[2], "s2.hatp");
}

TEST(Parser, ErrorsInStateFilesNameTheStateFile) {
  ModelInput in;
  in.domainName = "d.hatp";
  in.domainText = "factdatabase { define entityType Room; }";
  in.states.push_back({"s1.hatp", "R1 = new Room;"});
  in.states.push_back({"s2.hatp", "\nR2 = new Rom;"});
  try {
    compileModel(in, FunctionRegistry());
    FAIL();
  } catch (const DiagnosticError& e) {
    const Diagnostic& d = e.diagnostics().at(0);
    EXPECT_EQ(d.file, "s2.hatp");
    EXPECT_EQ(d.line, 2u);
    EXPECT_TRUE(contains(d.message, "Rom")) << d.message;
  }
}

// ------------------------------------------------------------------ actions

TEST(Parser, ActionPartsAndDefaults) {
  auto m = world(R"(
    action Move(Item I, Room From, Room To) {
      preconditions { I.in == From; To >> From.adj; };
      effects { I.in = To; };
      cost { To.count * 2 };
      duration { 7; };
    }
    action Plain(Item I) { }
    action OnlyEffects(Item I) { effects { I.n = 9; }; }
  )");
  SearchResult r = plan(*m, "Move(I1, R1, R3); Plain(I1); OnlyEffects(I2)");
  ASSERT_TRUE(r.plan) << r.error;
  ASSERT_EQ(r.plan->actions.size(), 3u);
  EXPECT_EQ(r.plan->actions[0].cost, 6);
  EXPECT_EQ(r.plan->actions[0].duration, 7);
  EXPECT_EQ(r.plan->actions[1].cost, 1);  // default cost
  EXPECT_EQ(r.plan->actions[1].duration, 1);
  EXPECT_EQ(r.plan->cost, 8);
  // The precondition is checked: I1 is not in R2.
  EXPECT_FALSE(plan(*m, "Move(I1, R2, R1)").plan);
  // R2 is not adjacent to R3.
  EXPECT_FALSE(plan(*m, "Move(I1, R1, R3); Move(I1, R3, R2)").plan);
  // The effect is visible to the next action.
  EXPECT_TRUE(plan(*m, "Move(I1, R1, R2); Move(I1, R2, R1)").plan);
}

TEST(Parser, CostExpressionCallingAFunction) {
  auto m = world(R"(
    function costToMove(Room A, Room B) = A.count + 10 * B.count;
    action Move(Room A, Room B) { cost { costToMove(A, B) }; }
  )");
  SearchResult r = plan(*m, "Move(R1, R2)");
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(r.plan->cost, 51);
}

// ------------------------------------------------------------------ methods

const char* const kMethodDomain = R"(
  action Visit(Room R) { preconditions { R.count >= 3; }; cost { R.count }; }
  action Touch(Room R) { effects { R.count = R.count + 1; }; }
  action Mark(Room R) { effects { R.label = "done"; }; }
  action Log(Room R) { }
)";

TEST(Parser, MethodGoalAndEmptyMeanAlreadyAchieved) {
  auto m = world(std::string(kMethodDomain) + R"(
    method WithGoal(Room R) { goal { R.label == "one"; }; { subtasks { Mark(R); }; } }
    method WithEmpty(Room R) { empty { R.label == "one"; }; { subtasks { Mark(R); }; } }
    method GoalOnly(Room R) { goal { R.count > 0; }; }
  )");
  for (const char* method : {"WithGoal", "WithEmpty"}) {
    SearchResult done = plan(*m, std::string(method) + "(R1)");
    ASSERT_TRUE(done.plan) << method;
    EXPECT_TRUE(done.plan->actions.empty()) << method;
    ASSERT_EQ(done.plan->roots.size(), 1u);
    EXPECT_EQ(done.plan->tree[done.plan->roots[0]].decomposition, -1);
    EXPECT_EQ(actionsText(*m, plan(*m, std::string(method) + "(R2)")), "Mark(R2)") << method;
  }
  EXPECT_NE(m->methods[m->compoundTasks[m->findCompound("GoalOnly", 1)].methods[0]].goal, kNone);
  EXPECT_TRUE(plan(*m, "GoalOnly(R1)").plan);
}

TEST(Parser, SeveralDecompositionsInFileOrder) {
  auto m = world(std::string(kMethodDomain) + R"(
    method Do(Room R) {
      { preconditions { R.count > 4; }; subtasks { Visit(R); }; }
      { preconditions { }; subtasks { 1: Touch(R); 2: Touch(R) > 1; }; }
      { subtasks { Mark(R); }; }
    }
  )");
  const MethodSchema& ms = m->methods[m->compoundTasks[m->findCompound("Do", 1)].methods[0]];
  EXPECT_EQ(ms.decompositions.size(), 3u);
  // Mode first takes the first decomposition whose preconditions hold.
  EXPECT_EQ(firstPlan(*m, "Do(R2)"), "Visit(R2)");
  EXPECT_EQ(firstPlan(*m, "Do(R1)"), "Touch(R1) Touch(R1)");
  // Every applicable decomposition is a choice: all plans, in file order.
  EXPECT_EQ(allPlans(*m, "Do(R2)"),
            (std::vector<std::string>{"Visit(R2)", "Touch(R2) Touch(R2)", "Mark(R2)"}));
  // The optimal one is the cheapest (Mark costs 1).
  EXPECT_EQ(actionsText(*m, plan(*m, "Do(R2)")), "Mark(R2)");
}

TEST(Parser, MethodsWithOneNameAddDecompositions) {
  auto m = world(std::string(kMethodDomain) + R"(
    method Do(Room R) { { subtasks { Touch(R); }; } }
    method Other(Room R) { { subtasks { Log(R); }; } }
    method Do(Room R) { { subtasks { Mark(R); }; } }
  )");
  uint32_t ct = m->findCompound("Do", 1);
  ASSERT_NE(ct, kNone);
  EXPECT_EQ(m->compoundTasks[ct].methods.size(), 2u);
  EXPECT_EQ(allPlans(*m, "Do(R1)"), (std::vector<std::string>{"Touch(R1)", "Mark(R1)"}));
}

TEST(Parser, FailingDecompositionFallsBackToTheNext) {
  auto m = world(std::string(kMethodDomain) + R"(
    method Do(Room R) {
      { subtasks { Visit(R); }; }
      { subtasks { Touch(R); Touch(R); Visit(R); }; }
    }
  )");
  // R1.count is 1: Visit fails; the second decomposition raises it to 3 first.
  EXPECT_EQ(actionsText(*m, plan(*m, "Do(R1)")), "Touch(R1) Touch(R1) Visit(R1)");
}

TEST(Parser, SelectEnumeratesInDeclarationOrderWithBacktracking) {
  auto m = world(std::string(kMethodDomain) + R"(
    method Any() { { subtasks { X = SELECT(Room, {}); Log(X); }; } }
    method Good() { { subtasks { X = SELECT(Room, {X.count > 2;}); Log(X); }; } }
    method Late() { { subtasks { X = SELECT(Room, {}); Visit(X); }; } }
    method Items() { { subtasks { X = SELECT(Item, {X.in != NULL;}); Y = SELECT(Room, {Y == X.in;});
                                   Log(Y); }; } }
  )");
  EXPECT_EQ(allPlans(*m, "Any()"), (std::vector<std::string>{"Log(R1)", "Log(R2)", "Log(R3)"}));
  EXPECT_EQ(allPlans(*m, "Good()"), (std::vector<std::string>{"Log(R2)", "Log(R3)"}));
  // R1 fails Visit later: the search backtracks into the SELECT.
  EXPECT_EQ(firstPlan(*m, "Late()"), "Visit(R2)");
  // Subtypes are included (B1 is a Box, in R2); a binding may use those bound before it.
  EXPECT_EQ(allPlans(*m, "Items()"), (std::vector<std::string>{"Log(R1)", "Log(R2)"}));
}

TEST(Parser, SelectOnceNeverRevisits) {
  auto m = world(std::string(kMethodDomain) + R"(
    method Once() { { subtasks { X = SELECTONCE(Room, {}); Visit(X); }; } }
    method OnceFiltered() { { subtasks { X = SELECTONCE(Room, {X.count != 1;}); Visit(X); }; } }
  )");
  EXPECT_EQ(m->methods[0].decompositions[0].bindings[0].kind, BindKind::SelectOnce);
  // R1 is the only candidate tried, and Visit(R1) fails.
  EXPECT_FALSE(plan(*m, "Once()").plan);
  EXPECT_EQ(allPlans(*m, "OnceFiltered()"), (std::vector<std::string>{"Visit(R2)"}));
}

TEST(Parser, SelectOrderedLessIsDescendingGreaterIsAscending) {
  auto m = world(std::string(kMethodDomain) + R"(
    function key(Room R) = R.count;
    method Down() { { subtasks { X = SELECTORDERED(Room, {}, key(X), <); Log(X); }; } }
    method Up() { { subtasks { X = SELECTORDERED(Room, {}, X.count, >); Log(X); }; } }
    method Ties() { { subtasks { X = SELECTORDERED(Room, {X.count != 3;}, X.count % 2, >);
                                  Log(X); }; } }
  )");
  // counts: R1 = 1, R2 = 5, R3 = 3.
  EXPECT_EQ(allPlans(*m, "Down()"), (std::vector<std::string>{"Log(R2)", "Log(R3)", "Log(R1)"}));
  EXPECT_EQ(allPlans(*m, "Up()"), (std::vector<std::string>{"Log(R1)", "Log(R3)", "Log(R2)"}));
  EXPECT_EQ(firstPlan(*m, "Down()"), "Log(R2)");
  EXPECT_EQ(firstPlan(*m, "Up()"), "Log(R1)");
  // Equal keys (1 % 2 == 5 % 2) keep declaration order.
  EXPECT_EQ(allPlans(*m, "Ties()"), (std::vector<std::string>{"Log(R1)", "Log(R2)"}));
}

TEST(Parser, LabelledTasksAndOrdering) {
  auto m = world(std::string(kMethodDomain) + R"(
    method Total(Room A, Room B) { { subtasks { 1: Log(A); 2: Mark(B) > 1; 3: Touch(A) > 2; }; } }
    method Join(Room A, Room B) { { subtasks { 1: Log(A); 2: Mark(B); 3: Touch(A) > 1, > 2; }; } }
    method Reverse(Room A, Room B) { { subtasks { 1: Log(A) > 2; 2: Mark(B); }; } }
    method Named(Room A) { { subtasks { first: Log(A); then: Mark(A) > first; }; } }
  )");
  EXPECT_EQ(allPlans(*m, "Total(R1, R2)"),
            (std::vector<std::string>{"Log(R1) Mark(R2) Touch(R1)"}));
  // Labels 1 and 2 are unordered: both linearisations, each once; 3 comes after both.
  auto join = allPlans(*m, "Join(R1, R2)");
  std::sort(join.begin(), join.end());
  EXPECT_EQ(join,
            (std::vector<std::string>{"Log(R1) Mark(R2) Touch(R1)", "Mark(R2) Log(R1) Touch(R1)"}));
  EXPECT_EQ(allPlans(*m, "Reverse(R1, R2)"), (std::vector<std::string>{"Mark(R2) Log(R1)"}));
  EXPECT_EQ(allPlans(*m, "Named(R3)"), (std::vector<std::string>{"Log(R3) Mark(R3)"}));
  const DecompositionSchema& d =
      m->methods[m->compoundTasks[m->findCompound("Join", 2)].methods[0]].decompositions[0];
  EXPECT_FALSE(d.totallyOrdered);
  EXPECT_EQ(d.tasks[2].predecessors, 3u);
}

TEST(Parser, UnlabelledTasks) {
  auto m = world(std::string(kMethodDomain) + R"(
    method Two(Room A) { { subtasks { Log(A); Mark(A); }; } }
  )");
  const DecompositionSchema& d =
      m->methods[m->compoundTasks[m->findCompound("Two", 1)].methods[0]].decompositions[0];
  ASSERT_EQ(d.tasks.size(), 2u);
  EXPECT_EQ(d.tasks[0].predecessors, 0u);
  EXPECT_EQ(d.tasks[1].predecessors, 0u);
  // No order between them: both linearisations are plans.
  auto plans = allPlans(*m, "Two(R1)");
  std::sort(plans.begin(), plans.end());
  EXPECT_EQ(plans, (std::vector<std::string>{"Log(R1) Mark(R1)", "Mark(R1) Log(R1)"}));
  // Unlabelled and labelled tasks mix.
  auto m2 = world(std::string(kMethodDomain) + R"(
    method Mixed(Room A) { { subtasks { 1: Log(A); Touch(A); 3: Mark(A) > 1; }; } }
  )");
  EXPECT_EQ(allPlans(*m2, "Mixed(R1)").size(), 3u);
}

// docs/language.md: an unlabelled task has no label, so `> 1` cannot name it.
TEST(Parser, UnlabelledTaskCannotBeReferenced) {
  std::string err;
  try {
    world(std::string(kMethodDomain) + R"(
    method M(Room A) { { subtasks { Log(A); 2: Mark(A) > 1; }; } }
  )");
  } catch (const DiagnosticError& e) {
    err = e.what();
  }
  EXPECT_NE(err.find("no task is labelled '1'"), std::string::npos) << err;
}

TEST(Parser, TaskArgumentsArePathsEvaluatedWhenTheTaskStarts) {
  auto m = world(R"(
    action MoveTo(Item I, Room R) { effects { I.in = R; }; }
    action Report(Room R) { }
    method Go(Item I) { { subtasks { 1: Report(I.in); 2: MoveTo(I, R3) > 1; 3: Report(I.in) > 2; }; } }
  )");
  EXPECT_EQ(actionsText(*m, plan(*m, "Go(I1)")), "Report(R1) MoveTo(I1, R3) Report(R3)");
  EXPECT_EQ(actionsText(*m, plan(*m, "Go(B1)")), "Report(R2) MoveTo(B1, R3) Report(R3)");
}

// ------------------------------------------------------------------ conditions

TEST(ParserConditions, Comparisons) {
  EXPECT_TRUE(holds("1 == 1;"));
  EXPECT_FALSE(holds("1 == 2;"));
  EXPECT_TRUE(holds("1 != 2;"));
  EXPECT_FALSE(holds("2 != 2;"));
  EXPECT_TRUE(holds("1 < 2;"));
  EXPECT_FALSE(holds("2 < 2;"));
  EXPECT_TRUE(holds("2 <= 2;"));
  EXPECT_FALSE(holds("3 <= 2;"));
  EXPECT_TRUE(holds("3 > 2;"));
  EXPECT_FALSE(holds("2 > 2;"));
  EXPECT_TRUE(holds("2 >= 2;"));
  EXPECT_FALSE(holds("1 >= 2;"));
  EXPECT_TRUE(holds("-3 < -2;"));
  EXPECT_TRUE(holds("R2.count > R3.count; R3.count > R1.count;"));
  EXPECT_TRUE(holds("R1.label == \"one\"; R1.label != \"two\"; R2.label == NULL;"));
  EXPECT_TRUE(holds("I1.in == R1; I1.in != R2; I2.in == NULL; B1.in == R2;"));
  EXPECT_TRUE(holds("I1.flag == false; I1.flag != true;"));
}

TEST(ParserConditions, ConjunctionOfABlock) {
  EXPECT_TRUE(holds("1 == 1; 2 == 2;"));
  EXPECT_FALSE(holds("1 == 1; 2 == 3;"));
  EXPECT_TRUE(holds(""));  // empty: true
}

TEST(ParserConditions, Membership) {
  EXPECT_TRUE(holds("R2 >> R1.adj;"));
  EXPECT_TRUE(holds("R3 >> R1.adj;"));
  EXPECT_FALSE(holds("R1 >> R1.adj;"));
  EXPECT_TRUE(holds("R1 !>> R1.adj;"));
  EXPECT_FALSE(holds("R2 !>> R1.adj;"));
  EXPECT_TRUE(holds("B1 >> I1.near; I2 !>> I1.near;"));
  EXPECT_TRUE(holds("I1.in >> R2.adj;"));   // a path on the left
  EXPECT_FALSE(holds("I2.in >> R2.adj;"));  // NULL is never a member
}

TEST(ParserConditions, ExistAndForall) {
  EXPECT_TRUE(holds("EXIST(Room X, {X >> R1.adj;}, {X.count == 5;});"));
  EXPECT_FALSE(holds("EXIST(Room X, {X >> R1.adj;}, {X.count == 1;});"));
  EXPECT_TRUE(holds("EXIST(Item X, {X.in == R2;}, {});"));  // B1, a Box
  EXPECT_FALSE(holds("EXIST(Box X, {X.in == R1;}, {});"));
  EXPECT_TRUE(holds("FORALL(Room X, {X >> R1.adj;}, {X.count > 2;});"));
  EXPECT_FALSE(holds("FORALL(Room X, {}, {X.count > 2;});"));
  EXPECT_TRUE(holds("FORALL(Room X, {X.count > 100;}, {false;});"));  // vacuous
  // Nested quantifiers see the outer variable.
  EXPECT_TRUE(
      holds("FORALL(Room X, {X >> R2.adj;}, {EXIST(Room Y, {Y >> X.adj;}, {Y == R2;});});"));
  EXPECT_FALSE(
      holds("FORALL(Room X, {X >> R1.adj;}, {EXIST(Room Y, {Y >> X.adj;}, {Y == R1;});});"));
  EXPECT_FALSE(holds("FORALL(Room X, {}, {EXIST(Room Y, {Y >> X.adj;}, {});});"));  // R3.adj empty
}

TEST(ParserConditions, OrAndNot) {
  EXPECT_TRUE(holds("OR{ {1 == 2;} {2 == 2;} };"));
  EXPECT_FALSE(holds("OR{ {1 == 2;} {2 == 3;} };"));
  EXPECT_FALSE(holds("OR{ {true; false;} {false; true;} };"));  // each block is a conjunction
  EXPECT_TRUE(holds("OR{ {true; false;} {true; true;} };"));
  EXPECT_TRUE(holds("OR{ {true;} };"));
  EXPECT_TRUE(holds("false || true;"));
  EXPECT_FALSE(holds("false || false;"));
  EXPECT_TRUE(holds("true && true;"));
  EXPECT_FALSE(holds("true && false;"));
  EXPECT_TRUE(holds("true || false && false;"));  // && binds tighter than ||
  EXPECT_FALSE(holds("(true || false) && false;"));
  EXPECT_TRUE(holds("1 == 2 || 2 == 2;"));  // comparisons bind tighter than || and &&
  EXPECT_TRUE(holds("NOT{ false; };"));
  EXPECT_FALSE(holds("NOT{ true; };"));
  EXPECT_TRUE(holds("NOT{ true; false; };"));  // NOT of a conjunction
  EXPECT_FALSE(holds("NOT{ true; true; };"));
  EXPECT_TRUE(holds("!false;"));
  EXPECT_FALSE(holds("!true;"));
  EXPECT_TRUE(holds("!(1 == 2);"));
  EXPECT_TRUE(holds("!!true;"));
  EXPECT_TRUE(holds("NOT{ R1 >> R1.adj; };"));
}

TEST(ParserConditions, SizeAndArithmetic) {
  EXPECT_TRUE(holds("size(R1.adj) == 2;"));
  EXPECT_TRUE(holds("size(R3.adj) == 0;"));
  EXPECT_TRUE(holds("size(I1.near) + size(R1.adj) == 3;"));
  EXPECT_TRUE(holds("1 + 2 * 3 == 7;"));
  EXPECT_FALSE(holds("1 + 2 * 3 == 9;"));
  EXPECT_TRUE(holds("(1 + 2) * 3 == 9;"));
  EXPECT_TRUE(holds("10 - 4 - 3 == 3;"));  // left associative
  EXPECT_TRUE(holds("7 / 2 == 3;"));
  EXPECT_TRUE(holds("-7 / 2 == -3;"));
  EXPECT_TRUE(holds("7 % 3 == 1;"));
  EXPECT_TRUE(holds("2 * 3 % 4 == 2;"));
  EXPECT_TRUE(holds("2 * -3 == -6;"));
  EXPECT_TRUE(holds("-(2 + 3) == -5;"));
  EXPECT_TRUE(holds("- R2.count == -5;"));
  EXPECT_TRUE(holds("R2.count - R3.count * R1.count == 2;"));
  EXPECT_TRUE(holds("((((1)))) == 1;"));
}

TEST(ParserConditions, CallsAndBuiltins) {
  EXPECT_TRUE(holds("abs(-4) == 4; abs(4) == 4;"));
  EXPECT_FALSE(holds("abs(-4) == -4;"));
  EXPECT_TRUE(holds("min(3, -2) == -2; min(-2, 3) == -2;"));
  EXPECT_TRUE(holds("max(3, 7) == 7; max(7, 3) == 7;"));
  EXPECT_TRUE(holds("abs(R1.count - R2.count) == 4;"));
  EXPECT_TRUE(holds("max(min(1, 2), abs(-5)) == 5;"));
  // An evaluable predicate written in the language.
  const std::string fns = "function big(Room R) = R.count > 2;\n";
  EXPECT_TRUE(holds("big(R2);", fns));
  EXPECT_FALSE(holds("big(R1);", fns));
  EXPECT_TRUE(holds("!big(R1); NOT{ big(R1); };", fns));
  EXPECT_TRUE(holds("EXIST(Room X, {big(X);}, {X >> R1.adj;});", fns));
}

TEST(ParserConditions, ASetIsNotAValue) {
  EXPECT_TRUE(contains(
      compileError(
          std::string(kWorldTypes) + "HTN { action A() { preconditions { I1.near == NULL; }; } }",
          kWorldState),
      "'near' is a set"));
}

TEST(ParserConditions, OrderingNeedsNumbers) {
  EXPECT_TRUE(contains(
      compileError(
          std::string(kWorldTypes) + "HTN { action A() { preconditions { R1.label < \"b\"; }; } }",
          kWorldState),
      "compares numbers"));
}

// ------------------------------------------------------------------ effects

TEST(ParserEffects, AssignAddRemove) {
  Applied a = applyDo(R"(
    I2.n = 12; I2.in = R3; I2.flag = true; R2.label = "two"; I1.in = NULL;
    I2.near <<= I1; I2.near <<= B1; I1.near =>> B1; I1.near =>> I2;
    I2.numbers <<= 5; I2.numbers <<= -1;
  )");
  EXPECT_EQ(a.atom("I2", "n"), "12");
  EXPECT_EQ(a.atom("I2", "in"), "R3");
  EXPECT_EQ(a.atom("I2", "flag"), "true");
  EXPECT_EQ(a.atom("R2", "label"), "\"two\"");
  EXPECT_EQ(a.atom("I1", "in"), "NULL");
  EXPECT_EQ(a.set("I2", "near"), "{I1, B1}");
  EXPECT_EQ(a.set("I1", "near"), "{}");
  EXPECT_EQ(a.set("I2", "numbers"), "{-1, 5}");
}

TEST(ParserEffects, RunInOrderEachSeeingThePrevious) {
  Applied a = applyDo("I1.n = I1.n + 1; I1.n = I1.n * 10; R1.count = I1.n - 1;");
  EXPECT_EQ(a.atom("I1", "n"), "50");
  EXPECT_EQ(a.atom("R1", "count"), "49");
  Applied b = applyDo("I2.in = R2; I2.near <<= B1; I2.n = size(I2.near) + I2.in.count;");
  EXPECT_EQ(b.atom("I2", "n"), "6");
}

TEST(ParserEffects, IfElse) {
  Applied a = applyDo(R"(
    IF{ I1.n > 3; }{ I1.flag = true; } ELSE { I1.n = 100; }
    IF{ I1.n > 30; }{ I2.flag = true; } ELSE { I2.n = 100; I2.in = R1; }
    IF{ R1.count == 1; R2.count == 0; }{ R3.count = 0; }
    IF{ OR{ {false;} {R1 !>> R1.adj;} }; }{ IF{ true; }{ R1.label = "nested"; } }
  )");
  EXPECT_EQ(a.atom("I1", "flag"), "true");
  EXPECT_EQ(a.atom("I1", "n"), "4");
  EXPECT_EQ(a.atom("I2", "flag"), "false");
  EXPECT_EQ(a.atom("I2", "n"), "100");
  EXPECT_EQ(a.atom("I2", "in"), "R1");
  EXPECT_EQ(a.atom("R3", "count"), "3");  // the condition is a conjunction
  EXPECT_EQ(a.atom("R1", "label"), "\"nested\"");
}

TEST(ParserEffects, ForallAppliesToEveryMatch) {
  Applied a =
      applyDo("FORALL(Room X, {X >> R1.adj;}, {X.count = X.count * 10; X.label = \"adj\";});");
  EXPECT_EQ(a.atom("R1", "count"), "1");
  EXPECT_EQ(a.atom("R2", "count"), "50");
  EXPECT_EQ(a.atom("R3", "count"), "30");
  EXPECT_EQ(a.atom("R3", "label"), "\"adj\"");
  // Subtypes are included; sets can be emptied element by element (listing 4).
  Applied b = applyDo(
      "FORALL(Item X, {}, {X.flag = true;}); I1.near <<= I2;"
      "FORALL(Item X, {X >> I1.near;}, {I1.near =>> X;});");
  EXPECT_EQ(b.atom("B1", "flag"), "true");
  EXPECT_EQ(b.atom("I2", "flag"), "true");
  EXPECT_EQ(b.set("I1", "near"), "{}");
}

TEST(ParserEffects, ForallBindsBeforeApplying) {
  // The filter holds for every item in the initial state; applying the body first for I1
  // would make it false for the others. All three items are bound before any change.
  Applied a = applyDo("FORALL(Item X, {R1.count == 1;}, {R1.count = R1.count + 1;});");
  EXPECT_EQ(a.atom("R1", "count"), "4");
  Applied b =
      applyDo("FORALL(Room X, {}, {FORALL(Room Y, {Y >> X.adj;}, {Y.count = Y.count + 100;});});");
  // R1 is adjacent to R2 only; R2 and R3 to R1.
  EXPECT_EQ(b.atom("R1", "count"), "101");
  EXPECT_EQ(b.atom("R2", "count"), "105");
  EXPECT_EQ(b.atom("R3", "count"), "103");
}

TEST(ParserEffects, ActionEffectsInAPlan) {
  auto m = world(R"(
    action Fill(Room R) { preconditions { R.count < 10; };
                          effects { R.count = R.count + 4; IF{R.count >= 10;}{R.label = "full";} }; }
    action Full(Room R) { preconditions { R.label == "full"; }; }
    method FillUp(Room R) { goal { R.label == "full"; }; { subtasks { 1: Fill(R); 2: FillUp(R) > 1; }; } }
  )");
  EXPECT_EQ(actionsText(*m, plan(*m, "FillUp(R1); Full(R1)")),
            "Fill(R1) Fill(R1) Fill(R1) Full(R1)");
}

// ------------------------------------------------------------------ functions

TEST(ParserFunctions, DefinitionsInDomainAndState) {
  auto m = world(R"(
    function twice(int x) = 2 * x;
    function costOf(Room R) = twice(R.count) + size(R.adj);
    action Go(Room R) { cost { costOf(R) }; duration { later(R) }; }
  )",
                 "function later(Room R) = R.count + 100;");
  SearchResult r = plan(*m, "Go(R1)");
  ASSERT_TRUE(r.plan) << r.error;
  EXPECT_EQ(r.plan->cost, 4);  // 2 * 1 + 2
  EXPECT_EQ(r.plan->actions[0].duration, 101);
}

TEST(ParserFunctions, CommandLineBindings) {
  const std::string domain = std::string(kWorldTypes) + R"(
    HTN {
      action Go(Room R) { cost { costToGo(R) }; }
      action Hop(Room A, Room B) { cost { hop(A, B) }; }
      function hop(Room A, Room B) = 1;
    }
  )";
  auto m = compile(domain, kWorldState, {"costToGo=3", "hop(Room A, Room B)=A.count + B.count"});
  SearchResult r = plan(*m, "Go(R1); Go(R2); Hop(R2, R3)");
  ASSERT_TRUE(r.plan) << r.error;
  EXPECT_EQ(r.plan->actions[0].cost, 3);  // a constant whatever the arguments
  EXPECT_EQ(r.plan->actions[1].cost, 3);
  EXPECT_EQ(r.plan->actions[2].cost, 8);  // the command line overrides the domain
  // Without the binding, loading fails naming the function and its line.
  std::string err = compileError(domain, kWorldState);
  EXPECT_TRUE(contains(err, "costToGo")) << err;
  EXPECT_TRUE(contains(err, "test.hatp:20:34")) << err;
}

TEST(ParserFunctions, CommandLineConstantIgnoresArity) {
  auto m = compile(std::string(kWorldTypes) + R"(
    HTN { action A(Room R) { cost { f() + f(R) + f(R, R, R) }; } }
  )",
                   kWorldState, {"f=2"});
  SearchResult r = plan(*m, "A(R1)");
  ASSERT_TRUE(r.plan);
  EXPECT_EQ(r.plan->cost, 6);
}

TEST(ParserFunctions, UnknownFunctionIsAnError) {
  std::string err = compileError(
      std::string(kWorldTypes) + "HTN {\naction A() {\n  preconditions { nope(1) == 2; };\n} }",
      kWorldState);
  EXPECT_TRUE(contains(err, "unknown function 'nope'")) << err;
  EXPECT_TRUE(contains(err, "test.hatp:20:19")) << err;
}

TEST(ParserFunctions, WrongArityIsAnError) {
  std::string err = compileError(
      std::string(kWorldTypes) + "HTN { function f(int a) = a; action A() { cost { f(1, 2) }; } }",
      kWorldState);
  EXPECT_TRUE(contains(err, "takes 1 arguments, 2 given")) << err;
  err = compileError(std::string(kWorldTypes) + "HTN { action A() { cost { min(1) }; } }",
                     kWorldState);
  EXPECT_TRUE(contains(err, "'min' takes 2 arguments")) << err;
}

// ------------------------------------------------------------------ warnings

TEST(ParserWarnings, ComparingUnrelatedEntityTypes) {
  auto m = compile(R"(
factdatabase {
  define entityType Location, Pile, Container;
  define entityAttributes Container { dynamic atom Location in; }
}
HTN {
  method Transport(Container C, Pile S) { goal { C.in == S; }; }
}
)");
  ASSERT_EQ(m->warnings.size(), 1u);
  const Diagnostic& w = m->warnings[0];
  EXPECT_EQ(w.severity, Severity::Warning);
  EXPECT_TRUE(contains(w.message, "Location")) << w.message;
  EXPECT_TRUE(contains(w.message, "Pile")) << w.message;
  EXPECT_EQ(w.line, 7u);
  EXPECT_EQ(w.column, 55u);
}

TEST(ParserWarnings, RelatedTypesDoNotWarn) {
  auto m = world(R"(
    action A(Item I, Box B) { preconditions { I == B; B != I; I >> B.near; }; }
  )");
  EXPECT_TRUE(m->warnings.empty());
  auto m2 = world("action A(Item I, Room R) { preconditions { I != R; }; }");
  EXPECT_EQ(m2->warnings.size(), 1u);
}

TEST(ParserWarnings, UnrelatedComparisonIsNeverTrue) {
  auto m = world(R"(
    action Same(Item I, Room R) { preconditions { I == R; }; }
    action Differ(Item I, Room R) { preconditions { I != R; }; }
  )");
  EXPECT_FALSE(plan(*m, "Same(I1, R1)").plan);
  EXPECT_TRUE(plan(*m, "Differ(I1, R1)").plan);
}

// ------------------------------------------------------------------ the paper's listings

// Listings 1-4 of the HATP paper as printed, with `` '' quotes, in one domain. Added so that it
// type-checks: the attributes path and isForbiddenBy (used by listing 4), functions distance
// and costToMove, and stub tasks for the subtasks of listing 3 (its "..." removed).
const char* const kPaperDomain = R"(
factdatabase {
define entityType Crane, Location, Pile, Container;

define entityAttributes Agent {
  //An agent can be of type Robot or Crane 
  static atom string type;

  //For cranes
  static atom Location attached;

  //For robots
  dynamic atom Location at;
  dynamic atom Container carry;
  dynamic atom bool loading;
  dynamic set Location path;             // added
}

define entityAttributes Location {
  static set Location adjacent;
  dynamic atom bool occupied;
  dynamic atom Agent isForbiddenBy;      // added
}

define entityAttributes Pile {
  static atom Location attached;
  dynamic set Container contains;
  dynamic atom Container top;
}

define entityAttributes Container {
  dynamic atom Location in;
  dynamic atom Container on;
}

R1, K1, K2 = new Agent;
L1, L2 = new Location; 
P11, P12, P21, P22 = new Pile;
C1, C2 = new Container; 

R1.type = ``ROBOT'';
R1.at = L1;
R1.carry = NULL;
R1.loading = false;

K1.type = ``CRANE'';
K1.attached = L1;
K2.type = ``CRANE'';
K2.attached = L2;

L1.adjacent <<= L2;
L1.occupied = true;
L2.adjacent <<= L1;
L2.occupied = false;

P11.attached = L1;
P11.contains <<= C1;
P11.top = C1;
P12.attached = L1;
P12.contains <<= C2;
P12.top = C2;
P21.attached = L2;
P22.attached = L2;

C1.in = L1;
C1.on = NULL;
C2.in = L1;
C2.on = NULL;
}

HTN {
function distance(Location A, Location B) = 1;   // added
function costToMove(Location A, Location B) = 1; // added

method Transport(Container C, Pile Target) {
  // do nothing if container is in target pile 
  empty{C.in == Target;};
  {
    preconditions {
      // container not already in target location 
      EXIST(Pile Source2, {C.in == Source2;}, 
	    {Source2.attached != Target.attached;});
    };
    subtasks {
      S = SELECT(Pile, {C.in == S;});
      R = SELECTORDERED(Agent, {R.type == ``ROBOT'';}, 
	  distance(R.at, S.attached), <);
      K1 = SELECT(Agent,
	   {K1.type == ``CRANE''; K1.at == S.attached;});
      K2 = SELECT(Agent, 
	   {K2.type == ``CRANE''; K2.at == Target.attached;});
      1: GetReady(R, C, S);
      2: LoadRobot(K1, R, C)>1;
      3: NavFromTo(R, S.attached, Target.attached)>2;
      4: UnloadRobot(K2, R, C)>3;
      5: Put(K2, C, Target)>4;
    };
  }
}

action Move(
  Agent R, Location From, Location To, Location FinalDest) {
  preconditions {
    R.type == ``ROBOT'';
    To >> From.adjacent;
    R.at == From;
    To.occupied == false;
  };
  effects {
    R.at = To;
    From.occupied = false;
    To.occupied = true;
    R.path <<= To; 
    IF{From !>> R.path;}{R.path <<= From;} 
    IF{To.isForbiddenBy == R;}{To.isForbiddenBy = NULL;}
    IF{To == FinalDest;}{
      FORALL(Location LocP,
        {LocP >> R.path;},{R.path =>> LocP;});
    }
  };
  cost{costToMove(From, To)};
}

// added: the tasks listing 3 refers to
action GetReady(Agent R, Container C, Pile S) { }
action LoadRobot(Agent K, Agent R, Container C) { }
action NavFromTo(Agent R, Location From, Location To) { }
action UnloadRobot(Agent K, Agent R, Container C) { }
action Put(Agent K, Container C, Pile P) { }
}
)";

TEST(ParserPaperListings, CompileWithWarningsButNoErrors) {
  std::shared_ptr<const Model> m;
  ASSERT_NO_THROW(m = compile(kPaperDomain)) << compileError(kPaperDomain);
  // `C.in == Target` and `C.in == Source2`, `C.in == S`: a Location compared with a Pile.
  ASSERT_GE(m->warnings.size(), 3u);
  for (const auto& w : m->warnings) {
    EXPECT_TRUE(contains(w.message, "Location")) << w.message;
    EXPECT_TRUE(contains(w.message, "Pile")) << w.message;
  }
  EXPECT_EQ(m->findSymbol("ROBOT"), Value(initialAtom(*m, "R1", "type")));
  EXPECT_EQ(atomText(*m, "K2", "type"), "\"CRANE\"");
  EXPECT_EQ(setText(*m, "P12", "contains"), "{C2}");
  const MethodSchema& t = m->methods[0];
  ASSERT_EQ(t.decompositions.size(), 1u);
  EXPECT_EQ(t.decompositions[0].bindings.size(), 4u);
  EXPECT_TRUE(t.decompositions[0].bindings[1].descending);
  EXPECT_TRUE(t.decompositions[0].totallyOrdered);
  // The Move of listing 4 works as written.
  SearchResult r = plan(*m, "Move(R1, L1, L2, L2)");
  ASSERT_TRUE(r.plan) << r.error;
  EXPECT_EQ(r.plan->cost, 1);
  // As written, `C.in == Target` never holds, so Transport has no plan.
  EXPECT_FALSE(plan(*m, "Transport(C1, P21)").plan);
}

// ------------------------------------------------------------------ the examples

TEST(ParserExamples, DwrAndCleanTableCompileWithoutWarnings) {
  auto dwr = test::dwr();
  EXPECT_TRUE(dwr->warnings.empty());
  auto clean = compile(test::readSource("examples/cleantable/cleantable.hatp"),
                       test::readSource("examples/cleantable/problem.hatp"));
  EXPECT_TRUE(clean->warnings.empty());
  EXPECT_EQ(actionsText(*dwr, plan(*dwr, "Transport(C1, P21); Transport(C2, P22)")).empty(), false);
}

}  // namespace
}  // namespace hatp
