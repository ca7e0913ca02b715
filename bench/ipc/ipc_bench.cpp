// hatp_ipc_bench: the IPC 2020 total-order track (or a subset) planned problem by problem, each
// in a child process with a time and a memory limit; every plan is verified by the project's
// verifier (the IPC plan text read back); per domain: solved, failed, timed out, median time
// and the IPC agile score; one CSV line per problem.
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include "hatp/hddl.hpp"
#include "hatp/hddl_verify.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/search.hpp"
#include "hatp/verify.hpp"

namespace fs = std::filesystem;

namespace {

struct Problem {
  std::string domainName;  // the folder
  fs::path domainFile, problemFile;
};

struct Outcome {
  std::string status = "crashed";  // solved, no_plan, invalid, error, timeout, memory, crashed
  double ms = -1;                  // the planner's CPU time: reading, translating and searching
  double searchMs = -1;            // the search alone
  double wallMs = -1;              // the child process, start to exit (verification included)
  double verifyMs = -1;
  long peakKb = -1;  // the child's peak resident memory
  long actions = -1;
  unsigned long long nodes = 0;
  std::string counters;  // the search's prune counters, "loop/ancestor/cache/restarts/goal/failed"
  std::string message;
};

struct Config {
  int64_t limitMs = 10000;
  int64_t memoryMb = 4096;
  bool loopCheck = true;
  bool ancestors = true;
  uint32_t failureCache = 1u << 20;
  bool indexedBindings = true;
  bool deferBindings = true;
  bool goalPrune = true;
  bool failedTasks = true;
  bool tailCallsNest = false;  // the HDDL default
  uint32_t depthLimit = 100000;
  int64_t restartNodes = -1;  // -1: the HDDL default
  uint64_t nodeLimit = 0;     // 0: none
  std::string planDir;        // when set, each plan's IPC text is written there
  hatp::HddlOptions hddl;     // the compile-time transformations (--transform)
};

std::string readFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool isDomainFile(const fs::path& p) {
  std::string n = p.filename().string();
  return n == "domain.hddl" || (n.size() > 12 && n.ends_with("-domain.hddl"));
}

std::vector<Problem> listProblems(const fs::path& root, const std::vector<std::string>& only) {
  std::vector<Problem> out;
  std::vector<fs::path> dirs;
  for (const auto& e : fs::directory_iterator(root))
    if (e.is_directory()) dirs.push_back(e.path());
  std::sort(dirs.begin(), dirs.end());
  for (const auto& dir : dirs) {
    std::string name = dir.filename().string();
    if (!only.empty() && std::find(only.begin(), only.end(), name) == only.end()) continue;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir)) {
      const fs::path& p = e.path();
      std::string ext = p.extension().string();
      if (e.is_regular_file() && (ext == ".hddl" || ext == ".pddl") && !isDomainFile(p))
        files.push_back(p);
    }
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
      fs::path domain = dir / "domain.hddl";
      if (!fs::exists(domain)) domain = dir / (f.stem().string() + "-domain.hddl");
      if (!fs::exists(domain)) continue;
      out.push_back({name, domain, f});
    }
  }
  return out;
}

// ------------------------------------------------------------------ the child

// `DIR/domain-folder/problem.plan`, so that two runs' plans compare with `diff -r`.
void writePlan(const fs::path& dir, const Problem& p, const std::string& ipc) {
  fs::path folder = dir / p.problemFile.parent_path().filename();
  std::error_code ec;
  fs::create_directories(folder, ec);
  std::ofstream(folder / (p.problemFile.stem().string() + ".plan"), std::ios::binary) << ipc;
}

