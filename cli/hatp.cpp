// hatp: check, plan and verify HATP domains from the command line.
// Exit codes: 0 success (a plan, a valid plan, a clean check); 1 no plan / invalid plan /
// errors in the domain; 2 usage or unreadable input; 3 a limit stopped the search without a
// plan; 4 a run-time error in the domain.
#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <sstream>

#include "embedded_examples.hpp"
#include "hatp/beliefs/extension.hpp"
#include "hatp/hddl.hpp"
#include "hatp/hddl_export.hpp"
#include "hatp/hddl_verify.hpp"
#include "hatp/model.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/plan_render.hpp"
#include "hatp/planning.hpp"
#include "hatp/search.hpp"
#include "hatp/social_rules.hpp"
#include "hatp/streams.hpp"
#include "hatp/verify.hpp"
#include "scene_geometry.hpp"

namespace {

struct LoadOptions {
  std::string domain;
  std::vector<std::string> hddl;  // HDDL domain and problem files (instead of `domain`)
  std::string transforms;         // HDDL compile-time transformations (setHddlTransforms)
  std::vector<std::string> states;
  std::vector<std::string> functions;
  std::vector<std::string> plugins;
  nlohmann::json socialRules = nullptr;  // request rule overrides ("add" texts are compiled in)
};

bool readFile(const std::string& path, std::string& out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::ostringstream ss;
  ss << in.rdbuf();
  out = ss.str();
  return true;
}

void addLoadOptions(CLI::App* cmd, LoadOptions& o, bool domainRequired = true, bool hddl = false) {
  auto* d = cmd->add_option("domain", o.domain, "HATP domain file");
  if (hddl) {
    auto* h = cmd->add_option("--hddl", o.hddl,
                              "HDDL domain and problem files (instead of an HATP domain)")
                  ->expected(2);
    h->excludes(d);  // one of them is required: checked after parsing
    cmd->add_option("--transform", o.transforms,
                    "HDDL compile-time transformations: all (the default), none, a comma list "
                    "of pullup, order-bindings, reverse-index (only those) or no-NAME (all but "
                    "those)")
        ->check([](const std::string& list) {
          hatp::HddlOptions ignored;
          return hatp::setHddlTransforms(ignored, list);
        });
  } else if (domainRequired) {
    d->required();
  }
  cmd->add_option("--state,-s", o.states, "state (problem) file, applied in order")->take_all();
  cmd->add_option("--function,-f", o.functions,
                  "bind a function: name=VALUE or 'name(Type a, ...)=expression'");
  cmd->add_option("--plugin", o.plugins, "shared library registering C++ functions");
}

void printDiagnostics(const std::vector<hatp::Diagnostic>& ds) {
  for (const auto& d : ds) std::cerr << d.format() << "\n";
}

// Loads the --plugin libraries into the registry, or prints why not (returns false).
bool loadPlugins(const LoadOptions& o, hatp::FunctionRegistry& registry, int& exitCode) {
  for (const auto& p : o.plugins) {
    try {
      registry.loadPlugin(p);
    } catch (const std::exception& e) {
      std::cerr << "hatp: " << e.what() << "\n";
      exitCode = 2;
      return false;
    }
  }
  return true;
}

// Loads the model or prints why not (returns null).
std::shared_ptr<const hatp::Model> load(const LoadOptions& o, hatp::FunctionRegistry& registry,
                                        int& exitCode) {
  hatp::ModelInput input;
  if (!o.domain.empty()) {
    input.domainName = o.domain;
    if (!readFile(o.domain, input.domainText)) {
      std::cerr << "hatp: cannot read domain file '" << o.domain << "'\n";
      exitCode = 2;
      return nullptr;
    }
  } else {
    input.domainName = "examples/dwr/dwr.hatp (embedded)";
    input.domainText = hatp::embedded::kDwrDomain;
    input.states.push_back({"examples/dwr/problem.hatp (embedded)", hatp::embedded::kDwrProblem});
  }
  for (const auto& s : o.states) {
    std::string text;
    if (!readFile(s, text)) {
      std::cerr << "hatp: cannot read state file '" << s << "'\n";
      exitCode = 2;
      return nullptr;
    }
    input.states.push_back({s, std::move(text)});
  }
  input.functionBindings = o.functions;
  try {
    hatp::addRequestRules(input, o.socialRules);
  } catch (const std::invalid_argument& e) {
    std::cerr << "hatp: --social-rules: " << e.what() << "\n";
    exitCode = 2;
    return nullptr;
  }
  if (!loadPlugins(o, registry, exitCode)) return nullptr;
  try {
    auto model = hatp::compileModel(input, registry);
    printDiagnostics(model->warnings);
    return model;
  } catch (const hatp::DiagnosticError& e) {
    printDiagnostics(e.diagnostics());
    exitCode = 1;
    return nullptr;
  }
}

// Reads and compiles an HDDL domain and problem, or prints why not (returns false).
bool loadHddl(const LoadOptions& o, hatp::FunctionRegistry& registry, hatp::HddlProblem& out,
              int& exitCode) {
  hatp::HddlInput input;
  input.domainName = o.hddl[0];
  input.problemName = o.hddl[1];
  for (const auto& [path, text] : {std::pair{&o.hddl[0], &input.domainText},
                                   std::pair{&o.hddl[1], &input.problemText}}) {
    if (!readFile(*path, *text)) {
      std::cerr << "hatp: cannot read '" << *path << "'\n";
      exitCode = 2;
      return false;
    }
  }
  if (!loadPlugins(o, registry, exitCode)) return false;
  hatp::HddlOptions options;
  hatp::setHddlTransforms(options, o.transforms);  // checked when parsed
  try {
    out = hatp::compileHddl(input, registry, options);
    printDiagnostics(out.warnings);
    return true;
  } catch (const hatp::DiagnosticError& e) {
    printDiagnostics(e.diagnostics());
    exitCode = 1;
    return false;
  }
}

int exitCodeFor(hatp::PlanStatus s) {
  switch (s) {
    case hatp::PlanStatus::Optimal:
    case hatp::PlanStatus::First:
    case hatp::PlanStatus::BestBeforeLimit: return 0;
    case hatp::PlanStatus::NoPlan: return 1;
    case hatp::PlanStatus::LimitNoPlan:
    case hatp::PlanStatus::Cancelled: return 3;
    case hatp::PlanStatus::Error: return 4;
  }
  return 4;
}

struct PlanOptions {
  std::string goal;
  std::string mode = "optimal";
  int64_t timeLimitMs = 0;
  int64_t nodeLimit = 0;
  uint32_t depthLimit = 10000;
  bool json = false;
  std::string format = "text";  // text, json, ipc, dot or svg
  bool modeGiven = false;
  std::string socialRules;  // JSON overrides, or @FILE holding them
  bool noSocialRules = false;
  bool beliefAware = false;  // --belief-aware (beliefs/, docs/beliefs.md)
  std::string scene;          // --scene: the GTP's geometric predicates (gtp/, docs/gtp.md)
  std::vector<std::string> sceneFiles;  // --scene's values: the JSON scene, then recorded maps
  int geometricStrategy = 2;
  uint32_t alternatives = 3;
};

// Compiles the domain's observability and beliefs blocks, printing diagnostics; null when they
// are wrong, or (if `required`) absent.
std::shared_ptr<const hatp::beliefs::BeliefModel> loadBeliefs(const hatp::Model& model,
                                                              bool required) {
  try {
    auto bm = hatp::beliefs::compileBeliefModel(model);
    printDiagnostics(bm->warnings);
    if (required && !bm->declared) {
      std::cerr << "hatp: --belief-aware: the domain has no 'observability' block "
                   "(docs/beliefs.md)\n";
      return nullptr;
    }
    return bm;
  } catch (const hatp::DiagnosticError& e) {
    printDiagnostics(e.diagnostics());
    return nullptr;
  }
}

// The belief annotations in a few lines: the sync actions and the divergences that matter.
std::string beliefsText(const nlohmann::json& out) {
  if (!out.contains("beliefs") || !out["beliefs"].contains("steps")) return "";
  const auto& b = out["beliefs"];
  std::ostringstream o;
  o << "belief sync actions:";
  if (b["sync_actions"].empty()) o << " none";
  for (const auto& id : b["sync_actions"]) o << " " << id.get<int64_t>();
  o << "\n";
  for (const auto& blocked : b["blocked"])
    o << "  action " << blocked["action"] << " is not applicable in the beliefs of "
      << blocked["agent"].get<std::string>() << "\n";
  auto text = [](const nlohmann::json& v) { return v.is_string() ? v.get<std::string>() : v.dump(); };
  for (const auto& step : b["steps"]) {
    for (const auto& [agent, list] : step["divergences"].items())
      for (const auto& d : list) {
        if (!d["matters"].get<bool>()) continue;
        o << "  " << (step["after"].is_null() ? std::string("initially")
                                              : "after action " + step["after"].dump())
          << ": " << agent << " believes " << d["entity"].get<std::string>() << "."
          << d["attribute"].get<std::string>() << " = "
          << (d["known"].get<bool>() ? text(d["belief"]) : std::string("(unknown)")) << " (is "
          << text(d["world"]) << "), needed by action " << d["needed_by"].dump();
        if (!d["synced_by"].is_null()) o << ", told by action " << d["synced_by"].dump();
        o << "\n";
      }
  }
  return o.str();
}

// Reads --social-rules (JSON text or @FILE) into `out`; false after printing why not.
bool parseSocialRules(const PlanOptions& po, nlohmann::json& out) {
  if (po.noSocialRules) {
    out = false;
    return true;
  }
  if (po.socialRules.empty()) return true;
  std::string text = po.socialRules;
  if (text[0] == '@' && !readFile(text.substr(1), text)) {
    std::cerr << "hatp: cannot read social rules file '" << po.socialRules.substr(1) << "'\n";
    return false;
  }
  out = nlohmann::json::parse(text, nullptr, false);
  if (out.is_discarded() || !out.is_object()) {
    std::cerr << "hatp: --social-rules takes a JSON object (or @FILE holding one)\n";
    return false;
  }
  return true;
}

hatp::SearchOptions searchOptions(const PlanOptions& po) {
  hatp::SearchOptions options;
  options.mode = po.mode == "first" ? hatp::SearchMode::First : hatp::SearchMode::Optimal;
  if (po.timeLimitMs > 0) options.timeLimit = std::chrono::milliseconds(po.timeLimitMs);
  if (po.nodeLimit > 0) options.nodeLimit = static_cast<uint64_t>(po.nodeLimit);
  options.depthLimit = po.depthLimit;
  return options;
}

// The team view in a few lines: one stream per agent, the makespan, the rules' scores.
std::string teamText(const nlohmann::json& out) {
  std::ostringstream o;
  if (out.contains("streams")) {
    o << "streams (makespan " << out["makespan"].get<double>() << "):\n";
    for (const auto& [agent, ids] : out["streams"].items()) {
      o << "  " << agent << ":";
      for (const auto& id : ids) o << " " << id.get<int64_t>();
      const auto& m = out["metrics"][agent];
      o << "  (busy " << m["busy"].get<double>() << ", waiting " << m["waiting_on_others"].get<double>()
        << ")\n";
    }
    size_t cross = 0, waits = 0;
    for (const auto& l : out["links"]) {
      cross += l["cross_stream"].get<bool>();
      waits += l["synchronises"].get<bool>();
    }
    o << "causal links: " << out["links"].size() << " (" << cross << " between streams, " << waits
      << " making an agent wait for another)\n";
  }
  if (out.contains("social_rules")) {
    const auto& sr = out["social_rules"];
    o << "social rules:";
    if (sr["rules"].empty()) o << " none";
    o << "\n";
    for (const auto& r : sr["rules"]) {
      o << "  " << r["name"].get<std::string>() << " (" << r["kind"].get<std::string>() << ", "
        << (r["enabled"].get<bool>() ? r["mode"].get<std::string>() : std::string("off")) << ")";
      if (!r["score"].is_null())
        o << ": " << (r["score"]["satisfied"].get<bool>() ? "satisfied" : "violated")
          << ", penalty " << r["score"]["penalty"].get<double>();
      o << ", rejected " << r["rejected_prefixes"].get<uint64_t>() << " partial and "
        << r["rejected_plans"].get<uint64_t>() << " complete plans\n";
    }
  }
  return o.str();
}

// Prints a result in the chosen format; the IPC, DOT and SVG formats write only the plan to
// stdout and the status to stderr.
int printResult(const hatp::Model& model, const hatp::State& initial, const hatp::PlanningOutcome& run,
                const PlanOptions& po, const std::string& goalText) {
  const hatp::SearchResult& result = run.result;
  auto statusLine = [&] {
    std::cerr << "status: " << hatp::statusName(result.status);
    if (!result.error.empty()) std::cerr << " (" << result.error << ")";
    std::cerr << ", nodes " << result.stats.nodes << ", " << result.stats.milliseconds << " ms\n";
  };
  if (po.format == "ipc") {
    if (result.plan) std::cout << hatp::planToIpc(model, *result.plan);
    statusLine();
  } else if (po.format == "dot" || po.format == "svg") {
    if (result.plan) {
      try {
        hatp::TeamPlan team = hatp::analysePlan(model, initial, *result.plan);
        std::cout << (po.format == "dot" ? hatp::teamPlanToDot(model, *result.plan, team)
                                         : hatp::teamPlanToSvg(model, *result.plan, team));
      } catch (const std::exception& e) {
        std::cerr << "hatp: cannot draw the team view: " << e.what() << "\n";
        return 4;
      }
    }
    statusLine();
  } else if (po.json || po.format == "json") {
    nlohmann::json out = run.json;
    out["goal"] = goalText;
    std::cout << out.dump(2) << "\n";
  } else {
    std::cout << "goal: " << goalText << "\n" << hatp::resultToText(model, result) << teamText(run.json)
              << beliefsText(run.json);
  }
  return exitCodeFor(result.status);
}

int runHddlPlan(const LoadOptions& lo, PlanOptions po) {
  hatp::FunctionRegistry registry;
  int code = 0;
  hatp::HddlProblem problem;
  if (!loadHddl(lo, registry, problem, code)) return code;
  if (!po.modeGiven)
    po.mode = "first";  // optimality is rarely wanted (or reachable) on IPC problems
  std::string goalText;
  for (const auto& g : problem.goal) goalText += (goalText.empty() ? "" : "; ") + g.text;
  hatp::State state(*problem.model);
  hatp::PlanningRequest request;
  request.search = searchOptions(po);
  if (request.search.mode == hatp::SearchMode::First) hatp::applyHddlSearchDefaults(request.search);
  // IPC plans are long and have no agents: the team view only when it is asked for.
  request.analyseTeam = po.format == "json" || po.json;
  hatp::PlanningOutcome run = hatp::planForTeam(*problem.model, state, problem.goal, request);
  return printResult(*problem.model, state, run, po, goalText);
}

// `hatp verify --hddl DOMAIN PROBLEM --plan PLAN`: an IPC plan (or the JSON of hatp plan).
int runHddlVerify(const LoadOptions& lo, const std::string& planFile) {
  hatp::FunctionRegistry registry;
  int code = 0;
  hatp::HddlProblem problem;
  if (!loadHddl(lo, registry, problem, code)) return code;
  std::string text;
  if (!readFile(planFile, text)) {
    std::cerr << "hatp: cannot read plan file '" << planFile << "'\n";
    return 2;
  }
  hatp::VerifyResult vr;
  size_t first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && text[first] == '{') {
    nlohmann::json planJson = nlohmann::json::parse(text, nullptr, false);
    if (planJson.is_discarded()) {
      std::cerr << "hatp: " << planFile << " is not valid JSON\n";
      return 2;
    }
    hatp::State state(*problem.model);
    vr = hatp::verifyPlan(*problem.model, state, problem.goal, planJson);
  } else {
    vr = hatp::verifyIpcPlan(*problem.model, problem.goal, text);
  }
  if (vr.valid) {
    std::cout << "valid: " << vr.actions << " actions, cost " << vr.cost << "\n";
    return 0;
  }
  std::cout << "invalid: " << vr.violation << "\n";
  return 1;
}

