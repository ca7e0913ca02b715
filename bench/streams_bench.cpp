// streams_bench: time to compute the team view of a plan (streams, causal links and their
// transitive reduction, schedule, per-agent metrics: hatp::analysePlan) for plans of about
// 10, 100, 1000 and 10000 actions, plus its JSON and the SVG Gantt chart.
//
// The plans are real: the planner's first plan for generated Dock-Worker Robots problems
// (one robot and k cranes, so k + 1 streams joined by joint Load/Unload actions) and for
// generated clean-table problems (a robot and a human). Aim (issue 4): near-linear growth,
// under 10 ms for 1000 actions.
#include <CLI/CLI.hpp>
#include <chrono>
#include <iostream>

#include "generators.hpp"
#include "hatp/json_text.hpp"
#include "hatp/model.hpp"
#include "hatp/plan_render.hpp"
#include "hatp/search.hpp"
#include "hatp/streams.hpp"
#include "table.hpp"

namespace {

using namespace hatp;
using namespace hatp::bench;
using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

struct Size {
  GeneratedProblem problem;
  size_t target;  // the plan length aimed at
};

// Median wall time of `f` over `repeats` runs (at least 3, more for fast calls).
template <class F>
double timeIt(int repeats, F&& f) {
  std::vector<double> ms;
  auto start = Clock::now();
  while (static_cast<int>(ms.size()) < repeats ||
         (ms.size() < 200 && msSince(start) < 200)) {
    auto t0 = Clock::now();
    f();
    ms.push_back(msSince(t0));
  }
  return median(ms);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"streams_bench: team view of plans of 10 to 10000 actions"};
  bool quick = false;
  int repeats = 5;
  app.add_flag("--quick", quick, "sizes up to 1000 actions (a smoke test)");
  app.add_option("--repeat", repeats, "runs behind each median (at least)")->check(CLI::Range(1, 1000));
  CLI11_PARSE(app, argc, argv);

  // Container counts chosen so that the first plans have about 10, 100, 1000, 10000 actions
  // (about 12 actions per container on an 8-location chain), and object counts for the table.
  std::vector<Size> sizes = {
      {generateDwr(1, 1, 2), 10},     {generateDwr(8, 1, 4), 100},
      {generateDwr(80, 1, 8), 1000},  {generateCleanTable(5), 10},
      {generateCleanTable(40), 100},  {generateCleanTable(400), 1000},
  };
  if (!quick) {
    sizes.push_back({generateDwr(800, 1, 8), 10000});
    sizes.push_back({generateCleanTable(4000), 10000});
  }
  std::sort(sizes.begin(), sizes.end(), [](const Size& a, const Size& b) {
    return a.problem.family != b.problem.family ? a.problem.family < b.problem.family
                                                : a.target < b.target;
  });

  std::vector<std::vector<std::string>> rows;
  bool failed = false;
  for (const Size& size : sizes) {
    const GeneratedProblem& g = size.problem;
    ModelInput in;
    in.domainName = g.domainName;
    in.domainText = g.domainText;
    in.states.push_back({g.name, g.problemText});
    FunctionRegistry registry;
    auto model = compileModel(in, registry);
    State state(*model);
    SearchOptions first;
    first.mode = SearchMode::First;
    SearchResult r = search(*model, state, compileGoal(*model, g.goal), first);
    if (!r.plan) {
      std::cerr << "streams_bench: no plan for " << g.name << "\n";
      failed = true;
      continue;
    }
    const Plan& plan = *r.plan;
    TeamPlan team;
    double analyseMs = timeIt(repeats, [&] { team = analysePlan(*model, state, plan); });
    double textMs = timeIt(repeats, [&] {
      jsonObjectText([&](JsonText& w) { writeTeamPlanMembers(w, *model, plan, team); });
    });
    double jsonMs = timeIt(repeats, [&] { teamPlanToJson(*model, plan, team); });
    double svgMs = timeIt(repeats, [&] { teamPlanToSvg(*model, plan, team); });
    size_t cross = 0;
    for (const CausalLink& l : team.links) cross += l.crossStream || l.synchronises;
    double perAction = analyseMs * 1000 / plan.actions.size();
    rows.push_back({g.family, g.params, fmtCount(double(plan.actions.size())),
                    std::to_string(team.streams.size()), fmtCount(double(team.links.size())),
                    fmtCount(double(cross)), fmtMs(analyseMs), fmt(perAction, 2), fmtMs(textMs), fmtMs(jsonMs),
                    fmtMs(svgMs), fmt(team.makespan, 0)});
  }
  printTable(std::cout,
             {{"problem", false},
              {"size", false},
              {"actions", true},
              {"streams", true},
              {"links", true},
              {"waits", true},
              {"analyse ms", true},
              {"µs/action", true},
              {"text ms", true},
              {"JSON tree ms", true},
              {"SVG ms", true},
              {"makespan", true}},
             rows);
  std::cout << "\nanalyse: analysePlan (replay with access log, orderings, transitive reduction, "
               "schedule, metrics), median of at least "
            << repeats
            << " runs; waits: links that make an agent wait for another's action (between "
               "streams or into a joint action). Aim: under 10 ms for 1000 actions, "
               "µs/action about flat. text: the view as JSON text (what the server sends); JSON "
               "tree: teamPlanToJson, the text parsed into an nlohmann tree.\n";
  return failed ? 1 : 0;
}
