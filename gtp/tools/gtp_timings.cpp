// Median timings of the GTP's basic queries on the library scene (the numbers in
// gtp/README.md). Build in Release and run: build-release/gtp/gtp_timings [runs]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include "hatp/gtp/planner.hpp"

using namespace hatp::gtp;
using Clock = std::chrono::steady_clock;

namespace {

struct Stats {
  double median = 0, p90 = 0;
};

Stats stats(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  Stats s;
  if (v.empty()) return s;
  s.median = v[v.size() / 2];
  s.p90 = v[std::min(v.size() - 1, v.size() * 9 / 10)];
  return s;
}

// Seconds per call: `runs` samples, each the mean of `batch` calls.
std::vector<double> sample(int runs, int batch, const std::function<void()>& f) {
  std::vector<double> out;
  for (int r = 0; r < runs; ++r) {
    auto t = Clock::now();
    for (int i = 0; i < batch; ++i) f();
    out.push_back(std::chrono::duration<double>(Clock::now() - t).count() / batch);
  }
  return out;
}

void row(const char* what, const Stats& s, const std::string& note = "") {
  auto fmt = [](double sec) {
    char b[32];
    if (sec < 1e-3)
      std::snprintf(b, sizeof b, "%.1f us", sec * 1e6);
    else
      std::snprintf(b, sizeof b, "%.2f ms", sec * 1e3);
    return std::string(b);
  };
  std::printf("| %-44s | %10s | %10s | %s\n", what, fmt(s.median).c_str(), fmt(s.p90).c_str(),
              note.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  const int runs = argc > 1 ? std::atoi(argv[1]) : 50;
  auto gtp = GeometricPlanner::fromFile(std::string(HATP_GTP_DIR) + "/scenes/library.json");
  GeometricWorld& w = gtp->world();
  const int pr2 = w.requireAgent("PR2");
  std::printf("| %-44s | %10s | %10s | notes\n", "query (library scene)", "median", "p90");
  std::printf("|%s|%s|%s|------\n", std::string(46, '-').c_str(), std::string(12, '-').c_str(),
              std::string(12, '-').c_str());

  // Collision checks of the whole robot, collision-free, so every body is checked: in the open,
  // and with the arm stretched 1 cm above the table (every arm link's bounds overlap the table).
  const std::string bodies = std::to_string(w.agent(pr2).bodies.size()) + " bodies";
  if (w.agentInCollision(pr2)) std::printf("unexpected collision at the entrance\n");
  row("PR2 collision check, open space",
      stats(sample(runs, 200, [&] { (void)w.agentInCollision(pr2); })), bodies + ", self + world");
  w.setBase(pr2, Pose2{2.75, -0.75, -1.5708});
  w.setJoint(pr2, "torso_lift_joint", 0.075);
  {
    CollisionReport r;
    if (w.agentInCollision(pr2, &r))
      std::printf("unexpected collision: %s\n", w.collision().describe(r).c_str());
  }
  row("PR2 collision check, arm 1 cm above a table",
      stats(sample(runs, 200, [&] { (void)w.agentInCollision(pr2); })), bodies + ", self + world");
  w.setJoint(pr2, "torso_lift_joint", 0.06);  // 0.5 cm into the table top
  if (!w.agentInCollision(pr2)) std::printf("missed collision with the table\n");
  w.setJoint(pr2, "torso_lift_joint", 0.075);
  {
    CollisionQuery q;
    q.self = false;
    row("PR2 collision check, same, world only",
        stats(sample(runs, 200, [&] { (void)w.agentInCollision(pr2, nullptr, q); })));
  }
  // Against a dense occupancy map: 10k voxels of 5 cm spread around the robot.
  {
    auto original = w.sharedOccupancy();
    auto map = std::make_shared<OccupancyMap>(0.05);
    Rng rng(1);
    int n = 0;
    while (map->occupiedCount() < 10000 && n < 40000) {
      Eigen::Vector3d p(rng.uniform(0.5, 4.5), rng.uniform(-2.5, 0.5), rng.uniform(0, 1.5));
      map->setVoxel(p, true);
      ++n;
    }
    auto t = Clock::now();
    w.setOccupancy(map);  // builds the voxel compound
    double rebuild = std::chrono::duration<double>(Clock::now() - t).count();
    row("PR2 collision check, 10k-voxel map",
        stats(sample(runs, 50, [&] { (void)w.agentInCollision(pr2); })),
        std::to_string(w.collision().occupancyBoxCount()) + " voxel boxes");
    row("rebuild voxel compound (10k voxels)", Stats{rebuild, rebuild}, "once per map change");
    w.setOccupancy(original);
  }
  w.setBase(pr2, Pose2{0, 0, 0});
  w.setJoint(pr2, "torso_lift_joint", 0.1);

  // IK: reachable targets (FK of random configurations), pose targets, from the current arm.
  {
    const Agent& a = w.agent(pr2);
    const KinematicChain& arm = a.effectors[0].chain;
    Rng rng(3);
    std::vector<double> times;
    int ok = 0;
    for (int r = 0; r < runs; ++r) {
      Eigen::VectorXd q(Eigen::Index(arm.dof()));
      for (Eigen::Index i = 0; i < q.size(); ++i)
        q[i] = rng.uniform(arm.lower()[i], arm.upper()[i]);
      Eigen::Isometry3d target = arm.forward(q);
      IkOptions o;
      o.seed = uint64_t(r + 1);
      auto t = Clock::now();
      IkResult res = solveIk(arm, target, arm.extract(a.joints), o);
      times.push_back(std::chrono::duration<double>(Clock::now() - t).count());
      ok += res.ok;
    }
    row("IK 7-DOF pose target (reachable)", stats(times),
        std::to_string(ok) + "/" + std::to_string(runs) + " solved");
    Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
    // Behind on the left, within the reach bound: the shoulder pan limits forbid it.
    far.translation() = Eigen::Vector3d(-0.6, 0.5, 0);
    times.clear();
    for (int r = 0; r < runs; ++r) {
      IkOptions o;
      o.seed = uint64_t(r + 1);
      auto t = Clock::now();
      if (solveIk(arm, far, arm.extract(a.joints), o).ok) std::printf("unexpected IK success\n");
      times.push_back(std::chrono::duration<double>(Clock::now() - t).count());
    }
    row("IK 7-DOF unreachable target (31 attempts)", stats(times));
    std::vector<double> reach;
    int reachOk = 0;
    Eigen::Isometry3d grasp = Eigen::Isometry3d::Identity();
    grasp.translation() = Eigen::Vector3d(0.7, -0.25, 0.9);
    for (int r = 0; r < runs; ++r) {
      IkOptions o;
      o.seed = uint64_t(r + 1);
      auto t = Clock::now();
      reachOk += gtp->reach("PR2", "right_hand", grasp, o).ok();
      reach.push_back(std::chrono::duration<double>(Clock::now() - t).count());
    }
    row("reach: IK + collision-checked solution", stats(reach),
        std::to_string(reachOk) + "/" + std::to_string(runs) + " solved");
  }

  // Navigation queries from the entrance, one seed per run.
  for (const char* goal : {"table_side", "shelf_front", "reading_area"}) {
    std::vector<double> total, plan, simp;
    int ok = 0;
    for (int r = 0; r < runs; ++r) {
      NavigateOptions o;
      o.seed = uint32_t(r + 1);
      auto t = Clock::now();
      NavigateResult res = gtp->navigate("PR2", goal, o);
      total.push_back(std::chrono::duration<double>(Clock::now() - t).count());
      plan.push_back(res.planningSeconds);
      simp.push_back(res.simplifySeconds);
      ok += res.ok;
    }
    char note[128];
    std::snprintf(note, sizeof note, "%d/%d ok; planning %.2f ms + simplify %.2f ms (medians)", ok,
                  runs, stats(plan).median * 1e3, stats(simp).median * 1e3);
    row((std::string("navigate PR2 entrance -> ") + goal).c_str(), stats(total), note);
  }

  // Visibility.
  row("canSee H1 -> book1 (9 rays, Bullet + OctoMap)",
      stats(sample(runs, 100, [&] { (void)gtp->canSee("H1", "book1"); })));
  row("snapshot + restore", stats(sample(runs, 100, [&] { w.restore(w.snapshot()); })));
  return 0;
}