int runPlan(LoadOptions lo, const PlanOptions& po) {
  if (!lo.hddl.empty() && po.beliefAware) {
    std::cerr << "hatp: --belief-aware needs an HATP domain (observability block)\n";
    return 2;
  }
  if (!lo.hddl.empty()) return runHddlPlan(lo, po);
  if (po.goal.empty()) {
    std::cerr << "hatp: --goal is required for an HATP domain\n";
    return 2;
  }
  if (!parseSocialRules(po, lo.socialRules)) return 2;
  hatp::FunctionRegistry registry;
  std::unique_ptr<hatp::PlanningExtension> geometry;
  if (!po.scene.empty()) {
    std::string error;
    geometry = hatp::cli::loadSceneGeometry(
        {po.sceneFiles, po.geometricStrategy, po.alternatives}, error);
    if (!geometry) {
      std::cerr << "hatp: " << error << "\n";
      return 2;
    }
    geometry->registerFunctions(registry);
  }
  int code = 0;
  auto model = load(lo, registry, code);
  if (!model) return code;
  if (geometry) {
    try {
      geometry->bind(*model);
    } catch (const std::invalid_argument& e) {
      std::cerr << e.what() << "\n";
      return 1;
    }
  }
  hatp::Goal goal;
  try {
    goal = hatp::compileGoal(*model, po.goal);
  } catch (const hatp::DiagnosticError& e) {
    printDiagnostics(e.diagnostics());
    return 2;
  }
  hatp::State state(*model);
  hatp::PlanningRequest request;
  request.search = searchOptions(po);
  request.socialRules = lo.socialRules;
  std::unique_ptr<hatp::beliefs::BeliefExtension> beliefs;
  if (po.beliefAware) {
    auto bm = loadBeliefs(*model, true);
    if (!bm) return 1;
    beliefs = std::make_unique<hatp::beliefs::BeliefExtension>(bm);
    request.extensions.push_back(beliefs.get());
  }
  if (geometry) request.extensions.push_back(geometry.get());
  hatp::PlanningOutcome run;
  try {
    run = hatp::planForTeam(*model, state, goal, std::move(request));
  } catch (const std::invalid_argument& e) {
    std::cerr << "hatp: --social-rules: " << e.what() << "\n";
    return 2;
  }
  return printResult(*model, state, run, po, po.goal);
}

