// gtp_bench [--quick] [--runs N]: the GTP's figures (docs/gtp.md quotes them).
#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "hatp/gtp/manipulation.hpp"
#include "hatp/gtp/motion.hpp"
#include "hatp/gtp/planner_adapter.hpp"
#include "hatp/gtp/recheck.hpp"
#include "table.hpp"

using namespace hatp;
using namespace hatp::gtp;
using Clock = std::chrono::steady_clock;

namespace {

std::string source(const std::string& relative) {
  std::ifstream in(std::filesystem::path(HATP_SOURCE_DIR) / relative, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

double ms(Clock::time_point t) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

std::string fmt(double v, int digits = 2) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << v;
  return s.str();
}

struct Sample {
  std::vector<double> times;
  int ok = 0;
  void add(double t, bool success) {
    times.push_back(t);
    ok += success;
  }
  double quantile(double q) {
    if (times.empty()) return 0;
    std::sort(times.begin(), times.end());
    return times[std::min(times.size() - 1, size_t(q * double(times.size())))];
  }
};

std::vector<std::string> row(const std::string& what, Sample& s, const std::string& unit = "ms") {
  const double k = unit == "us" ? 1000 : 1;
  return {what, std::to_string(s.ok) + "/" + std::to_string(s.times.size()),
          fmt(s.quantile(0.5) * k, unit == "us" ? 1 : 2) + " " + unit,
          fmt(s.quantile(0.9) * k, unit == "us" ? 1 : 2) + " " + unit};
}

std::unique_ptr<GeometricWorld> library() {
  return std::make_unique<GeometricWorld>(
      loadSceneFile(std::filesystem::path(HATP_SOURCE_DIR) / "examples/library/scene.json"));
}

struct Planned {
  std::shared_ptr<GeometricWorld> world;
  std::unique_ptr<PlannerAdapter> adapter;
  std::shared_ptr<const Model> model;
};

Planned load(const std::string& domain, const std::string& problem, const std::string& scene,
             AdapterOptions o) {
  Planned p;
  p.world = std::make_shared<GeometricWorld>(
      loadSceneFile(std::filesystem::path(HATP_SOURCE_DIR) / scene));
  p.adapter = std::make_unique<PlannerAdapter>(p.world, o);
  FunctionRegistry registry;
  p.adapter->registerFunctions(registry);
  ModelInput in;
  in.domainText = source(domain);
  in.states.push_back({"problem", source(problem)});
  p.model = compileModel(in, registry);
  return p;
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 20;
  bool quick = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--quick"))
      quick = true;
    else if (!std::strcmp(argv[i], "--runs") && i + 1 < argc)
      runs = std::atoi(argv[++i]);
  }
  if (quick) runs = 3;
  const std::vector<bench::Column> taskCols = {{"geometric task (library scene)", false},
                                               {"success", true},
                                               {"median", true},
                                               {"p90", true}};

  // ---------------------------------------------------------------- per task, seeds 1..runs
  std::vector<std::vector<std::string>> rows;
  {
    Sample nav, pick, place, give, make, show, reach, see;
    for (int s = 1; s <= runs; ++s) {
      auto w = library();
      const int pr2 = w->requireAgent("PR2"), h1 = w->requireAgent("H1");
      const int book = w->requireObject("book1");
      TaskOptions o;
      o.seed = uint32_t(s);
      auto t = Clock::now();
      TaskResult n = navigateTask(*w, pr2, w->requireLocation("table_side"), o);
      nav.add(ms(t), n.ok);
      applyChanges(*w, n.changes);
      t = Clock::now();
      TaskResult p = pickTask(*w, pr2, book, o);
      pick.add(ms(t), p.ok);
      t = Clock::now();
      TaskResult r = reachTask(*w, pr2, book, o);
      reach.add(ms(t), r.ok);
      if (!p.ok) continue;
      applyChanges(*w, p.changes);
      const GeometricSnapshot holding = w->snapshot();
      t = Clock::now();
      TaskResult pl = placeTask(*w, pr2, book, w->supportIndex("table1_top"), o);
      place.add(ms(t), pl.ok);
      TaskResult m = navigateTask(*w, pr2, w->requireLocation("member_side"), o);
      applyChanges(*w, m.changes);
      t = Clock::now();
      TaskResult g = giveTask(*w, pr2, book, h1, o);
      give.add(ms(t), g.ok);
      t = Clock::now();
      TaskResult sh = showTask(*w, pr2, book, h1, o);
      show.add(ms(t), sh.ok);
      t = Clock::now();
      VisibilityResult v = canSee(*w, h1, w->requireObject("book2"));
      see.add(ms(t), true);
      (void)v;
      w->restore(holding);
      TaskResult d = navigateTask(*w, pr2, w->requireLocation("desk_side"), o);
      applyChanges(*w, d.changes);
      t = Clock::now();
      TaskResult mk = makeAccessibleTask(*w, pr2, book, h1, w->supportIndex("desk_top"), o);
      make.add(ms(t), mk.ok);
    }
    rows.push_back(row("navigate entrance -> table_side", nav));
    rows.push_back(row("pick book1 (IK, 2 arm motions)", pick));
    rows.push_back(row("reach book1 (IK only)", reach));
    rows.push_back(row("place book1 on table1", place));
    rows.push_back(row("give book1 to H1 (member_side region)", give));
    rows.push_back(row("show book1 to H1", show));
    rows.push_back(row("makeAccessible book1 on the desk for H1", make));
    rows.push_back(row("canSee H1 -> book2", see, "us"));
  }

  // ---------------------------------------------------------------- 7-DOF RRTConnect in clutter
  {
    nlohmann::json scene = nlohmann::json::parse(source("examples/library/scene.json"));
    // Clutter around the robot's right arm at the table: posts and a shelf board.
    auto& furniture = scene["furniture"];
    auto box = [&](const std::string& n, double sx, double sy, double sz, double x, double y,
                   double z) {
      furniture.push_back({{"name", n},
                           {"shape", {{"type", "box"}, {"size", {sx, sy, sz}}}},
                           {"pose", {{"xyz", {x, y, z}}}}});
    };
    box("board", 0.6, 0.3, 0.02, 2.1, -1.35, 1.32);
    box("post1", 0.05, 0.05, 0.6, 1.85, -1.3, 1.05);
    box("post2", 0.05, 0.05, 0.6, 2.7, -1.3, 1.05);
    box("crate", 0.25, 0.25, 0.25, 2.75, -1.5, 0.875);
    SceneLoadOptions lo;
    lo.baseDir = std::filesystem::path(HATP_SOURCE_DIR) / "examples/library";
    GeometricWorld w(parseScene(scene, lo));
    const int pr2 = w.requireAgent("PR2");
    const Pose2 side = *w.locations()[size_t(w.requireLocation("table_side"))].pose;
    w.setBase(pr2, side);
    // The goal: the pre-grasp configuration of book1 found in the uncluttered library.
    Eigen::VectorXd goal;
    {
      auto plain = library();
      plain->setBase(pr2, side);
      TaskResult pick = pickTask(*plain, pr2, plain->requireObject("book1"));
      if (pick.ok) goal = pick.motions[0].waypoints.back();
    }
    Sample rrt;
    const Eigen::VectorXd carry = chainJoints(w, pr2, 0);
    if (goal.size() && armStateValid(w, pr2, 0, goal)) {
      for (int s = 1; s <= std::max(runs, 10); ++s) {
        ArmMotionOptions mo;
        mo.seed = uint32_t(s);
        mo.timeLimit = 1.0;
        mo.tryDirect = false;  // RRTConnect every time, not the straight segment
        auto t = Clock::now();
        ArmMotionResult r = planArmMotion(w, pr2, 0, carry, goal, mo);
        rrt.add(ms(t), r.ok);
      }
    } else {
      std::string why;
      std::cerr << "7-DOF benchmark: goal " << goal.size() << " valid "
                << (goal.size() && armStateValid(w, pr2, 0, goal, -1, &why)) << " " << why
                << " direct " << (goal.size() && armSegmentValid(w, pr2, 0, carry, goal)) << "\n";
    }
    rows.push_back(row("7-DOF RRTConnect in clutter (+simplify)", rrt));
  }
  std::cout << "## Geometric tasks (" << runs << " seeds)\n\n";
  bench::printTable(std::cout, taskCols, rows);

  // ---------------------------------------------------------------- scenarios, strategies
  struct Scenario {
    std::string name, domain, problem, scene, goal, extra;
  };
  std::vector<Scenario> scenarios = {
      {"library: hand book1 to H1", "examples/library/library.hatp",
       "examples/library/problem.hatp", "examples/library/scene.json", "BringBook(book1, H1)", ""},
      {"library: book2 out of reach (librarian)", "examples/library/library.hatp",
       "examples/library/problem.hatp", "examples/library/scene.json", "BringBook(book2, H1)", ""},
      {"geonav: blocked corridor (optimal)", "examples/geonav/geonav.hatp",
       "examples/geonav/problem.hatp", "examples/geonav/scene.json", "Reach(L3)", "optimal"},
  };
  std::vector<std::vector<std::string>> srows;
  double cachedUs = -1;
  for (const auto& sc : scenarios)
    for (int strategy : {1, 2}) {
      AdapterOptions o;
      o.strategy = strategy;
      o.alternatives = 3;
      Planned p = load(sc.domain, sc.problem, sc.scene, o);
      State state(*p.model);
      SearchOptions so;
      so.mode = sc.extra == "optimal" ? SearchMode::Optimal : SearchMode::First;
      auto t = Clock::now();
      SearchResult r =
          planWithGeometry(*p.model, state, compileGoal(*p.model, sc.goal), so, *p.adapter);
      const double total = ms(t);
      const AdapterStats st = p.adapter->stats();
      // The same search again: every query from the cache.
      p.adapter->resetStats();
      State again(*p.model);
      t = Clock::now();
      planWithGeometry(*p.model, again, compileGoal(*p.model, sc.goal), so, *p.adapter);
      const double cachedPlan = ms(t);
      const AdapterStats st2 = p.adapter->stats();
      if (st2.calls && cachedUs < 0) cachedUs = cachedPlan * 1000 / double(st2.calls);
      srows.push_back({sc.name, std::to_string(strategy), r.plan ? "yes" : "no",
                       std::to_string(r.plan ? r.plan->actions.size() : 0),
                       std::to_string(st.calls), std::to_string(st.computed),
                       std::to_string(r.stats.backtracks), std::to_string(st.repairs),
                       fmt(total, 1), fmt(st.geometrySeconds * 1000, 1), fmt(cachedPlan, 2)});
    }
  std::cout << "\n## Scenarios: whole-plan geometric validation, strategies 1 vs 2 (k = 3)\n\n";
  bench::printTable(std::cout,
                    {{"scenario", false},
                     {"strategy", true},
                     {"plan", false},
                     {"actions", true},
                     {"geometric calls", true},
                     {"computed", true},
                     {"planner backtracks", true},
                     {"GTP repairs", true},
                     {"total ms", true},
                     {"geometry ms", true},
                     {"again, cached ms", true}},
                    srows);

  // ---------------------------------------------------------------- live updates
  {
    std::vector<std::vector<std::string>> lrows;
    // Point clouds: a simulated depth sensor in the library (rays to the walls of a 9 x 6 m
    // room and its furniture tops), 20k points per cloud, inserted with ray casting.
    {
      auto w = library();
      Rng rng(7);
      const int clouds = quick ? 2 : 10;
      double seconds = 0;
      size_t points = 0;
      for (int c = 0; c < clouds; ++c) {
        std::vector<float> xyz;
        const Eigen::Vector3d origin(rng.uniform(0, 6), rng.uniform(-2, 2), 1.2);
        for (int i = 0; i < 20000; ++i) {
          // A point on the room's walls or floor, up to 4 m away.
          Eigen::Vector3d d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.6, 0.2));
          d.normalize();
          const double t = rng.uniform(0.5, 4.0);
          Eigen::Vector3d p = origin + t * d;
          if (p.z() < 0) p.z() = 0;
          if (!w->occupancyLimits().contains(p)) continue;  // a sensor driver crops to the map
          xyz.insert(xyz.end(), {float(p.x()), float(p.y()), float(p.z())});
        }
        const std::string wire = encodePointsBase64(xyz);
        auto t = Clock::now();
        std::vector<float> decoded = decodePointsBase64(wire);
        OccupancyMap::validatePointCloud(decoded, origin, w->occupancyLimits());
        w->occupancy().insertPointCloud(std::span<const float>(decoded), origin);
        seconds += ms(t) / 1000;
        points += decoded.size() / 3;
      }
      lrows.push_back(
          {"point cloud insertion (20k points, 0.05 m, rays up to 4 m; decode + "
           "validate + ray casting)",
           fmt(double(points) / seconds / 1000, 1) + "k points/s",
           fmt(seconds * 1000 / clouds, 1) + " ms per cloud"});
      auto t = Clock::now();
      const std::string snap = w->occupancy().serialize();
      const double ser = ms(t);
      t = Clock::now();
      auto back = OccupancyMap::deserialize(snap);
      const double de = ms(t);
      lrows.push_back({"octree snapshot (" + std::to_string(w->occupancy().occupiedCount()) +
                           " occupied leaves, full stream " + fmt(snap.size() / 1024.0, 0) +
                           " KiB)",
                       fmt(ser, 2) + " ms write", fmt(de, 2) + " ms read"});
    }
    // Geonav: the plan through the north corridor, a cloud closing it, re-check, replan.
    {
      Sample recheck, replan;
      int broken = 0, south = 0;
      const int n = quick ? 3 : 20;
      for (int s = 1; s <= n; ++s) {
        AdapterOptions o;
        o.task.seed = uint32_t(s);
        Planned p = load("examples/geonav/geonav.hatp", "examples/geonav/problem.hatp",
                         "examples/geonav/scene.json", o);
        // The corridor open (the scene's obstacle forgotten).
        p.world->occupancy().clearBox(
            Eigen::AlignedBox3d(Eigen::Vector3d(5.4, 0.9, -0.1), Eigen::Vector3d(6.1, 3.6, 1.6)));
        State state(*p.model);
        SearchOptions so;
        so.mode = SearchMode::Optimal;
        SearchResult r =
            planWithGeometry(*p.model, state, compileGoal(*p.model, "Reach(L3)"), so, *p.adapter);
        if (!r.plan) continue;
        StoredPlan stored = p.adapter->storedPlan(*r.plan);
        std::vector<float> xyz;
        for (double y = 1.0; y <= 3.4; y += 0.05)
          for (double z = 0.0; z <= 1.5; z += 0.05)
            xyz.insert(xyz.end(), {5.6f, float(y), float(z)});
        OccupancyChange c = p.world->occupancy().insertPointCloud(std::span<const float>(xyz),
                                                                  Eigen::Vector3d(4, 2.3, 1.2));
        auto t = Clock::now();
        RecheckReport rep = recheckPlan(*p.world, stored, ChangedRegion::fromOccupancy(c));
        recheck.add(ms(t), true);
        broken += !rep.ok();
        t = Clock::now();
        State again(*p.model);
        SearchResult r2 =
            planWithGeometry(*p.model, again, compileGoal(*p.model, "Reach(L3)"), so, *p.adapter);
        replan.add(ms(t), r2.plan.has_value());
        if (r2.plan) {
          bool s2 = false;
          for (const auto& st : p.adapter->storedPlan(*r2.plan).steps)
            for (const auto& b : st.task.basePath) s2 = s2 || b.y < -2.0;
          south += s2;
        }
      }
      lrows.push_back({"geonav: re-check of the stored plan after a cloud closes the corridor (" +
                           std::to_string(broken) + "/" + std::to_string(recheck.times.size()) +
                           " broken)",
                       fmt(recheck.quantile(0.5), 2) + " ms median",
                       fmt(recheck.quantile(0.99), 2) + " ms p99"});
      lrows.push_back({"geonav: replan after the blocking update (" + std::to_string(replan.ok) +
                           "/" + std::to_string(replan.times.size()) + " plans, " +
                           std::to_string(south) + " south of the warehouse)",
                       fmt(replan.quantile(0.5), 2) + " ms median",
                       fmt(replan.quantile(0.99), 2) + " ms p99"});
    }
    std::cout << "\n## Live updates\n\n";
    bench::printTable(std::cout, {{"what", false}, {"rate / median", true}, {"per / p99", true}},
                      lrows);
  }

  // ---------------------------------------------------------------- one cached query
  {
    AdapterOptions o;
    Planned p = load("examples/library/library.hatp", "examples/library/problem.hatp",
                     "examples/library/scene.json", o);
    State state(*p.model);
    p.adapter->bind(*p.model);
    const Value args[3] = {Value(p.model->findEntity("PR2")),
                           Value(p.model->findEntity("entrance")),
                           Value(p.model->findEntity("table_side"))};
    FunctionCall call{*p.model, state, std::span<const Value>(args, 3), 0};
    p.adapter->evaluate(Predicate::Navigate, call);  // computes
    Sample cached;
    const int n = quick ? 1000 : 100000;
    auto t = Clock::now();
    for (int i = 0; i < n; ++i) p.adapter->evaluate(Predicate::Navigate, call);
    cached.add(ms(t) / n, true);
    std::cout << "\n## Cached query\n\n";
    bench::printTable(
        std::cout, {{"query", false}, {"per call", true}},
        {{"canNavigate(PR2, entrance, table_side), cached",
          fmt(cached.quantile(0.5) * 1000, 2) + " us"},
         {"re-planning the first scenario, all from the cache: per geometric call, search included",
          fmt(cachedUs, 2) + " us"}});
  }
  return 0;
}
