// Belief-aware planning on the cube-stacking scenarios (examples/beliefs/cubes.hatp): 2 to 5
// cubes, transparent or opaque box, one or two humans. Prints, per size, the least-cost plan's
// search time and nodes with belief tracking, the same without it, and the plan found.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include "cubes_domain.hpp"
#include "hatp/beliefs/extension.hpp"
#include "hatp/planning.hpp"

namespace {

using namespace hatp;

struct Variant {
  int cubes;
  bool opaque;
  int humans;
};

// C1 on the table, the others in the box; H1 steps out, H2 (if any) stays.
std::string problemText(const Variant& v) {
  std::string s = "R1 = new Robot;\nR1.at = ROOM;\nR1.effort = 3;\n";
  for (int h = 1; h <= v.humans; ++h) {
    std::string H = "H" + std::to_string(h);
    s += H + " = new Human;\n" + H + ".at = ROOM;\n" + H + ".effort = 1;\n";
  }
  s += std::string("BOX.opaque = ") + (v.opaque ? "true" : "false") + ";\n";
  std::string unknown;
  for (int c = 1; c <= v.cubes; ++c) {
    std::string C = "C" + std::to_string(c);
    s += C + " = new Cube;\n" + C + ".on = " + (c == 1 ? "TABLE" : "BOX") + ";\n";
    if (c > 1) {
      std::string P = "C" + std::to_string(c - 1);
      s += C + ".below = " + P + ";\n" + P + ".above = " + C + ";\n";
      unknown += (unknown.empty() ? "" : ", ") + C + ".on";
    }
  }
  // What lies in an opaque box is unknown to the humans.
  if (v.opaque && !unknown.empty()) s += "beliefs {\n  Human { unknown " + unknown + "; };\n}\n";
  return s;
}

struct Measure {
  double searchMs = 0, totalMs = 0;
  uint64_t nodes = 0;
  PlanStatus status = PlanStatus::NoPlan;
  double cost = 0;
  size_t actions = 0, informs = 0, blocked = 0;
};

Measure runOnce(const Model& model, const std::shared_ptr<const beliefs::BeliefModel>& bm,
                const Goal& goal, bool beliefAware, double timeLimitMs) {
  State state(model);
  beliefs::BeliefExtension ext(bm);
  PlanningRequest request;
  request.search.mode = SearchMode::Optimal;
  request.search.timeLimit = std::chrono::milliseconds(static_cast<int64_t>(timeLimitMs));
  request.analyseTeam = false;
  if (beliefAware) request.extensions.push_back(&ext);
  auto t0 = std::chrono::steady_clock::now();
  PlanningOutcome out = planForTeam(model, state, goal, std::move(request));
  auto t1 = std::chrono::steady_clock::now();
  Measure m;
  m.totalMs = std::chrono::duration<double, std::milli>(t1 - t0).count();
  m.searchMs = out.result.stats.milliseconds;
  m.nodes = out.result.stats.nodes;
  m.status = out.result.status;
  if (out.result.plan) {
    m.cost = out.result.plan->cost;
    m.actions = out.result.plan->actions.size();
  }
  if (beliefAware && out.json.contains("beliefs") && out.json["beliefs"].contains("sync_actions")) {
    m.informs = out.json["beliefs"]["sync_actions"].size();
    m.blocked = out.json["beliefs"]["blocked"].size();
  }
  return m;
}

Measure median(std::vector<Measure> runs) {
  std::sort(runs.begin(), runs.end(),
            [](const Measure& a, const Measure& b) { return a.totalMs < b.totalMs; });
  return runs[runs.size() / 2];
}

std::string fmt(double v, int prec) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", prec, v);
  return buf;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"beliefs_bench: belief-aware planning on the cube-stacking scenarios"};
  bool quick = false;
  int repeat = 5;
  int maxCubes = 5;
  double timeLimitMs = 60000;
  app.add_flag("--quick", quick, "2 and 3 cubes only, one run each (a smoke test)");
  app.add_option("--repeat", repeat, "runs per size (the median is printed)");
  app.add_option("--max-cubes", maxCubes, "largest stack");
  app.add_option("--time-limit-ms", timeLimitMs, "per search");
  CLI11_PARSE(app, argc, argv);
  if (quick) {
    repeat = 1;
    maxCubes = 3;
  }
  repeat = std::max(repeat, 1);

  std::vector<Variant> variants;
  for (int c = 2; c <= maxCubes; ++c)
    for (int h = 1; h <= 2; ++h)
      for (bool opaque : {false, true}) variants.push_back({c, opaque, h});

  std::cout << "| cubes | box | humans | belief-aware ms | nodes | without beliefs ms | nodes | "
               "cost | actions | informs |\n"
            << "|--:|:--|--:|--:|--:|--:|--:|--:|--:|--:|\n";
  int failures = 0;
  for (const Variant& v : variants) {
    ModelInput input;
    input.domainName = "cubes.hatp";
    input.domainText = hatp::bench::kCubesDomain;
    input.states.push_back({"generated", problemText(v)});
    FunctionRegistry registry;
    std::shared_ptr<const Model> model;
    std::shared_ptr<const beliefs::BeliefModel> bm;
    Goal goal;
    try {
      model = compileModel(input, registry);
      bm = beliefs::compileBeliefModel(*model);
      goal = compileGoal(*model, "Session(H1, C1)");
    } catch (const DiagnosticError& e) {
      for (const auto& d : e.diagnostics()) std::cerr << d.format() << "\n";
      return 1;
    }
    std::vector<Measure> with, without;
    for (int r = 0; r < repeat; ++r) {
      with.push_back(runOnce(*model, bm, goal, true, timeLimitMs));
      without.push_back(runOnce(*model, bm, goal, false, timeLimitMs));
    }
    Measure w = median(with), o = median(without);
    std::cout << "| " << v.cubes << " | " << (v.opaque ? "opaque" : "transparent") << " | "
              << v.humans << " | " << fmt(w.totalMs, 3) << " | " << w.nodes << " | "
              << fmt(o.totalMs, 3) << " | " << o.nodes << " | " << fmt(w.cost, 0) << " | "
              << w.actions << " | " << w.informs << " |\n";
    // Checks that make the smoke test able to fail: an optimal plan, consistent with every
    // human's beliefs; informs only where something is hidden.
    bool ok = w.status == PlanStatus::Optimal && w.blocked == 0 &&
              (v.opaque ? w.informs > 0 || w.cost > o.cost : w.informs == 0 && w.cost == o.cost);
    if (!ok) {
      std::cerr << "unexpected result for " << v.cubes << " cubes, "
                << (v.opaque ? "opaque" : "transparent") << ", " << v.humans << " humans: status "
                << statusName(w.status) << ", informs " << w.informs << ", blocked " << w.blocked
                << "\n";
      ++failures;
    }
  }
  std::cout << "\nms: planForTeam wall time (search and belief annotations), median of " << repeat
            << " run(s); nodes: search expansions.\n";
  return failures ? 1 : 0;
}