// `hatp export --hddl DOMAIN [--state S] [--goal G] [--out-domain D --out-problem P]`: the
// domain and problem as HDDL (docs/hddl-export.md); both on stdout without --out-*.
struct ExportOptions {
  bool hddl = false;
  std::string goal, outDomain, outProblem;
};

int runExport(const LoadOptions& lo, const ExportOptions& eo) {
  if (!eo.hddl) {
    std::cerr << "hatp: export needs a format: --hddl\n";
    return 2;
  }
  if (eo.outDomain.empty() != eo.outProblem.empty()) {
    std::cerr << "hatp: give both --out-domain and --out-problem, or neither\n";
    return 2;
  }
  hatp::FunctionRegistry registry;
  int code = 0;
  auto model = load(lo, registry, code);
  if (!model) return code;
  hatp::Goal goal;
  try {
    if (!eo.goal.empty()) goal = hatp::compileGoal(*model, eo.goal);
  } catch (const hatp::DiagnosticError& e) {
    printDiagnostics(e.diagnostics());
    return 2;
  }
  hatp::HddlExport out;
  try {
    hatp::HddlExportOptions xo;
    std::string stem = lo.domain.substr(lo.domain.find_last_of('/') + 1);
    stem = stem.substr(0, stem.find('.'));
    if (!stem.empty()) xo.domainName = stem;
    if (!stem.empty()) xo.problemName = stem + "-problem";
    out = hatp::exportHddl(*model, goal, xo);
  } catch (const hatp::DiagnosticError& e) {
    printDiagnostics(e.diagnostics());
    return 1;
  }
  if (eo.outDomain.empty()) {
    std::cout << out.domain << "\n" << out.problem;
    return 0;
  }
  for (const auto& [path, text] : {std::pair{&eo.outDomain, &out.domain},
                                   std::pair{&eo.outProblem, &out.problem}}) {
    std::ofstream f(*path, std::ios::binary);
    f << *text;
    if (!f) {
      std::cerr << "hatp: cannot write '" << *path << "'\n";
      return 2;
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hatp: Hierarchical Agent-based Task Planner"};
  app.require_subcommand(1);

  LoadOptions checkLoad;
  auto* check = app.add_subcommand("check", "parse and type-check a domain");
  addLoadOptions(check, checkLoad, true, true);

  LoadOptions planLoad;
  PlanOptions planOpts;
  auto* plan = app.add_subcommand("plan", "find a plan for a goal");
  addLoadOptions(plan, planLoad, true, true);
  plan->add_option("--goal,-g", planOpts.goal,
                   "tasks, e.g. 'Transport(C1,P21); Transport(C2,P22)' (HATP domains; HDDL "
                   "problems have their own)");
  plan->add_option("--mode", planOpts.mode,
                   "first or optimal (default: optimal; first with --hddl)")
      ->check(CLI::IsMember({"first", "optimal"}));
  plan->add_option("--format", planOpts.format,
                   "text, json, ipc (the IPC 2020 plan format), dot (streams as Graphviz "
                   "clusters) or svg (a Gantt chart of the streams)")
      ->check(CLI::IsMember({"text", "json", "ipc", "dot", "svg"}));
  plan->add_option("--social-rules", planOpts.socialRules,
                   "social rule overrides as JSON, or @FILE (docs/language.md, Social rules)");
  plan->add_flag("--no-social-rules", planOpts.noSocialRules,
                 "plan without the domain's social rules");
  plan->add_flag("--belief-aware", planOpts.beliefAware,
                 "plan with each agent's beliefs: the domain's observability block, inform "
                 "actions where a false belief blocks an agent (docs/beliefs.md)");
  plan->add_option("--scene", planOpts.sceneFiles,
                   "GTP scene (JSON, schemas/scene.schema.json): geometric predicates canNavigate, "
                   "canPick, canPlace, canGive, canShow, canMakeAccessible, canSee, canReach, "
                   "pathLength (docs/gtp.md); then recorded maps added to its occupancy: OctoMap "
                   "files (.bt, .ot) and point clouds ('x y z' lines, 'origin x y z' for ray "
                   "casting; docs/gtp.md)")
      ->each([&](const std::string& f) {
        if (planOpts.scene.empty()) planOpts.scene = f;
      });
  plan->add_option("--geometric-strategy", planOpts.geometricStrategy,
                   "with --scene: 1 backtracks over earlier geometric choices first, 2 lets the "
                   "planner retry actions with other geometric instances (default 2)")
      ->check(CLI::IsMember({1, 2}));
  plan->add_option("--alternatives", planOpts.alternatives,
                   "with --scene: geometric instances tried per action (default 3)")
      ->check(CLI::Range(1, 64));
  plan->add_option("--time-limit-ms", planOpts.timeLimitMs, "stop after this time, keep the best plan");
  plan->add_option("--node-limit", planOpts.nodeLimit, "stop after this many expansions");
  plan->add_option("--depth-limit", planOpts.depthLimit, "maximum nesting of decompositions");
  plan->add_flag("--json", planOpts.json, "print one JSON object");

  LoadOptions verifyLoad;
  std::string planFile, verifyGoal;
  auto* verify = app.add_subcommand("verify", "check a plan (JSON from 'hatp plan --json')");
  addLoadOptions(verify, verifyLoad, true, true);
  verify->add_option("--plan,-p", planFile,
                     "plan file: JSON from 'hatp plan --json', or with --hddl an IPC 2020 plan")
      ->required();
  verify->add_option("--goal,-g", verifyGoal, "goal (default: the plan's \"goal\" field)");

  PlanOptions demoOpts;
  auto* demo = app.add_subcommand("demo", "plan the embedded Dock-Worker Robots example");
  demo->add_flag("--json", demoOpts.json, "print one JSON object");

  LoadOptions exportLoad;
  ExportOptions exportOpts;
  auto* exportCmd = app.add_subcommand("export", "write an HATP domain and problem as HDDL");
  addLoadOptions(exportCmd, exportLoad);
  exportCmd->add_flag("--hddl", exportOpts.hddl, "HDDL (IPC 2020 total order, action costs)");
  exportCmd->add_option("--goal,-g", exportOpts.goal, "the problem's tasks, e.g. 'Transport(C1,P21)'");
  exportCmd->add_option("--out-domain", exportOpts.outDomain, "domain file (default: stdout)");
  exportCmd->add_option("--out-problem", exportOpts.outProblem, "problem file (default: stdout)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help is a "parse error" that exits 0; every other one is a usage error: exit code 2,
    // whatever number CLI11 gives it (README, "Exit codes").
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (exportCmd->parsed()) return runExport(exportLoad, exportOpts);

  for (const auto* o : {&checkLoad, &planLoad})
    if (o->domain.empty() && o->hddl.empty() &&
        ((o == &checkLoad && check->parsed()) || (o == &planLoad && plan->parsed()))) {
      std::cerr << "hatp: give an HATP domain file or --hddl DOMAIN PROBLEM\n";
      return 2;
    }
  if (check->parsed() && !checkLoad.hddl.empty()) {
    hatp::FunctionRegistry registry;
    int code = 0;
    hatp::HddlProblem problem;
    if (!loadHddl(checkLoad, registry, problem, code)) return code;
    const hatp::Model& m = *problem.model;
    std::cout << checkLoad.hddl[0] << ", " << checkLoad.hddl[1] << ": ok (" << m.types.size()
              << " types, " << m.entities.size() << " entities, " << m.actions.size()
              << " actions, " << m.methods.size() << " methods, " << problem.warnings.size()
              << " warnings)\n";
    hatp::HddlOptions transforms;
    hatp::setHddlTransforms(transforms, checkLoad.transforms);
    const hatp::HddlTransformStats& st = problem.stats;
    std::cout << "transformations " << hatp::hddlTransformsText(transforms) << ": pullup "
              << st.pullup.literals << " literals in " << st.pullup.methods << " methods ("
              << st.pullup.entryConditions << " entry conditions, " << st.pullup.rounds
              << " rounds); binding order " << st.bindingOrder.moved
              << " variables moved; reverse index " << st.reverseIndex.predicates << " predicates, "
              << st.reverseIndex.conjuncts << " conjuncts (" << st.reverseIndex.mirrorEffects
              << " mirror effects, " << st.reverseIndex.mirrorFacts << " mirror facts)\n";
    return 0;
  }
  if (check->parsed()) {
    hatp::FunctionRegistry registry;
    int code = 0;
    auto model = load(checkLoad, registry, code);
    if (!model) return code;
    if (!loadBeliefs(*model, false)) return 1;
    std::cout << checkLoad.domain << ": ok (" << model->types.size() << " types, "
              << model->entities.size() << " entities, " << model->actions.size() << " actions, "
              << model->methods.size() << " methods, " << model->warnings.size() << " warnings)\n";
    return 0;
  }
  if (plan->parsed()) {
    planOpts.modeGiven = plan->count("--mode") > 0;
    return runPlan(planLoad, planOpts);
  }
  if (demo->parsed()) {
    demoOpts.goal = hatp::embedded::kDwrGoal;
    return runPlan(LoadOptions{}, demoOpts);
  }
  if (verify->parsed() && verifyLoad.domain.empty() && verifyLoad.hddl.empty()) {
    std::cerr << "hatp: give an HATP domain file or --hddl DOMAIN PROBLEM\n";
    return 2;
  }
  if (verify->parsed() && !verifyLoad.hddl.empty()) return runHddlVerify(verifyLoad, planFile);
  if (verify->parsed()) {
    hatp::FunctionRegistry registry;
    int code = 0;
    auto model = load(verifyLoad, registry, code);
    if (!model) return code;
    std::string text;
    if (!readFile(planFile, text)) {
      std::cerr << "hatp: cannot read plan file '" << planFile << "'\n";
      return 2;
    }
    nlohmann::json planJson = nlohmann::json::parse(text, nullptr, false);
    if (planJson.is_discarded()) {
      std::cerr << "hatp: " << planFile << " is not valid JSON\n";
      return 2;
    }
    if (verifyGoal.empty() && planJson.is_object() && planJson.contains("goal") &&
        planJson["goal"].is_string())
      verifyGoal = planJson["goal"].get<std::string>();
    if (verifyGoal.empty()) {
      std::cerr << "hatp: no goal: pass --goal or give the plan a \"goal\" field\n";
      return 2;
    }
    hatp::Goal goal;
    try {
      goal = hatp::compileGoal(*model, verifyGoal);
    } catch (const hatp::DiagnosticError& e) {
      printDiagnostics(e.diagnostics());
      return 2;
    }
    hatp::State state(*model);
    hatp::VerifyResult vr = hatp::verifyPlan(*model, state, goal, planJson);
    if (vr.valid) {
      std::cout << "valid: " << vr.actions << " actions, cost " << vr.cost << "\n";
      return 0;
    }
    std::cout << "invalid: " << vr.violation << "\n";
    return 1;
  }
  return 2;
}
