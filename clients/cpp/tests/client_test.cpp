// The C++ client against a real hatpd on an ephemeral port (started once for all tests).
#include "hatp/client/client.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

extern char** environ;

namespace {

using hatp::client::Client;
using hatp::client::Error;
using hatp::client::Event;
using hatp::client::json;
using hatp::client::Millis;
using hatp::client::TransportError;

const std::string kGoal = "Transport(C1,P21); Transport(C2,P22)";

std::string readFile(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class Hatpd {
 public:
  Hatpd() {
    dir_ =
        std::filesystem::temp_directory_path() / ("hatp-cppclient-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_);
    std::string portFile = (dir_ / "port").string();
    std::filesystem::remove(portFile);
    std::vector<std::string> args = {HATPD_PATH,   "--listen",       "127.0.0.1:0",
                                     "--data-dir", dir_.string(),    "--port-file",
                                     portFile,     "--heartbeat-ms", "500"};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    std::string log = (dir_ / "log.txt").string();
    posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    if (posix_spawn(&pid_, HATPD_PATH, &actions, nullptr, argv.data(), environ) != 0)
      throw std::runtime_error("cannot start " + std::string(HATPD_PATH));
    posix_spawn_file_actions_destroy(&actions);
    for (int i = 0; i < 1000; ++i) {
      std::string port = readFile(portFile);
      if (!port.empty() && port.back() == '\n') {
        url_ = "http://127.0.0.1:" + port.substr(0, port.size() - 1);
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    throw std::runtime_error("hatpd did not start: " + readFile(log));
  }
  ~Hatpd() {
    ::kill(pid_, SIGTERM);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    std::filesystem::remove_all(dir_);
  }
  const std::string& url() const { return url_; }

 private:
  std::filesystem::path dir_;
  pid_t pid_ = 0;
  std::string url_;
};

Hatpd* server = nullptr;

class ClientTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!server) server = new Hatpd();
  }
  Client c{server ? server->url() : "http://127.0.0.1:1", "", Millis(20000)};
  std::string dwrState =
      readFile(std::filesystem::path(HATP_SOURCE_DIR) / "examples/dwr/problem.hatp");

  std::string newDwrSession(const std::string& name) {
    return c.createSession(
        {{"domain", c.findSession("dwr")["domain"]}, {"name", name}, {"state", dwrState}})["id"];
  }
};

TEST_F(ClientTest, SimpleRoutes) {
  EXPECT_EQ(c.health()["status"], "ok");
  EXPECT_EQ(c.version()["api"], "v1");
  json sessions = c.listSessions();
  ASSERT_GE(sessions.size(), 2u);
  json dwr = c.getSession(c.findSession("dwr")["id"]);
  EXPECT_EQ(dwr["world"]["R1"]["@type"], "Agent");
  EXPECT_GE(c.listDomains().size(), 2u);
}

TEST_F(ClientTest, ErrorsCarryTheServersErrorObject) {
  try {
    c.createDomain("factdatabase {\n  define entityType A\n}", "bad");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), 400);
    EXPECT_EQ(e.code(), "invalid_domain");
    EXPECT_EQ(e.details()["diagnostics"][0]["line"], 3);
  }
  try {
    c.requestPlan("s2", kGoal, {{"mode", "fastest"}});
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), "invalid_request");
    EXPECT_EQ(e.details()["path"], "/options/mode");
  }
  EXPECT_THROW(c.getSession("s999999"), Error);
  EXPECT_THROW(Client("http://127.0.0.1:1", "", Millis(2000)).health(), TransportError);
  EXPECT_THROW(Client("https://x"), std::invalid_argument);
}

TEST_F(ClientTest, PlanFollowEventsUpdateReplanAndResume) {
  std::string sid = newDwrSession("cpp-events");
  auto events = c.events(sid);
  ASSERT_TRUE(events->waitConnected(Millis(10000)));
  json job = c.requestPlan(sid, kGoal);
  auto found =
      events->waitFor([](const Event& e) { return e.type == "plan_found"; }, Millis(30000));
  ASSERT_TRUE(found);
  EXPECT_EQ(found->data["plan"], job["id"]);
  EXPECT_EQ(found->data["cost"], 21);
  json plan = c.waitPlan(job["id"]);
  EXPECT_EQ(plan["result"]["streams"].size(), 3u);

  c.postUpdate(sid, {{"source", "tracker"},
                     {"changes",
                      {{{"entity", "R1"}, {"attribute", "at"}, {"value", "L2"}},
                       {{"entity", "L1"}, {"attribute", "occupied"}, {"value", false}},
                       {{"entity", "L2"}, {"attribute", "occupied"}, {"value", true}}}}});
  auto invalid =
      events->waitFor([](const Event& e) { return e.type == "plan_invalidated"; }, Millis(30000));
  ASSERT_TRUE(invalid);
  auto replanned =
      events->waitFor([](const Event& e) { return e.type == "replanned"; }, Millis(30000));
  ASSERT_TRUE(replanned);
  EXPECT_EQ(replanned->data["replaces"], job["id"]);
  json fresh = c.waitPlan(replanned->data["plan"]);
  EXPECT_EQ(fresh["result"]["cost"], 24);
  EXPECT_EQ(fresh["result"]["actions"][0]["name"], "Move");
  uint64_t last = *events->lastEventId();
  EXPECT_EQ(replanned->id, last);
  events->close();

  hatp::client::EventStreamOptions resume;
  resume.lastEventId = last - 2;
  auto again = c.events(sid, resume);
  auto a = again->next(Millis(10000)), b = again->next(Millis(10000));
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->id, last - 1);
  EXPECT_EQ(b->id, last);
  EXPECT_EQ(b->type, "replanned");
  c.deleteSession(sid);
  auto closed = again->waitFor([](const Event& e) { return e.type == "closed"; }, Millis(10000));
  ASSERT_TRUE(closed);
  EXPECT_FALSE(closed->id);
  EXPECT_FALSE(again->next(Millis(100)));
  EXPECT_TRUE(again->ended());
}

