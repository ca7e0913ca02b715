// hatp_dds_bench: execution over DDS against a real hatpd process (started here with --dds on
// loopback, a fresh data directory, SQLite journal). Prints a table:
//   - latency from an ActionStatus sample to the next PlanDispatch (the bench plays every agent
//     of the plan: started, then succeeded, for each ready action);
//   - latency from a WorldUpdate that breaks the plan to the first PlanDispatch of the new
//     version (includes the replan);
//   - updates per second applied and persisted (a burst of WorldUpdates to an executing
//     session; every one re-checks the plan), and how many were lost.
// Usage: hatp_dds_bench [--hatpd PATH] [--runs N] [--updates N] [--domain N]
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "embedded_examples.hpp"
#include "hatp/dds/dds_common.hpp"

using namespace hatp::dds;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

namespace {

// Minimal HTTP/1.1 client for the few control requests (Connection: close).
json http(uint16_t port, const std::string& method, const std::string& path,
          const json& body = nullptr) {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    close(fd);
    throw std::runtime_error("cannot connect to hatpd");
  }
  std::string payload = body.is_null() ? "" : body.dump();
  std::string req =
      method + " " + path + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n" +
      "Content-Type: application/json\r\nContent-Length: " + std::to_string(payload.size()) +
      "\r\n\r\n" + payload;
  for (size_t off = 0; off < req.size();) {
    ssize_t n = write(fd, req.data() + off, req.size() - off);
    if (n <= 0) break;
    off += static_cast<size_t>(n);
  }
  std::string resp;
  char buf[65536];
  for (ssize_t n; (n = read(fd, buf, sizeof buf)) > 0;) resp.append(buf, static_cast<size_t>(n));
  close(fd);
  size_t p = resp.find("\r\n\r\n");
  if (p == std::string::npos) throw std::runtime_error("bad HTTP answer");
  return json::parse(resp.substr(p + 4), nullptr, false);
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t i = static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

struct Bench {
  Participant& p;
  dds_entity_t dispatches, statuses, updates, ws;
  uint16_t port;
  std::string lastPlan;

