// hatp_bench: planning time, nodes per second and peak memory on growing generated problems.
// Every case runs in a forked child process, so that peak memory (VmHWM) is the case's own and
// a crash or a hang of the planner marks one row instead of ending the benchmark.
#include <malloc.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "generators.hpp"
#include "hatp/model.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/search.hpp"
#include "hatp/state.hpp"
#include "hatp/verify.hpp"
#include "table.hpp"

namespace {

using hatp::bench::Column;
using hatp::bench::fmt;
using hatp::bench::fmtCount;
using hatp::bench::fmtMs;
using hatp::bench::GeneratedProblem;
using hatp::bench::median;
using hatp::bench::printTable;
using hatp::bench::Topology;
using Clock = std::chrono::steady_clock;

// ------------------------------------------------------------------ /proc/self/status

long statusKb(const char* field) {
  std::ifstream in("/proc/self/status");
  std::string line;
  size_t len = std::strlen(field);
  while (std::getline(in, line))
    if (line.compare(0, len, field) == 0 && line.size() > len && line[len] == ':')
      return std::strtol(line.c_str() + len + 1, nullptr, 10);
  return -1;
}

// Resets VmHWM to the current RSS (Linux: "5" into clear_refs). False if not permitted.
bool resetPeak() {
  std::ofstream out("/proc/self/clear_refs");
  if (!out) return false;
  out << "5";
  out.close();
  return !out.fail();
}

// "model name" of /proc/cpuinfo and the load average, to print with the results.
std::string cpuModel() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0 && line.find(':') != std::string::npos)
      return line.substr(line.find(':') + 2);
  return "unknown CPU";
}

std::string loadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

// Pins the calling process to the CPU it runs on: measurements are on one core.
void pinToOneCore() {
  int cpu = sched_getcpu();
  if (cpu < 0) return;
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  sched_setaffinity(0, sizeof(set), &set);
}

template <size_t N>
void copyText(char (&dst)[N], const std::string& s) {
  std::snprintf(dst, N, "%s", s.c_str());
}

// ------------------------------------------------------------------ what a child reports

struct ModeReport {
  bool ran = false;
  char status[32] = "";
  double ms = 0;  // median wall time of search() over `runs` runs
  double minMs = 0, maxMs = 0;
  uint32_t runs = 0;
  uint64_t nodes = 0, backtracks = 0, prunedByBound = 0, plansFound = 0;
  uint32_t maxDepth = 0;
  double firstPlanMs = -1;  // stats.firstPlanMilliseconds of the first run
  double lowerBound = 0;    // stats.lowerBound (the optimality gap is cost - lowerBound)
  bool hasPlan = false;
  double cost = 0;
  uint32_t planLength = 0, treeSize = 0;
  bool nodesVaried = false;  // the node count differed between runs (should never happen)
  bool verified = false;
  char verifyError[200] = "";
};

struct CaseReport {
  bool ok = false;       // the child got to the end
  char error[300] = "";  // load error or exception
  double compileMs = 0;
  bool peakResettable = false;
  long rssStartKb = 0;  // VmRSS after the warm-up, before loading the case
  long rssBeforeSearchKb = 0;
  long peakKb = 0;             // VmHWM of the child from the warm-up on: the case's peak RSS
  long searchPeakDeltaKb = 0;  // VmHWM after the searches minus VmRSS before them
  ModeReport first, optimal;
};

struct RunSettings {
  int64_t timeLimitMs = 10000;
  int64_t nodeLimit = 0;  // 0: none
  int repeats = 5;        // runs for the median when a run is under `repeatBelowMs`
  double repeatBelowMs = 100;
  bool verify = true;
  bool runFirst = true, runOptimal = true;
  bool explainFailures = true;  // SearchTechniques::explainFailures (--no-explain)
  // The techniques of mode Optimal: -1 the library's defaults, else a mask of kBound,
  // kDuplicates and kCheapest.
  int techniques = -1;
};
constexpr int kBound = 1, kDuplicates = 2, kCheapest = 4;

// VmHWM across resets: the case's peak is the largest value sampled, after loading and after
// each search (so not counting the verifier's JSON).
struct PeakTracker {
  bool resettable = false;
  long maxKb = 0;
  void sample() { maxKb = std::max(maxKb, statusKb("VmHWM")); }
  void reset() {
    if (resettable) resetPeak();
  }
};