TEST_F(ClientTest, DroppedConnectionResumesWithoutLossOrRepeat) {
  std::string sid = newDwrSession("cpp-reconnect");
  hatp::client::EventStreamOptions o;
  o.retry = Millis(50);
  auto events = c.events(sid, o);
  ASSERT_TRUE(events->waitConnected(Millis(10000)));
  std::vector<Event> seen;
  for (int i = 0; i < 6; ++i) {
    c.postUpdate(
        sid, {{"changes", {{{"entity", "L2"}, {"attribute", "occupied"}, {"value", i % 2 == 0}}}}});
    if (i == 2) {
      auto e = events->next(Millis(10000));
      ASSERT_TRUE(e);
      seen.push_back(*e);
      events->dropConnection();
    }
  }
  while (seen.size() < 6) {
    auto e = events->next(Millis(10000));
    ASSERT_TRUE(e) << "after " << seen.size() << " events";
    seen.push_back(*e);
  }
  for (size_t i = 0; i < seen.size(); ++i) {
    EXPECT_EQ(seen[i].type, "update_applied");
    EXPECT_EQ(seen[i].data["seq"], i + 1);
  }
  EXPECT_GE(events->connections(), 2);
  events->close();
  c.deleteSession(sid);
}

TEST_F(ClientTest, HeartbeatsKeepAQuietStreamOpen) {
  std::string sid = newDwrSession("cpp-quiet");
  hatp::client::EventStreamOptions o;
  o.idleTimeout = Millis(2000);  // heartbeats come every 500 ms
  auto events = c.events(sid, o);
  ASSERT_TRUE(events->waitConnected(Millis(10000)));
  EXPECT_FALSE(events->next(Millis(2500)));
  EXPECT_EQ(events->connections(), 1);
  c.deleteSession(sid);
}

TEST_F(ClientTest, EventsOfAnUnknownSessionThrowOnce) {
  auto events = c.events("s999999");
  try {
    events->next(Millis(10000));
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), 404);
    EXPECT_EQ(e.code(), "not_found");
  }
  EXPECT_TRUE(events->ended());
}

TEST_F(ClientTest, CancelAndStatelessPlan) {
  json d = c.createDomain(
      "factdatabase { define entityAttributes Agent { dynamic atom int n; } X = new Agent; }\n"
      "HTN { action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; }\n"
      "  method Forever(Agent X) { goal { false; };\n"
      "    { preconditions {}; subtasks { 1: step(X); 2: Forever(X) > 1; }; }\n"
      "    { preconditions {}; subtasks { 1: step(X); 2: step(X) > 1; 3: Forever(X) > 2; }; } } }",
      "loop-cpp");
  std::string sid = c.createSession({{"domain", d["id"]}})["id"];
  json job = c.requestPlan(sid, "Forever(X)", {{"time_limit_ms", 60000}, {"depth_limit", 1000000}});
  EXPECT_EQ(c.cancelPlan(job["id"])["status"], "cancelling");
  EXPECT_EQ(c.waitPlan(job["id"], Millis(20000))["status"], "cancelled");
  try {
    c.cancelPlan(job["id"]);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), 409);
    EXPECT_EQ(e.code(), "finished");
  }
  c.deleteSession(sid);
  c.deleteDomain(d["id"]);

  std::string source = c.getDomain(c.findSession("dwr")["domain"])["source"];
  json r = c.plan({{"domain", source}, {"state", dwrState}, {"goal", kGoal}});
  EXPECT_EQ(r["status"], "optimal");
  EXPECT_EQ(r["cost"], 21);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  int rc = RUN_ALL_TESTS();
  delete server;
  return rc;
}