  // Waits for the next dispatch of `session` (with a plan other than `notPlan` if given);
  // returns the dispatches taken.
  std::vector<json> nextDispatch(const std::string& session, const std::string& notPlan = "",
                                 int64_t timeoutMs = 10000) {
    std::vector<json> got;
    auto deadline = Clock::now() + std::chrono::milliseconds(timeoutMs);
    while (Clock::now() < deadline) {
      takeAll<hatp_dds_PlanDispatch>(dispatches, [&](const auto& s) {
        json d = planDispatchToJson(s);
        if (d["session"] == session && (notPlan.empty() || d["plan"] != notPlan))
          got.push_back(std::move(d));
      });
      if (!got.empty()) return got;
      dds_waitset_wait(ws, nullptr, 0, DDS_MSECS(100));
    }
    throw std::runtime_error("no dispatch for " + session + " within " + std::to_string(timeoutMs) +
                             " ms");
  }
};

struct Scenario {
  std::string name, domainId, state, goal;
  json breakUpdate, restoreUpdate;  // a WorldUpdate that breaks the plan, and one that undoes it
  bool brokenReplans = true;        // false: no plan exists after breakUpdate (execution fails)
};

// Executes `runs` fresh sessions of the scenario, playing every agent; status latencies in ms.
std::vector<double> statusLatencies(Bench& b, const Scenario& sc, int runs) {
  std::vector<double> lat;
  for (int run = 0; run < runs; ++run) {
    json s = http(b.port, "POST", "/v1/sessions", {{"domain", sc.domainId}, {"state", sc.state}});
    std::string sid = s["id"];
    json job = http(b.port, "POST", "/v1/sessions/" + sid + "/execute",
                    {{"goal", sc.goal}, {"options", {{"mode", "first"}}}});
    std::map<std::string, json> latest;  // per agent
    for (auto& d : b.nextDispatch(sid)) latest[d["agent"]] = d;
    std::set<int> begun;
    bool completed = false;
    while (!completed) {
      // Pick one ready action (its actor's view); report started, then succeeded.
      json action;
      std::string plan;
      for (auto& [agent, d] : latest)
        for (auto& a : d["ready"])
          if (a["actor"] && !begun.count(a["id"])) {
            action = a, plan = d["plan"];
            break;
          }
      if (action.is_null()) {
        for (auto& d : b.nextDispatch(sid)) latest[d["agent"]] = d;
        for (auto& [agent, d] : latest) completed = completed || d["state"] == "completed";
        continue;
      }
      begun.insert(action["id"].get<int>());
      for (const char* st : {"started", "succeeded"}) {
        auto t0 = Clock::now();
        writeActionStatus(
            b.statuses,
            {{"session", sid}, {"plan", plan}, {"action", action["id"]}, {"status", st}});
        auto ds = b.nextDispatch(sid);
        lat.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        for (auto& d : ds) latest[d["agent"]] = d;
      }
      for (auto& [agent, d] : latest) completed = completed || d["state"] == "completed";
    }
    http(b.port, "DELETE", "/v1/sessions/" + sid);
  }
  return lat;
}

// Breaks and restores the world of an executing session `n` times; latency of each update
// that yields a new plan version to that version's first dispatch, in ms.
std::vector<double> updateLatencies(Bench& b, const Scenario& sc, int n) {
  std::vector<double> lat;
  json s = http(b.port, "POST", "/v1/sessions", {{"domain", sc.domainId}, {"state", sc.state}});
  std::string sid = s["id"];
  http(b.port, "POST", "/v1/sessions/" + sid + "/execute",
       {{"goal", sc.goal}, {"options", {{"mode", "first"}}}});
  std::string plan = b.nextDispatch(sid)[0]["plan"];
  int64_t seq = 0;
  for (int i = 0; i < n; ++i) {
    for (const json* u : {&sc.breakUpdate, &sc.restoreUpdate}) {
      bool measured = u == &sc.restoreUpdate || sc.brokenReplans;
      json sample = *u;
      sample["session"] = sid;
      sample["source"] = "bench";
      sample["source_seq"] = ++seq;
      auto t0 = Clock::now();
      writeWorldUpdate(b.updates, sample);
      if (!measured) {  // wait until execution of the broken plan failed
        bool failed = false;
        while (!failed)
          for (auto& d : b.nextDispatch(sid)) failed = failed || d["state"] == "failed";
        continue;
      }
      // The first dispatch of a new version (dispatches of the broken one may come first).
      auto ds = b.nextDispatch(sid, plan);
      double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      plan = ds.back()["plan"];
      lat.push_back(ms);
    }
  }
  http(b.port, "DELETE", "/v1/sessions/" + sid);
  return lat;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hatp_dds_bench: latency and throughput of execution over DDS"};
  std::string hatpd;
  int runs = 40, updates = 20000, worldRuns = 200;
  uint32_t domain = 0;
  bool quick = false;
  app.add_option("--hatpd", hatpd, "hatpd binary (default: ../../server/hatpd from this one)");
  app.add_option("--runs", runs, "fresh executions per scenario for status latency");
  app.add_option("--world-runs", worldRuns, "break/restore pairs per scenario");
  app.add_option("--updates", updates, "WorldUpdates in the throughput burst");
  app.add_option("--domain", domain, "DDS domain id (default: random in 100..199)");
  app.add_flag("--quick", quick, "small sizes (smoke test)");
  CLI11_PARSE(app, argc, argv);
  if (quick) runs = 2, worldRuns = 5, updates = 500;
  if (hatpd.empty())
    hatpd = (fs::canonical("/proc/self/exe").parent_path() / "../../server/hatpd").string();
  std::mt19937 rng(static_cast<unsigned>(std::random_device{}()));
  if (domain == 0) domain = 100 + rng() % 100;
  std::string partition = "bench-" + std::to_string(rng());
  fs::path dir = fs::temp_directory_path() / ("hatp-dds-bench-" + std::to_string(getpid()));
  fs::create_directories(dir);
  fs::path portFile = dir / "port";

  pid_t child = fork();
  if (child == 0) {
    std::string log = (dir / "hatpd.log").string();
    freopen(log.c_str(), "w", stdout);
    dup2(fileno(stdout), 2);
    std::string dom = std::to_string(domain), data = (dir / "data").string(),
                pf = portFile.string();
    execl(hatpd.c_str(), hatpd.c_str(), "--listen", "127.0.0.1:0", "--port-file", pf.c_str(),
          "--data-dir", data.c_str(), "--dds", "--dds-domain", dom.c_str(), "--dds-partition",
          partition.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  auto cleanup = [&] {
    kill(child, SIGTERM);
    waitpid(child, nullptr, 0);
    fs::remove_all(dir);
  };
  int rc = 0;
  try {
    uint16_t port = 0;
    for (int i = 0; i < 1000 && !port; ++i) {
      std::ifstream in(portFile);
      int v = 0;
      if (in >> v)
        port = static_cast<uint16_t>(v);
      else
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (!port) throw std::runtime_error("hatpd did not start (" + hatpd + ")");
    DdsOptions opts;
    opts.domain = domain;
    opts.partition = partition;
    Participant p(opts);
    Bench b{p,
            p.reader(Topic::PlanDispatch),
            p.writer(Topic::ActionStatus),
            p.writer(Topic::WorldUpdate),
            check(dds_create_waitset(p.entity()), "waitset"),
            port,
            ""};
    check(
        dds_waitset_attach(
            b.ws, check(dds_create_readcondition(b.dispatches, DDS_ANY_STATE), "readcondition"), 0),
        "attach");
    // Wait until hatpd's readers matched ours.
    for (dds_entity_t w : {b.statuses, b.updates})
      for (int i = 0; i < 500; ++i) {
        dds_publication_matched_status_t st;
        dds_get_publication_matched_status(w, &st);
        if (st.current_count > 0) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    json domains = http(port, "GET", "/v1/domains");
    std::string dwrDomain, ctDomain;
    for (auto& d : domains["domains"]) {
      if (d["name"] == "dwr") dwrDomain = d["id"];
      if (d["name"] == "cleantable") ctDomain = d["id"];
    }
    Scenario dwr{"DWR (paper)",
                 dwrDomain,
                 hatp::embedded::kDwrProblem,
                 "Transport(C1,P21); Transport(C2,P22)",
                 {{"changes",
                   {{{"entity", "R1"}, {"attribute", "at"}, {"value", "L2"}},
                    {{"entity", "L1"}, {"attribute", "occupied"}, {"value", false}},
                    {{"entity", "L2"}, {"attribute", "occupied"}, {"value", true}}}}},
                 {{"changes",
                   {{{"entity", "R1"}, {"attribute", "at"}, {"value", "L1"}},
                    {{"entity", "L1"}, {"attribute", "occupied"}, {"value", true}},
                    {{"entity", "L2"}, {"attribute", "occupied"}, {"value", false}}}}}};
    // The human loses sight of CUP2 (no plan then: it fails), then sees it again (new plan).
    Scenario ct{
        "clean table (human-robot)",
        ctDomain,
        hatp::embedded::kCleanTableProblem,
        "CleanTable(TABLE1)",
        {{"changes", {{{"entity", "HUMAN1"}, {"attribute", "visible"}, {"remove", "CUP2"}}}}},
        {{"changes", {{{"entity", "HUMAN1"}, {"attribute", "visible"}, {"add", "CUP2"}}}}},
        false};

    std::printf("| scenario | sample -> PlanDispatch | samples | p50 ms | p99 ms | max ms |\n");
    std::printf("|:--|:--|--:|--:|--:|--:|\n");
    for (const Scenario* sc : {&dwr, &ct}) {
      auto lat = statusLatencies(b, *sc, runs);
      std::printf("| %s | ActionStatus -> next dispatch | %zu | %.3f | %.3f | %.3f |\n",
                  sc->name.c_str(), lat.size(), percentile(lat, 0.5), percentile(lat, 0.99),
                  percentile(lat, 1.0));
      auto wl = updateLatencies(b, *sc, worldRuns);
      // For the clean table only the restoring update yields a new version (the breaking one
      // is not measured: no plan can replace the broken one).
      std::printf(
          "| %s | WorldUpdate -> dispatch of the replanned version | %zu | %.3f | %.3f | %.3f |\n",
          sc->name.c_str(), wl.size(), percentile(wl, 0.5), percentile(wl, 0.99),
          percentile(wl, 1.0));
      std::fflush(stdout);
    }

    // Throughput: a burst of harmless updates (R1's path set) to an executing DWR session;
    // each is schema-checked, journaled in SQLite, applied and re-checks the plan.
    json s = http(port, "POST", "/v1/sessions", {{"domain", dwrDomain}, {"state", dwr.state}});
    std::string sid = s["id"];
    http(port, "POST", "/v1/sessions/" + sid + "/execute", {{"goal", dwr.goal}});
    b.nextDispatch(sid);
    auto t0 = Clock::now();
    for (int i = 1; i <= updates; ++i)
      writeWorldUpdate(
          b.updates,
          {{"session", sid},
           {"source", "burst"},
           {"source_seq", i},
           {"changes",
            {{{"entity", "R1"}, {"attribute", "path"}, {i % 2 ? "add" : "remove", "L2"}}}}});
    auto written = Clock::now();
    int64_t seq = 0;
    while (seq < updates && Clock::now() - t0 < std::chrono::seconds(120)) {
      seq = http(port, "GET", "/v1/sessions/" + sid).value("seq", int64_t(0));
      if (seq < updates) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    double secs = std::chrono::duration<double>(Clock::now() - t0).count();
    std::printf(
        "\n| burst | updates | written in s | applied and persisted in s | updates/s | lost |\n");
    std::printf("|:--|--:|--:|--:|--:|--:|\n");
    std::printf("| DWR session executing, SQLite journal | %d | %.3f | %.3f | %.0f | %lld |\n",
                updates, std::chrono::duration<double>(written - t0).count(), secs,
                static_cast<double>(seq) / secs, static_cast<long long>(updates - seq));
    if (seq != updates) rc = 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hatp_dds_bench: %s\n", e.what());
    rc = 1;
  }
  cleanup();
  return rc;
}