// Runs the search (several times when it is fast) and fills `out`. The search's own peak, VmHWM
// over VmRSS just before it, is folded into `searchDeltaKb`; verification runs afterwards, so
// the JSON it builds is not counted.
void runMode(const hatp::Model& model, const hatp::Goal& goal, hatp::SearchMode mode,
             const RunSettings& rs, ModeReport& out, PeakTracker& peak, long& searchDeltaKb) {
  hatp::SearchOptions opt;
  opt.mode = mode;
  opt.explainFailures = rs.explainFailures;
  if (rs.timeLimitMs > 0) opt.timeLimit = std::chrono::milliseconds(rs.timeLimitMs);
  if (rs.nodeLimit > 0) opt.nodeLimit = static_cast<uint64_t>(rs.nodeLimit);
  if (rs.techniques >= 0) {
    opt.remainingCostBound = rs.techniques & kBound;
    opt.duplicateDetection = rs.techniques & kDuplicates;
    opt.cheapestFirst = rs.techniques & kCheapest;
  }
  hatp::State state(model);
  std::vector<double> times;
  times.reserve(static_cast<size_t>(rs.repeats));
  std::optional<hatp::SearchResult> kept;  // the first run's result
  uint64_t firstNodes = 0;
  peak.reset();
  long before = statusKb("VmRSS");
  auto once = [&] {
    auto t0 = Clock::now();
    hatp::SearchResult r = hatp::search(model, state, goal, opt);
    times.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    if (!kept) {
      firstNodes = r.stats.nodes;
      kept = std::move(r);
    } else if (firstNodes != r.stats.nodes) {
      out.nodesVaried = true;
    }
  };
  once();
  if (times[0] < rs.repeatBelowMs)
    for (int i = 1; i < rs.repeats; ++i) once();
  searchDeltaKb = std::max(searchDeltaKb, statusKb("VmHWM") - before);
  peak.sample();
  const hatp::SearchResult& r = *kept;
  out.ran = true;
  copyText(out.status, hatp::statusName(r.status));
  out.ms = median(times);
  out.minMs = *std::min_element(times.begin(), times.end());
  out.maxMs = *std::max_element(times.begin(), times.end());
  out.runs = static_cast<uint32_t>(times.size());
  out.nodes = r.stats.nodes;
  out.backtracks = r.stats.backtracks;
  out.prunedByBound = r.stats.prunedByBound;
  out.plansFound = r.stats.plansFound;
  out.maxDepth = r.stats.maxDepth;
  out.firstPlanMs = r.stats.firstPlanMilliseconds;
  out.lowerBound = r.stats.lowerBound;
  if (r.status == hatp::PlanStatus::Error) copyText(out.verifyError, r.error);
  if (r.plan) {
    out.hasPlan = true;
    out.cost = r.plan->cost;
    out.planLength = static_cast<uint32_t>(r.plan->actions.size());
    out.treeSize = static_cast<uint32_t>(r.plan->tree.size());
    if (rs.verify) {
      nlohmann::json plan = hatp::resultToJson(model, r);
      hatp::State initial(model);
      hatp::VerifyResult v = hatp::verifyPlan(model, initial, goal, plan);
      out.verified = v.valid;
      if (!v.valid) copyText(out.verifyError, v.violation);
    }
  }
}

std::shared_ptr<const hatp::Model> compile(const std::string& domainName, const std::string& domain,
                                           const std::string& name, const std::string& problem) {
  hatp::FunctionRegistry registry;
  hatp::ModelInput input;
  input.domainName = domainName;
  input.domainText = domain;
  input.states.push_back({name, problem});
  return hatp::compileModel(input, registry);
}

// Plans the two smallest problems once in both modes, verification included, so that the
// code of the loader, the search and the verifier is paged in before memory is measured.
void warmUp() {
  for (const GeneratedProblem& g :
       {hatp::bench::generateDwr(2, 1, 2), hatp::bench::generateCleanTable(3)}) {
    auto model = compile(g.domainName, g.domainText, g.name, g.problemText);
    hatp::Goal goal = hatp::compileGoal(*model, g.goal);
    RunSettings rs;
    rs.repeats = 1;
    PeakTracker peak;
    long delta = 0;
    ModeReport first, optimal;
    runMode(*model, goal, hatp::SearchMode::First, rs, first, peak, delta);
    runMode(*model, goal, hatp::SearchMode::Optimal, rs, optimal, peak, delta);
  }
}

// The body of a child: load the problem, run the searches, fill the report.
void measureCase(const GeneratedProblem& g, const RunSettings& rs, CaseReport& rep) {
  pinToOneCore();
  // Keep freed memory in the process: otherwise glibc returns it to the system after a run
  // and the next run of the same search pays the page faults again (measured: a 1500-action
  // plan took 3.5 ms per repeated run instead of 1.4 ms). Peak RSS is unaffected.
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_MMAP_THRESHOLD, 32 << 20);  // the largest value glibc accepts
  PeakTracker peak;
  try {
    warmUp();
    peak.resettable = rep.peakResettable = resetPeak();
    rep.rssStartKb = statusKb("VmRSS");
    auto t0 = Clock::now();
    auto model = compile(g.domainName, g.domainText, g.name + ".hatp", g.problemText);
    hatp::Goal goal = hatp::compileGoal(*model, g.goal);
    rep.compileMs = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    peak.sample();
    rep.rssBeforeSearchKb = statusKb("VmRSS");
    if (rs.runFirst)
      runMode(*model, goal, hatp::SearchMode::First, rs, rep.first, peak, rep.searchPeakDeltaKb);
    if (rs.runOptimal)
      runMode(*model, goal, hatp::SearchMode::Optimal, rs, rep.optimal, peak,
              rep.searchPeakDeltaKb);
    rep.ok = true;
  } catch (const hatp::DiagnosticError& e) {
    std::string msg;
    for (const auto& d : e.diagnostics()) msg += d.format() + "; ";
    copyText(rep.error, "load: " + msg);
  } catch (const std::exception& e) {
    copyText(rep.error, std::string("exception: ") + e.what());
  }
  rep.peakKb = peak.maxKb;
}