// Runs one problem and writes one line to `fd`:
// "status\tms\tsearch_ms\tverify_ms\tactions\tnodes\tcounters\tmessage".
[[noreturn]] void child(const Problem& p, const Config& c, int fd) {
  rlimit mem{static_cast<rlim_t>(c.memoryMb) << 20, static_cast<rlim_t>(c.memoryMb) << 20};
  setrlimit(RLIMIT_AS, &mem);
  // The limit is on CPU time (SIGXCPU ends the child): the machine may be shared, and a wall
  // clock limit would measure the other jobs.
  // The hard limit leaves room for the verification, which is not the planner's time: the soft
  // limit is raised to it once the plan is written (the parent's wall-clock backstop stays).
  rlim_t cpu = static_cast<rlim_t>((c.limitMs + 999) / 1000);
  rlim_t verifyCpu = cpu * 60 + 60;
  rlimit cpuLimit{cpu, verifyCpu};
  setrlimit(RLIMIT_CPU, &cpuLimit);
  auto start = std::chrono::steady_clock::now();
  std::string status, message;
  double searchMs = -1, plannerMs = -1, verifyMs = -1;
  long actions = -1;
  unsigned long long nodes = 0;
  std::string counters = "-";
  auto since = [](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
  };
  auto cpuMs = [] {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) / 1e6;
  };
  const double cpuStart = cpuMs();
  try {
    hatp::HddlInput in;
    in.domainName = p.domainFile.string();
    in.domainText = readFile(p.domainFile);
    in.problemName = p.problemFile.string();
    in.problemText = readFile(p.problemFile);
    hatp::HddlProblem problem = hatp::compileHddl(in, hatp::FunctionRegistry(), c.hddl);
    hatp::State state(*problem.model);
    hatp::SearchOptions o;
    hatp::applyHddlSearchDefaults(o);
    // No wall-clock limit: RLIMIT_CPU is the limit (the parent has a generous backstop).
    o.depthLimit = c.depthLimit;
    o.loopCheck = c.loopCheck;
    o.pruneRepeatedAncestors = c.ancestors;
    o.failureCacheEntries = c.failureCache;
    o.indexedBindings = c.indexedBindings;
    o.deferBindings = c.deferBindings;
    o.pruneUnreachableGoal = c.goalPrune;
    o.pruneFailedTasks = c.failedTasks;
    o.tailCallsNest = c.tailCallsNest;
    if (c.restartNodes >= 0) o.restartNodes = static_cast<uint32_t>(c.restartNodes);
    if (c.nodeLimit > 0) o.nodeLimit = c.nodeLimit;
    hatp::SearchResult r = hatp::search(*problem.model, state, problem.goal, o);
    searchMs = r.stats.milliseconds;
    nodes = r.stats.nodes;
    counters = std::to_string(r.stats.loopPrunes) + "/" + std::to_string(r.stats.ancestorPrunes) +
               "/" + std::to_string(r.stats.cacheHits) + "/" + std::to_string(r.stats.restarts) +
               "/" + std::to_string(r.stats.goalPrunes) + "/" +
               std::to_string(r.stats.failedTaskPrunes);
    if (r.plan) {
      // The plan as the community reads it, checked by the project's verifier.
      std::string ipc = hatp::planToIpc(*problem.model, *r.plan);
      plannerMs = cpuMs() - cpuStart;
      if (!c.planDir.empty()) writePlan(c.planDir, p, ipc);
      // Verifying is not planning (the IPC verifies plans apart): the plan counts if it was
      // written within the limit; the verifier gets the rest of the hard limit.
      rlimit verifyLimit{verifyCpu, verifyCpu};
      setrlimit(RLIMIT_CPU, &verifyLimit);
      auto verifyStart = std::chrono::steady_clock::now();
      hatp::VerifyResult v = hatp::verifyIpcPlan(*problem.model, problem.goal, ipc);
      verifyMs = since(verifyStart);
      actions = static_cast<long>(v.actions);
      status = !v.valid                                     ? "invalid"
               : plannerMs > static_cast<double>(c.limitMs) ? "timeout"
                                                            : "solved";
      message = v.valid ? std::string(hatp::statusName(r.status)) : v.violation;
    } else if (r.status == hatp::PlanStatus::LimitNoPlan) {
      status = "timeout";
      message = std::string(r.stats.depthBoundHit ? "depth bound" : "search limit") +
                ", nesting reached " + std::to_string(r.stats.maxDepth) + ", " +
                std::to_string(r.stats.backtracks) + " backtracks";
    } else if (r.status == hatp::PlanStatus::Error) {
      status = "error";
      message = r.error;
    } else {
      status = "no_plan";
    }
  } catch (const hatp::DiagnosticError& e) {
    status = "error";
    message = e.what();
    for (const auto& d : e.diagnostics())
      if (d.severity == hatp::Severity::Error) {
        message = d.format();
        break;
      }
  } catch (const std::bad_alloc&) {
    status = "memory";
  } catch (const std::exception& e) {
    status = "error";
    message = e.what();
  }
  for (char& ch : message)
    if (ch == '\t' || ch == '\n') ch = ' ';
  if (message.size() > 300) message.resize(300);
  if (plannerMs < 0) plannerMs = cpuMs() - cpuStart;
  (void)start;
  std::string line = status + "\t" + std::to_string(plannerMs) + "\t" + std::to_string(searchMs) +
                     "\t" + std::to_string(verifyMs) + "\t" + std::to_string(actions) + "\t" +
                     std::to_string(nodes) + "\t" + counters + "\t" + message + "\n";
  ssize_t ignored = write(fd, line.data(), line.size());
  (void)ignored;
  _exit(0);
}