// Runs `body` in a forked child and returns its report; a crash, a hang (longer than
// `watchdogMs`) or a short report is described in `error`.
CaseReport inChild(const std::function<void(CaseReport&)>& body, int64_t watchdogMs) {
  CaseReport rep;
  int fds[2];
  if (pipe(fds) != 0) {
    copyText(rep.error, "pipe failed");
    return rep;
  }
  std::cout.flush();
  pid_t pid = fork();
  if (pid < 0) {
    copyText(rep.error, "fork failed");
    return rep;
  }
  if (pid == 0) {
    close(fds[0]);
    CaseReport child;
    body(child);
    const char* p = reinterpret_cast<const char*>(&child);
    size_t left = sizeof(child);
    while (left > 0) {
      ssize_t w = write(fds[1], p, left);
      if (w <= 0) break;
      p += w;
      left -= static_cast<size_t>(w);
    }
    close(fds[1]);
    _exit(0);
  }
  close(fds[1]);
  std::vector<char> buf(sizeof(CaseReport));
  size_t got = 0;
  auto deadline = Clock::now() + std::chrono::milliseconds(watchdogMs);
  bool hung = false;
  while (got < buf.size()) {
    auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    if (left.count() <= 0) {
      hung = true;
      break;
    }
    pollfd pfd{fds[0], POLLIN, 0};
    int pr = poll(&pfd, 1, static_cast<int>(std::min<int64_t>(left.count(), 1000)));
    if (pr < 0 && errno == EINTR) continue;
    if (pr <= 0) continue;
    ssize_t r = read(fds[0], buf.data() + got, buf.size() - got);
    if (r <= 0) break;
    got += static_cast<size_t>(r);
  }
  close(fds[0]);
  if (hung) kill(pid, SIGKILL);
  int wstatus = 0;
  waitpid(pid, &wstatus, 0);
  if (got == buf.size()) {
    std::memcpy(&rep, buf.data(), sizeof(rep));
  } else if (hung) {
    copyText(rep.error, "HUNG: killed after " + std::to_string(watchdogMs) + " ms");
  } else if (WIFSIGNALED(wstatus)) {
    copyText(rep.error, std::string("CRASH: signal ") + std::to_string(WTERMSIG(wstatus)) + " (" +
                            strsignal(WTERMSIG(wstatus)) + ")");
  } else {
    copyText(rep.error, "child exited with status " + std::to_string(WEXITSTATUS(wstatus)) +
                            " without a report");
  }
  return rep;
}

// ------------------------------------------------------------------ cases and rows

struct Case {
  GeneratedProblem problem;
};

struct Row {
  std::string section;  // "scaling", "throughput", "memory"
  std::string problem, params, mode;
  CaseReport rep;
  std::string status;  // short, for the table
  std::vector<std::string> notes;
};

bool limitStatus(const char* s) {
  return std::strcmp(s, "best_before_limit") == 0 || std::strcmp(s, "limit_no_plan") == 0;
}

double nodesPerSecond(const ModeReport& m) {
  return m.ms > 0 ? m.nodes / (m.ms / 1000.0) : 0;
}

// Checks a mode's answer against the generator's closed-form cost and the verifier; returns a
// short status and appends explanations to `notes`. `exact`: the run completed, so its cost
// must equal `expected`; otherwise (a limit stopped it) it must not be below it.
std::string judgeMode(const char* label, const ModeReport& m, std::optional<double> expected,
                      bool exact, std::vector<std::string>& notes) {
  std::string status = m.status;
  bool bad = false;
  if (std::strcmp(m.status, "error") == 0) {
    notes.push_back(std::string(label) + ": run-time error: " + m.verifyError);
    return "ERROR";
  }
  if (m.hasPlan && !m.verified && m.verifyError[0]) {
    notes.push_back(std::string(label) + ": the plan fails verification: " + m.verifyError);
    bad = true;
  }
  if (m.hasPlan && expected) {
    if (exact && std::fabs(m.cost - *expected) > 1e-9) {
      notes.push_back(std::string(label) + ": cost " + fmt(m.cost, 0) + ", expected " +
                      fmt(*expected, 0));
      bad = true;
    } else if (!exact && m.cost < *expected - 1e-9) {
      notes.push_back(std::string(label) + ": cost " + fmt(m.cost, 0) +
                      " is below the proven optimum " + fmt(*expected, 0));
      bad = true;
    }
  }
  if (!m.hasPlan && std::strcmp(m.status, "no_plan") == 0) {
    notes.push_back(std::string(label) + ": no plan, but the instance has one");
    bad = true;
  }
  if (m.nodesVaried) {
    notes.push_back(std::string(label) + ": node counts differ between identical runs");
    bad = true;
  }
  if (bad) return "WRONG";
  if (limitStatus(m.status)) return "LIMIT";
  return status;
}