// ------------------------------------------------------------------ the parent

struct Running {
  pid_t pid;
  int fd;
  size_t index;
  std::chrono::steady_clock::time_point start;
  std::string output;
};

Outcome finish(Running& r, int waitStatus, bool killed, double wallMs, long peakKb) {
  Outcome o;
  o.wallMs = wallMs;
  o.peakKb = peakKb;
  std::istringstream in(r.output);
  std::string status, ms, searchMs, verifyMs, actions, nodes, counters, message;
  if (std::getline(in, status, '\t') && std::getline(in, ms, '\t') &&
      std::getline(in, searchMs, '\t') && std::getline(in, verifyMs, '\t') &&
      std::getline(in, actions, '\t') && std::getline(in, nodes, '\t') &&
      std::getline(in, counters, '\t')) {
    std::getline(in, message);
    o.status = status;
    o.ms = std::stod(ms);
    o.searchMs = std::stod(searchMs);
    o.verifyMs = std::stod(verifyMs);
    o.actions = std::stol(actions);
    o.nodes = std::stoull(nodes);
    o.counters = counters;
    o.message = message;
  } else if (killed) {
    o.status = "timeout";
    o.message = "killed after the limit";
  } else if (WIFSIGNALED(waitStatus)) {
    int sig = WTERMSIG(waitStatus);
    o.status = sig == SIGXCPU ? "timeout" : "crashed";
    o.message = std::string("signal ") + strsignal(sig);
  } else {
    // Out of memory mostly ends here: the allocator fails where no handler can report.
    o.status = "memory";
    o.message = "no result (exit status " + std::to_string(WEXITSTATUS(waitStatus)) + ")";
  }
  if (o.ms < 0) o.ms = wallMs;
  return o;
}

// The child runs as a fresh process (this program again), so that nothing of the parent's
// memory is copied on write into its measured time.
std::vector<std::string> childArgs(const Problem& p, const Config& c) {
  std::vector<std::string> args = {
      "--child-domain",
      p.domainFile.string(),
      "--child-problem",
      p.problemFile.string(),
      "--limit-ms",
      std::to_string(c.limitMs),
      "--memory-mb",
      std::to_string(c.memoryMb),
      "--failure-cache",
      std::to_string(c.failureCache),
      "--depth-limit",
      std::to_string(c.depthLimit),
      c.loopCheck ? "--loop-check=1" : "--loop-check=0",
      c.ancestors ? "--ancestor-pruning=1" : "--ancestor-pruning=0",
      c.indexedBindings ? "--indexed-bindings=1" : "--indexed-bindings=0",
      c.deferBindings ? "--defer-bindings=1" : "--defer-bindings=0",
      c.goalPrune ? "--goal-prune=1" : "--goal-prune=0",
      c.failedTasks ? "--failed-tasks=1" : "--failed-tasks=0",
      c.tailCallsNest ? "--tail-calls-nest=1" : "--tail-calls-nest=0",
      "--restart-nodes",
      std::to_string(c.restartNodes),
      "--node-limit",
      std::to_string(c.nodeLimit),
      "--transform",
      hatp::hddlTransformsText(c.hddl)};
  if (!c.planDir.empty()) args.insert(args.end(), {"--plan-dir", c.planDir});
  return args;
}