Row makeScalingRow(const Case& c, const CaseReport& rep) {
  Row row;
  row.section = "scaling";
  row.problem = c.problem.family;
  row.params = c.problem.params;
  row.mode = "first+optimal";
  row.rep = rep;
  if (!rep.ok) {
    row.status = std::string(rep.error).substr(0, std::string(rep.error).find(':'));
    if (row.status.empty()) row.status = "FAILED";
    row.notes.push_back(rep.error);
    return row;
  }
  const GeneratedProblem& g = c.problem;
  std::string f = judgeMode("first", rep.first, g.expectedFirstCost,
                            std::strcmp(rep.first.status, "first") == 0, row.notes);
  std::string o = judgeMode("optimal", rep.optimal, g.expectedOptimalCost,
                            std::strcmp(rep.optimal.status, "optimal") == 0, row.notes);
  if (g.upperBoundCost && rep.optimal.hasPlan && std::strcmp(rep.optimal.status, "optimal") == 0 &&
      rep.optimal.cost > *g.upperBoundCost + 1e-9) {
    row.notes.push_back("optimal: cost " + fmt(rep.optimal.cost, 0) +
                        " above the cost of the plan where R1 does everything, " +
                        fmt(*g.upperBoundCost, 0));
    o = "WRONG";
  }
  if (rep.first.hasPlan && rep.optimal.hasPlan && rep.optimal.cost > rep.first.cost + 1e-9) {
    row.notes.push_back("optimal: cost " + fmt(rep.optimal.cost, 0) + " above the first plan's " +
                        fmt(rep.first.cost, 0));
    o = "WRONG";
  }
  if (o == "LIMIT" && rep.optimal.hasPlan) {
    std::string n = "optimal: time limit hit; best plan so far costs " + fmt(rep.optimal.cost, 0);
    if (g.expectedOptimalCost)
      n += std::fabs(rep.optimal.cost - *g.expectedOptimalCost) < 1e-9
               ? " = the optimum (closed form), found but not proven"
               : ", the optimum (closed form) is " + fmt(*g.expectedOptimalCost, 0);
    row.notes.push_back(n + "; " + fmtCount(double(rep.optimal.nodes)) + " nodes explored");
  }
  if (f == "WRONG" || o == "WRONG" || f == "ERROR" || o == "ERROR")
    row.status = (f == "ERROR" || o == "ERROR") ? "ERROR" : "WRONG";
  else if (o == "LIMIT")
    row.status = rep.optimal.hasPlan ? "LIMIT(best)" : "LIMIT(none)";
  else if (f == "LIMIT")
    row.status = "LIMIT(first)";
  else
    row.status = o;
  return row;
}

// ------------------------------------------------------------------ output

std::string csvQuote(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char ch : s) out += ch == '"' ? std::string("\"\"") : std::string(1, ch);
  return out + "\"";
}

void writeCsv(const std::string& file, const std::vector<Row>& rows) {
  std::ofstream out(file);
  out << "section,problem,params,mode,status,compile_ms,first_ms,first_runs,first_status,"
         "first_cost,first_nodes,optimal_ms,optimal_runs,optimal_status,optimal_cost,"
         "plan_length,nodes,backtracks,pruned_by_bound,plans_found,max_depth,"
         "optimal_first_plan_ms,nodes_per_second,peak_kb,rss_start_kb,rss_before_search_kb,"
         "search_peak_delta_kb,notes\n";
  for (const Row& r : rows) {
    const CaseReport& c = r.rep;
    const ModeReport& f = c.first;
    const ModeReport& o = c.optimal;
    std::string notes;
    for (const auto& n : r.notes) notes += (notes.empty() ? "" : "; ") + n;
    out << r.section << "," << r.problem << "," << csvQuote(r.params) << "," << r.mode << ","
        << csvQuote(r.status) << "," << fmt(c.compileMs, 3) << "," << (f.ran ? fmt(f.ms, 4) : "")
        << "," << f.runs << "," << f.status << "," << (f.hasPlan ? fmt(f.cost, 0) : "") << ","
        << f.nodes << "," << (o.ran ? fmt(o.ms, 4) : "") << "," << o.runs << "," << o.status << ","
        << (o.hasPlan ? fmt(o.cost, 0) : "") << "," << (o.ran ? o.planLength : f.planLength) << ","
        << o.nodes << "," << o.backtracks << "," << o.prunedByBound << "," << o.plansFound << ","
        << o.maxDepth << "," << fmt(o.firstPlanMs, 3) << ","
        << fmt(nodesPerSecond(o.ran ? o : f), 0) << "," << c.peakKb << "," << c.rssStartKb << ","
        << c.rssBeforeSearchKb << "," << c.searchPeakDeltaKb << "," << csvQuote(notes) << "\n";
  }
}

void saveProblem(const std::string& dir, const GeneratedProblem& g) {
  std::filesystem::create_directories(dir);
  std::string path = dir + "/" + g.name + ".hatp";
  std::ofstream out(path);
  out << "// Plan it: hatp plan " << g.domainName << " -s " << path << " -g '" << g.goal << "'\n"
      << g.problemText;
}

// ------------------------------------------------------------------ the benchmark

struct DwrSize {
  int n, m, k;
  Topology topo = Topology::Chain;
};