std::vector<Outcome> runAll(const std::vector<Problem>& problems, const Config& c, int jobs,
                            bool progress) {
  std::vector<Outcome> out(problems.size());
  std::vector<Running> running;
  size_t next = 0, done = 0;
  const auto grace = std::chrono::milliseconds(c.limitMs * 60 + 10000);
  while (done < problems.size()) {
    while (next < problems.size() && static_cast<int>(running.size()) < jobs) {
      int fds[2];
      if (pipe(fds) != 0) throw std::runtime_error("pipe failed");
      std::cout.flush();
      pid_t pid = fork();
      if (pid < 0) throw std::runtime_error("fork failed");
      if (pid == 0) {
        close(fds[0]);
        dup2(fds[1], 1);
        std::vector<std::string> args = childArgs(problems[next], c);
        std::vector<char*> argv;
        std::string self = "hatp_ipc_bench";
        argv.push_back(self.data());
        for (auto& a : args) argv.push_back(a.data());
        argv.push_back(nullptr);
        // The verifier recurses along the plan's tree (Towers: one level per move of the
        // largest rings); the child's main stack is sized at exec from RLIMIT_STACK.
        rlimit stack{rlim_t(1) << 30, rlim_t(1) << 30};
        setrlimit(RLIMIT_STACK, &stack);
        execv("/proc/self/exe", argv.data());
        _exit(127);
      }
      close(fds[1]);
      running.push_back({pid, fds[0], next, std::chrono::steady_clock::now(), {}});
      ++next;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    for (size_t i = 0; i < running.size();) {
      Running& r = running[i];
      int st = 0;
      rusage usage{};
      pid_t w = wait4(r.pid, &st, WNOHANG, &usage);
      auto now = std::chrono::steady_clock::now();
      bool killed = false;
      if (w == 0 && now - r.start > grace) {
        kill(r.pid, SIGKILL);
        wait4(r.pid, &st, 0, &usage);
        killed = true;
        w = r.pid;
      }
      if (w != r.pid) {
        ++i;
        continue;
      }
      double ms = std::chrono::duration<double, std::milli>(now - r.start).count();
      char buf[4096];
      ssize_t n;
      while ((n = read(r.fd, buf, sizeof buf)) > 0) r.output.append(buf, static_cast<size_t>(n));
      close(r.fd);
      out[r.index] = finish(r, st, killed, ms, usage.ru_maxrss);
      // A plan found after the limit does not count.
      if (out[r.index].status == "solved" && out[r.index].ms > static_cast<double>(c.limitMs)) {
        out[r.index].status = "timeout";
        out[r.index].message = "plan after the limit";
      }
      ++done;
      if (progress) {
        const Outcome& o = out[r.index];
        std::fprintf(stderr, "[%zu/%zu] %s/%s: %s %.1f ms %s\n", done, problems.size(),
                     problems[r.index].domainName.c_str(),
                     problems[r.index].problemFile.filename().c_str(), o.status.c_str(), o.ms,
                     o.message.c_str());
      }
      running.erase(running.begin() + static_cast<std::ptrdiff_t>(i));
    }
  }
  return out;
}

// IPC 2020 agile score of one problem: 1 within 1 s, then 1 - log t / log limit, 0 unsolved.
double agileScore(const Outcome& o, double limitMs) {
  if (o.status != "solved") return 0;
  double t = o.ms / 1000.0, limit = limitMs / 1000.0;
  if (t <= 1) return 1;
  if (limit <= 1) return 0;
  return std::max(0.0, 1 - std::log(t) / std::log(limit));
}

std::string csvField(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char ch : s) q += ch == '"' ? std::string("\"\"") : std::string(1, ch);
  return q + "\"";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hatp_ipc_bench: the IPC 2020 total-order HTN track, planned and verified"};
  std::string root;
  if (const char* env = std::getenv("HATP_IPC2020_DIR")) root = env;
#ifdef HATP_SOURCE_DIR
  if (root.empty())
    root = std::string(HATP_SOURCE_DIR) + "/../shared/benchmarks/ipc2020-total-order";
#endif
  std::vector<std::string> domains;
  Config c;
  int jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  int perDomain = 0;
  std::string csv;
  bool progress = false, noLoop = false, noAncestors = false, noIndex = false;
  std::string childDomain, childProblem;
  app.add_option("--child-domain", childDomain)->group("");
  app.add_option("--child-problem", childProblem)->group("");
  app.add_option("--loop-check", c.loopCheck)->group("");
  app.add_option("--ancestor-pruning", c.ancestors)->group("");
  app.add_option("--indexed-bindings", c.indexedBindings)->group("");
  app.add_option("--defer-bindings", c.deferBindings)->group("");
  app.add_option("--goal-prune", c.goalPrune)->group("");
  app.add_option("--failed-tasks", c.failedTasks)->group("");
  app.add_option("--tail-calls-nest", c.tailCallsNest)->group("");
  app.add_option("--root", root, "folder of the domains (default: HATP_IPC2020_DIR or ../shared)");
  app.add_option("--domain", domains, "only these domains (folder names); repeatable");
  app.add_option("--problems-per-domain", perDomain, "only the first N problems of each domain");
  app.add_option("--limit-ms", c.limitMs, "time limit per problem (wall clock)");
  app.add_option("--memory-mb", c.memoryMb, "address-space limit per problem");
  app.add_option("--jobs,-j", jobs, "problems run at once (default: the core count)");
  app.add_option("--csv", csv, "write one line per problem to this file");
  app.add_option("--failure-cache", c.failureCache, "failure cache entries (0: off)");
  app.add_option("--depth-limit", c.depthLimit, "nesting bound of decompositions");
  app.add_option("--restart-nodes", c.restartNodes,
                 "first restart round's node budget (0: no restarts; default: the HDDL default)");
  app.add_option("--node-limit", c.nodeLimit, "stop each search after this many nodes (profiling)");
  app.add_option("--plan-dir", c.planDir,
                 "write each plan (IPC text) to DIR/domain/problem.plan, to compare runs");
  std::string onlyUnsolved;
  app.add_option("--only-unsolved", onlyUnsolved,
                 "only the problems this earlier CSV (--csv) does not mark solved");
  app.add_flag("--no-loop-check", noLoop, "turn the loop check off");
  app.add_flag("--no-ancestor-pruning", noAncestors, "turn the repeated-ancestor pruning off");
  app.add_flag("--no-indexed-bindings", noIndex, "enumerate SELECT candidates by type");
  bool noDefer = false;
  app.add_flag("--no-defer-bindings", noDefer, "bind every SELECT at its decomposition");
  bool noGoalPrune = false;
  app.add_flag("--no-goal-prune", noGoalPrune,
               "do not prune tasks after which the state goal cannot hold");
  std::string transforms;
  app.add_option("--transform,--transforms", transforms,
                 "HDDL compile-time transformations: all (the default), none, a comma list of "
                 "pullup, order-bindings, reverse-index (only those) or no-NAME (all but those)");
  bool noFailedTasks = false;
  app.add_flag("--no-failed-tasks", noFailedTasks,
               "do not remember tasks that failed before completing (pruneFailedTasks)");
  bool tailNest = false;
  app.add_flag("--nest-tail-calls", tailNest,
               "count a body's last subtask against --depth-limit (the HATP default)");
  app.add_flag("--progress", progress, "one line per problem on stderr");
  bool requireSolved = false;
  app.add_flag("--require-solved", requireSolved, "exit 1 unless every problem is solved (tests)");
  CLI11_PARSE(app, argc, argv);
  if (std::string error = hatp::setHddlTransforms(c.hddl, transforms); !error.empty()) {
    std::cerr << "hatp_ipc_bench: --transform: " << error << "\n";
    return 2;
  }
  if (!childDomain.empty()) child({"", childDomain, childProblem}, c, 1);
  if (noLoop) c.loopCheck = false;
  if (noAncestors) c.ancestors = false;
  if (noIndex) c.indexedBindings = false;
  if (noDefer) c.deferBindings = false;
  if (noGoalPrune) c.goalPrune = false;
  if (noFailedTasks) c.failedTasks = false;
  if (tailNest) c.tailCallsNest = true;
  if (!fs::is_directory(root)) {
    std::cerr << "hatp_ipc_bench: no benchmark folder '" << root << "' (use --root)\n";
    return 77;  // CTest's skip code: the benchmark problems are not part of the project
  }
  std::vector<Problem> problems = listProblems(root, domains);
  if (!onlyUnsolved.empty()) {
    // Lines "domain,problem,status,...": the names have no commas in the IPC set.
    std::ifstream in(onlyUnsolved);
    if (!in) {
      std::cerr << "hatp_ipc_bench: cannot read '" << onlyUnsolved << "'\n";
      return 2;
    }
    std::set<std::pair<std::string, std::string>> solved;
    std::string line;
    std::getline(in, line);  // header
    while (std::getline(in, line)) {
      std::vector<std::string> f;
      std::stringstream ls(line);
      for (std::string x; f.size() < 3 && std::getline(ls, x, ',');) f.push_back(x);
      if (f.size() == 3 && f[2] == "solved") solved.insert({f[0], f[1]});
    }
    std::erase_if(problems, [&](const Problem& p) {
      return solved.count({p.domainName, p.problemFile.filename().string()}) > 0;
    });
  }
  if (perDomain > 0) {
    std::vector<Problem> kept;
    std::map<std::string, int> count;
    for (auto& p : problems)
      if (count[p.domainName]++ < perDomain) kept.push_back(p);
    problems = std::move(kept);
  }
  if (problems.empty()) {
    std::cerr << "hatp_ipc_bench: no problems found\n";
    return 2;
  }
  std::signal(SIGPIPE, SIG_IGN);
  std::vector<Outcome> outcomes = runAll(problems, c, std::max(1, jobs), progress);

  if (!csv.empty()) {
    std::ofstream f(csv);
    f << "domain,problem,status,ms,search_ms,verify_ms,wall_ms,peak_kb,actions,nodes,"
         "loop/ancestor/cache/restarts/goal/failed,message\n";
    for (size_t i = 0; i < problems.size(); ++i) {
      const Outcome& o = outcomes[i];
      f << csvField(problems[i].domainName) << "," << csvField(problems[i].problemFile.filename())
        << "," << o.status << "," << o.ms << "," << o.searchMs << "," << o.verifyMs << ","
        << o.wallMs << "," << o.peakKb << "," << o.actions << "," << o.nodes << "," << o.counters
        << "," << csvField(o.message) << "\n";
    }
  }

  struct Row {
    int problems = 0, solved = 0, failed = 0, timedOut = 0, invalid = 0;
    std::vector<double> times;
    double score = 0;
  };
  std::map<std::string, Row> rows;
  Row total;
  for (size_t i = 0; i < problems.size(); ++i) {
    const Outcome& o = outcomes[i];
    for (Row* r : {&rows[problems[i].domainName], &total}) {
      ++r->problems;
      if (o.status == "solved") {
        ++r->solved;
        r->times.push_back(o.ms);
      } else if (o.status == "timeout" || o.status == "memory") {
        ++r->timedOut;
      } else {
        ++r->failed;
        if (o.status == "invalid") ++r->invalid;
      }
      r->score += agileScore(o, static_cast<double>(c.limitMs));
    }
  }
  auto median = [](std::vector<double> v) {
    if (v.empty()) return std::string("-");
    std::sort(v.begin(), v.end());
    double m = v.size() % 2 ? v[v.size() / 2] : (v[v.size() / 2 - 1] + v[v.size() / 2]) / 2;
    char buf[32];
    std::snprintf(buf, sizeof buf, m < 10 ? "%.2f" : "%.0f", m);
    return std::string(buf);
  };
  std::printf(
      "limit %lld ms, memory %lld MB, %d jobs; loop check %s, ancestor pruning %s, "
      "failure cache %u, indexed bindings %s, deferred bindings %s, goal prune %s, failed-task "
      "prune %s, restart nodes %s; HDDL transformations %s\n\n",
      static_cast<long long>(c.limitMs), static_cast<long long>(c.memoryMb), jobs,
      c.loopCheck ? "on" : "off", c.ancestors ? "on" : "off", c.failureCache,
      c.indexedBindings ? "on" : "off", c.deferBindings ? "on" : "off", c.goalPrune ? "on" : "off",
      c.failedTasks ? "on" : "off",
      c.restartNodes < 0 ? "default" : std::to_string(c.restartNodes).c_str(),
      hatp::hddlTransformsText(c.hddl).c_str());
  std::printf(
      "| domain | problems | solved | failed | timed out | median ms (solved) | agile score |\n");
  std::printf("|:--|--:|--:|--:|--:|--:|--:|\n");
  auto print = [&](const std::string& name, const Row& r) {
    std::string failed = std::to_string(r.failed);
    if (r.invalid) failed += " (" + std::to_string(r.invalid) + " invalid)";
    std::printf("| %s | %d | %d | %s | %d | %s | %.2f |\n", name.c_str(), r.problems, r.solved,
                failed.c_str(), r.timedOut, median(r.times).c_str(), r.score);
  };
  for (const auto& [name, r] : rows) print(name, r);
  print("**total**", total);
  if (requireSolved && total.solved < total.problems) return 1;
  return total.invalid ? 1 : 0;
}