struct Options {
  bool quick = false;
  std::string csv, filter, emitDir;
  int64_t timeLimitMs = 10000;
  int repeats = 5;
  bool noVerify = false;
  bool noExplain = false;
  std::vector<std::string> customDwr;  // "n,m,k" or "n,m,k,ring"
  std::vector<int> customClean;
  int64_t throughputNodes = 0;  // 0: default
  bool noOptimalTechniques = false;
  bool techniques = false;
};

bool wanted(const Options& o, const std::string& family) {
  return o.filter.empty() || family.rfind(o.filter, 0) == 0;
}

// Each technique of mode Optimal on and off, side by side: the issue-21 problems.
int techniquesTable(const Options& o, const RunSettings& base, int64_t watchdog) {
  struct Variant {
    const char* name;
    int mask;
  };
  const Variant variants[] = {{"none", 0},
                              {"bound", kBound},
                              {"duplicates", kDuplicates},
                              {"cheapest", kCheapest},
                              {"bound+duplicates (default)", kBound | kDuplicates},
                              {"all three", kBound | kDuplicates | kCheapest}};
  std::vector<GeneratedProblem> problems;
  for (int n : o.quick ? std::vector<int>{6} : std::vector<int>{8, 9, 12, 20})
    if (wanted(o, "cleantable")) problems.push_back(hatp::bench::generateCleanTable(n));
  const std::vector<DwrSize> dwr = o.quick ? std::vector<DwrSize>{{6, 1, 5, Topology::Ring}}
                                           : std::vector<DwrSize>{{10, 1, 6, Topology::Ring},
                                                                  {12, 1, 6, Topology::Ring},
                                                                  {10, 2, 6, Topology::Ring},
                                                                  {12, 2, 6, Topology::Ring}};
  for (const DwrSize& d : dwr)
    if (wanted(o, "dwr")) problems.push_back(hatp::bench::generateDwr(d.n, d.m, d.k, d.topo));
  std::cout << "## Mode Optimal: each technique on and off (time limit " << base.timeLimitMs
            << " ms)\n\n";
  std::vector<std::vector<std::string>> table;
  bool bad = false;
  for (const GeneratedProblem& g : problems)
    for (const Variant& v : variants) {
      RunSettings rs = base;
      rs.runFirst = false;
      rs.techniques = v.mask;
      CaseReport rep = inChild([&](CaseReport& r) { measureCase(g, rs, r); }, watchdog);
      const ModeReport& m = rep.optimal;
      bool limit = limitStatus(m.status);
      std::string status = !rep.ok ? std::string(rep.error) : m.status;
      if (rep.ok && m.hasPlan && !m.verified && rs.verify) status = "WRONG (verify)";
      if (rep.ok && g.expectedOptimalCost && !limit && m.hasPlan &&
          std::fabs(m.cost - *g.expectedOptimalCost) > 1e-9)
        status = "WRONG (cost)";
      bad = bad || !rep.ok || status.rfind("WRONG", 0) == 0;
      table.push_back({g.family, g.params, v.name, status, m.hasPlan ? fmt(m.cost, 0) : "-",
                       fmt(m.lowerBound, 0), fmtCount(double(m.nodes)),
                       fmtMs(m.ms) + (limit ? "+" : ""),
                       m.firstPlanMs >= 0 ? fmtMs(m.firstPlanMs) : "-"});
      std::cerr << "  " << g.family << " " << g.params << " " << v.name << ": " << status << "\n";
    }
  printTable(std::cout,
             {{"problem", false},
              {"size", false},
              {"techniques", false},
              {"status", false},
              {"cost", true},
              {"lower bound", true},
              {"nodes", true},
              {"ms", true},
              {"first plan ms", true}},
             table);
  std::cout << "\nms: median wall time of search() in mode Optimal ('+': stopped by the time "
               "limit); lower bound: SearchStats::lowerBound when it stopped (= cost when "
               "proven); first plan ms: when the first plan was found.\n";
  return bad ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hatp_bench: planning time, throughput and memory on generated HATP problems"};
  Options o;
  app.add_flag("--quick", o.quick, "small sizes only (a smoke test, a few seconds)");
  app.add_option("--csv", o.csv, "also write every row to this CSV file");
  app.add_option("--filter", o.filter, "only the problems of this family")
      ->check(CLI::IsMember({"dwr", "cleantable"}));
  app.add_option("--time-limit-ms", o.timeLimitMs, "time limit of each search run (default 10000)");
  app.add_option("--repeat", o.repeats,
                 "runs per case when one run takes under 100 ms; the median is reported")
      ->check(CLI::Range(1, 1000));
  app.add_option("--emit", o.emitDir, "write each generated problem file into this directory");
  app.add_flag("--no-verify", o.noVerify, "do not replay the plans with the verifier");
  app.add_flag("--no-explain", o.noExplain,
               "do not keep the deepest failure (SearchTechniques::explainFailures)");
  app.add_option("--dwr", o.customDwr,
                 "instead of the built-in sizes: DWR sizes 'n,m,k' or 'n,m,k,ring' (repeatable)");
  app.add_option("--cleantable", o.customClean,
                 "instead of the built-in sizes: clean-table object counts (repeatable)");
  app.add_option("--throughput-nodes", o.throughputNodes,
                 "node limit of the throughput run (default 3000000, quick 300000)");
  app.add_flag("--no-optimal-techniques", o.noOptimalTechniques,
               "mode Optimal without the remaining-cost bound, duplicate detection and cheapest "
               "first (the search before them)");
  app.add_flag("--techniques", o.techniques,
               "only the table of the mode Optimal techniques, each on and off");
  CLI11_PARSE(app, argc, argv);

  if (o.quick && !app.count("--time-limit-ms")) o.timeLimitMs = 1000;
  if (o.quick && !app.count("--repeat")) o.repeats = 3;
  int64_t watchdog = 4 * o.timeLimitMs + 60000;
  bool custom = !o.customDwr.empty() || !o.customClean.empty();

  // ---------------------------------------------------------------- sizes
  std::vector<Case> cases;
  std::vector<DwrSize> dwr;
  std::vector<int> clean;
  if (custom) {
    for (const auto& s : o.customDwr) {
      DwrSize d{};
      char topo[16] = "";
      int got = std::sscanf(s.c_str(), "%d,%d,%d,%15s", &d.n, &d.m, &d.k, topo);
      if (got < 3) {
        std::cerr << "hatp_bench: --dwr expects n,m,k[,ring], got '" << s << "'\n";
        return 2;
      }
      d.topo = std::strcmp(topo, "ring") == 0 ? Topology::Ring : Topology::Chain;
      dwr.push_back(d);
    }
    clean = o.customClean;
  } else if (o.quick) {
    const Topology ring = Topology::Ring;
    dwr = {{2, 1, 2}, {4, 1, 3}, {8, 2, 4}, {4, 2, 5, ring}, {6, 3, 6, ring}};
    clean = {3, 5, 6};
  } else {
    const Topology ring = Topology::Ring;
    dwr = {
        // chain, one robot: a single plan; the search grows with the plan only
        {2, 1, 2},
        {4, 1, 3},
        {8, 1, 4},
        {16, 1, 5},
        {32, 1, 6},
        {64, 1, 8},
        {128, 1, 8},
        // chain, more robots: the dock is a corridor and robots never step aside, so a
        // second robot is almost never usable
        {8, 2, 4},
        {8, 3, 6},
        // ring, one robot: two ways round for every trip
        {3, 1, 4, ring},
        {6, 1, 5, ring},
        {8, 1, 6, ring},
        {10, 1, 6, ring},
        {12, 1, 6, ring},
        // ring, two to four robots: robot choices multiply too
        {4, 2, 5, ring},
        {6, 2, 6, ring},
        {8, 2, 6, ring},
        {9, 2, 6, ring},
        {10, 2, 6, ring},
        {12, 2, 6, ring},
        {4, 3, 6, ring},
        {6, 3, 6, ring},
        {7, 3, 6, ring},
        {8, 3, 6, ring},
        {10, 3, 6, ring},
        {6, 4, 8, ring},
        {8, 4, 8, ring},
    };
    clean = {3, 4, 5, 6, 7, 8, 9, 10, 20, 30, 40};
  }
  try {
    for (const auto& d : dwr) {
      GeneratedProblem g = hatp::bench::generateDwr(d.n, d.m, d.k, d.topo);
      if (wanted(o, g.family)) cases.push_back({std::move(g)});
    }
    for (int n : clean) {
      GeneratedProblem g = hatp::bench::generateCleanTable(n);
      if (wanted(o, g.family)) cases.push_back({std::move(g)});
    }
  } catch (const std::exception& e) {
    std::cerr << "hatp_bench: " << e.what() << "\n";
    return 2;
  }

  RunSettings rs;
  rs.timeLimitMs = o.timeLimitMs;
  rs.repeats = o.repeats;
  rs.explainFailures = !o.noExplain;
  rs.verify = !o.noVerify;
  if (o.noOptimalTechniques) rs.techniques = 0;
  if (o.techniques) return techniquesTable(o, rs, watchdog);

  auto totalStart = Clock::now();
  std::vector<Row> rows;
  bool anyBad = false;

  std::cout << "hatp_bench" << (o.quick ? " --quick" : "") << ": time limit " << o.timeLimitMs
            << " ms per search run; runs under 100 ms are repeated " << o.repeats
            << " times (median); every case in a forked child pinned to one core.\n"
            << cpuModel() << ", " << sysconf(_SC_NPROCESSORS_ONLN)
            << " CPUs online, load average at start " << loadAverage() << ".\n\n";

  // ---------------------------------------------------------------- scaling table
  std::vector<std::vector<std::string>> table;
  for (const Case& c : cases) {
    if (!o.emitDir.empty()) saveProblem(o.emitDir, c.problem);
    CaseReport rep = inChild([&](CaseReport& r) { measureCase(c.problem, rs, r); }, watchdog);
    Row row = makeScalingRow(c, rep);
    const ModeReport& f = rep.first;
    const ModeReport& m = rep.optimal;
    std::string runs = std::to_string(f.runs) + "+" + std::to_string(m.runs);
    table.push_back(
        {row.problem, row.params, f.hasPlan ? fmtMs(f.ms) : "-", f.hasPlan ? fmt(f.cost, 0) : "-",
         m.ran ? fmtMs(m.ms) + (limitStatus(m.status) ? "+" : "") : "-",
         m.hasPlan ? fmt(m.cost, 0) : "-", m.hasPlan ? std::to_string(m.planLength) : "-",
         fmtCount(double(m.nodes)), fmtCount(nodesPerSecond(m)), std::to_string(rep.peakKb),
         std::to_string(rep.searchPeakDeltaKb), runs, row.status});
    if (row.status == "WRONG" || row.status == "ERROR" || !rep.ok) anyBad = true;
    rows.push_back(std::move(row));
    // Progress on stderr, so a long run shows where it is.
    std::cerr << "  " << c.problem.family << " " << c.problem.params << ": " << rows.back().status
              << "\n";
  }
  if (!cases.empty()) {
    std::cout << "## Scaling (first plan and proven least-cost plan)\n\n";
    printTable(std::cout,
               {{"problem", false},
                {"size", false},
                {"first ms", true},
                {"first cost", true},
                {"optimal ms", true},
                {"cost", true},
                {"len", true},
                {"nodes", true},
                {"nodes/s", true},
                {"peak KB", true},
                {"search Δ KB", true},
                {"runs", true},
                {"status", false}},
               table);
    std::cout << "\nfirst ms / optimal ms: median wall time of one search() in mode First / "
                 "Optimal; '+' marks a run stopped by the time limit (cost then = best so far).\n"
                 "cost, len, nodes, nodes/s: of the Optimal run. peak KB: VmHWM of the forked "
                 "child for the case (reset once the child has warmed up, when its RSS is ~"
              << (rows.empty() ? 0 : rows.front().rep.rssStartKb)
              << " KB: the bench process it copies; the verifier's JSON is not counted); "
                 "search Δ KB: VmHWM during the searches minus VmRSS just before them.\n"
                 "runs: First+Optimal runs behind the median. Statuses: optimal; LIMIT(best) "
                 "time limit hit with a plan; LIMIT(none) hit before any plan; WRONG/ERROR see "
                 "notes.\n";
  }

  // ---------------------------------------------------------------- throughput
  bool dwrWanted = wanted(o, "dwr") && !custom;
  std::vector<std::vector<std::string>> micro;
  if (dwrWanted) {
    DwrSize t = o.quick ? DwrSize{8, 2, 6, Topology::Ring} : DwrSize{10, 2, 6, Topology::Ring};
    GeneratedProblem g = hatp::bench::generateDwr(t.n, t.m, t.k, t.topo);
    RunSettings tr = rs;
    tr.runFirst = false;
    tr.nodeLimit = o.throughputNodes > 0 ? o.throughputNodes : (o.quick ? 300000 : 3000000);
    tr.repeats = 3;
    tr.repeatBelowMs = 1e18;  // always 3 runs: the median of three
    tr.verify = false;
    // The raw node rate: without the techniques of mode Optimal (they solve it in ~500 nodes).
    tr.techniques = 0;
    CaseReport rep = inChild([&](CaseReport& r) { measureCase(g, tr, r); }, watchdog);
    Row row;
    row.section = "throughput";
    row.problem = g.family;
    row.params = g.params;
    row.mode = "optimal, node limit " + std::to_string(tr.nodeLimit);
    row.rep = rep;
    if (!rep.ok) {
      row.status = rep.error;
      anyBad = true;
    } else {
      double nps = nodesPerSecond(rep.optimal);
      row.status = nps >= 1e6 ? "meets 1M/s" : "below 1M/s";
      row.notes.push_back("status " + std::string(rep.optimal.status) + ", min " +
                          fmtMs(rep.optimal.minMs) + " ms, max " + fmtMs(rep.optimal.maxMs) +
                          " ms");
    }
    std::cout << "\n## Throughput (mode Optimal, one core)\n\n";
    printTable(
        std::cout,
        {{"problem", false},
         {"size", false},
         {"node limit", true},
         {"nodes", true},
         {"median ms", true},
         {"nodes/s", true},
         {"target", true},
         {"result", false}},
        {{g.family, g.params, fmtCount(double(tr.nodeLimit)), fmtCount(double(rep.optimal.nodes)),
          fmtMs(rep.optimal.ms), fmtCount(nodesPerSecond(rep.optimal)), "1.00M", row.status}});
    std::cout << "\nmedian of 3 runs in a child pinned to one core; a node is a task expansion "
                 "or a choice retry (SearchStats::nodes); "
              << (row.notes.empty() ? "" : row.notes.front()) << ".\n";
    rows.push_back(std::move(row));

    // -------------------------------------------------------------- memory vs plan length
    struct MemCase {
      DwrSize size;
      bool optimal;
      std::string why;
    };
    std::vector<MemCase> memCases;
    if (o.quick)
      memCases = {{{6, 2, 6, Topology::Ring}, false, "same problem, few nodes"},
                  {{6, 2, 6, Topology::Ring}, true, "same problem, many nodes"},
                  {{100, 1, 4}, false, "longer plan"}};
    else
      memCases = {{{9, 2, 6, Topology::Ring}, false, "same problem, few nodes"},
                  {{9, 2, 6, Topology::Ring}, true, "same problem, many nodes"},
                  {{100, 1, 4}, false, "longer plan"},
                  {{400, 1, 4}, false, "longer plan"},
                  {{1600, 1, 4}, false, "longer plan"}};
    std::vector<std::vector<std::string>> memTable;
    for (const MemCase& mc : memCases) {
      GeneratedProblem g = hatp::bench::generateDwr(mc.size.n, mc.size.m, mc.size.k, mc.size.topo);
      RunSettings mr = rs;
      mr.runFirst = !mc.optimal;
      mr.runOptimal = mc.optimal;
      // Memory vs nodes of the search itself: without duplicate detection's table (whose
      // memory grows with the pairs it keeps, up to duplicateMemoryMB).
      mr.techniques = 0;
      mr.repeats = 1;
      mr.verify = mc.size.n <= 100;  // the verifier looks nodes up linearly: quadratic
      CaseReport rep = inChild([&](CaseReport& r) { measureCase(g, mr, r); }, watchdog);
      const ModeReport& m = mc.optimal ? rep.optimal : rep.first;
      Row row;
      row.section = "memory";
      row.problem = g.family;
      row.params = g.params;
      row.mode = mc.optimal ? "optimal" : "first";
      row.rep = rep;
      std::vector<std::string> notes;
      row.status = rep.ok ? judgeMode(row.mode.c_str(), m,
                                      mc.optimal ? g.expectedOptimalCost : g.expectedFirstCost,
                                      std::strcmp(m.status, "optimal") == 0 ||
                                          std::strcmp(m.status, "first") == 0,
                                      notes)
                          : std::string(rep.error);
      row.notes = notes;
      if (row.status == "WRONG" || row.status == "ERROR" || !rep.ok) anyBad = true;
      memTable.push_back({g.family, g.params, row.mode, mc.why, fmtCount(double(m.nodes)),
                          m.hasPlan ? std::to_string(m.planLength) : "-",
                          std::to_string(m.maxDepth), fmtMs(m.ms), std::to_string(rep.peakKb),
                          std::to_string(rep.searchPeakDeltaKb), row.status});
      rows.push_back(std::move(row));
    }
    // What the rows say, in numbers.
    std::vector<std::string> summary;
    {
      const std::vector<Row> memRows(rows.end() - static_cast<long>(memCases.size()), rows.end());
      auto mode = [](const Row& r) -> const ModeReport& {
        return r.mode == "optimal" ? r.rep.optimal : r.rep.first;
      };
      if (memRows.size() >= 2 && memRows[0].rep.ok && memRows[1].rep.ok) {
        const ModeReport &a = mode(memRows[0]), &b = mode(memRows[1]);
        summary.push_back(
            memRows[0].problem + " " + memRows[0].params + ": " + fmtCount(double(b.nodes)) +
            " nodes instead of " + fmtCount(double(a.nodes)) + " (x" +
            fmt(double(b.nodes) / std::max<double>(1, double(a.nodes)), 0) + "), plan length " +
            std::to_string(b.planLength) + " vs " + std::to_string(a.planLength) +
            ": search peak " + std::to_string(memRows[1].rep.searchPeakDeltaKb) + " KB vs " +
            std::to_string(memRows[0].rep.searchPeakDeltaKb) + " KB.");
      }
      for (size_t i = 2; i < memRows.size(); ++i) {
        const ModeReport& m = mode(memRows[i]);
        if (!memRows[i].rep.ok || m.planLength == 0) continue;
        summary.push_back(
            memRows[i].params + ": " + std::to_string(m.planLength) + " actions, search peak " +
            std::to_string(memRows[i].rep.searchPeakDeltaKb) +
            " KB = " + fmt(1024.0 * double(memRows[i].rep.searchPeakDeltaKb) / m.planLength, 0) +
            " bytes per plan action.");
      }
    }
    std::cout << "\n## Peak memory vs plan length\n\n";
    printTable(std::cout,
               {{"problem", false},
                {"size", false},
                {"mode", false},
                {"case", false},
                {"nodes", true},
                {"plan len", true},
                {"max depth", true},
                {"ms", true},
                {"peak KB", true},
                {"search Δ KB", true},
                {"status", false}},
               memTable);
    std::cout << "\nsearch Δ KB: peak RSS during the search above the RSS before it (one run, "
                 "own child). The search keeps only the current branch (stacks truncated on "
                 "backtracking, state restored from its trail) and the best plan, so memory "
                 "follows plan length and depth, not nodes explored.\n";
    for (const auto& line : summary) std::cout << "- " << line << "\n";
  }

  // ---------------------------------------------------------------- notes, csv
  bool anyNote = false;
  for (const Row& r : rows)
    for (const auto& n : r.notes) {
      if (r.section == "throughput") continue;
      if (!anyNote) std::cout << "\n## Notes\n\n";
      anyNote = true;
      std::cout << "- " << r.problem << " " << r.params << " (" << r.section << "): " << n << "\n";
    }
  if (!o.csv.empty()) writeCsv(o.csv, rows);
  double total = std::chrono::duration<double>(Clock::now() - totalStart).count();
  std::cout << "\ntotal " << fmt(total, 1) << " s, load average at the end " << loadAverage()
            << (anyBad ? "; SOME ROWS ARE WRONG OR FAILED (see notes)" : "") << "\n";
  return anyBad ? 1 : 0;
}
