// hatp-dds: publishes world updates and action statuses on hatp's DDS topics, prints plan
// versions and dispatches as JSON lines, and plays a simulated agent that executes what it is
// dispatched. For people and tests; docs/dds.md.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <thread>

#include "hatp/dds/dds_common.hpp"
#include "hatp/server/json_body.hpp"

using namespace hatp::dds;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

void printLine(const json& j) {
  std::string s = j.dump();
  std::fwrite(s.data(), 1, s.size(), stdout);
  std::fputc('\n', stdout);
  std::fflush(stdout);
}

// "E.attr=VALUE": VALUE is JSON when it parses as JSON, otherwise a string (R1.at=L2).
json parseAssignment(const std::string& text, const char* key) {
  size_t eq = text.find('='), dot = text.find('.');
  if (eq == std::string::npos || dot == std::string::npos || dot > eq)
    throw std::invalid_argument("'" + text + "': expected ENTITY.ATTRIBUTE=VALUE");
  std::string valueText = text.substr(eq + 1);
  auto parsed = hatp::server::parseJsonBody(valueText);
  json value = parsed ? std::move(*parsed) : json(valueText);
  return {{"entity", text.substr(0, dot)},
          {"attribute", text.substr(dot + 1, eq - dot - 1)},
          {key, value}};
}

// Waits until `writer` has `n` matched readers; false on timeout.
bool waitForReaders(dds_entity_t writer, uint32_t n, int64_t timeoutMs) {
  auto deadline = Clock::now() + std::chrono::milliseconds(timeoutMs);
  while (true) {
    dds_publication_matched_status_t st;
    check(dds_get_publication_matched_status(writer, &st), "dds_get_publication_matched_status");
    if (st.current_count >= n) return true;
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

struct Common {
  DdsOptions dds;
  uint32_t waitReaders = 1;
  int64_t timeoutMs = 10000;
  bool noAck = false;  // old behaviour: DDS-level acknowledgements of any reader suffice
};

// Exit codes of the publishing commands (docs/dds.md).
constexpr int kExitUnanswered = 3, kExitRejected = 4;

// Gives every sample a timestamp (distinct within the batch): with its source and source_seq
// it names the sample in hatpd's answer.
void stampAll(std::vector<json>& samples) {
  int64_t last = 0;
  for (auto& s : samples) {
    if (!s.is_object()) continue;  // the write names the problem
    if (!s.contains("timestamp_ns")) s["timestamp_ns"] = std::max(nowNs(), last + 1);
    if (s["timestamp_ns"].is_number_integer()) last = s["timestamp_ns"].get<int64_t>();
  }
}

// Waits for hatpd's UpdateAck of every key in `expected`; prints each answer as a JSON line.
// Exit code: 0 when all were applied (or duplicates), 4 when one was rejected, 3 when one
// did not come within the time limit.
int awaitAnswers(const Common& c, Participant& p, dds_entity_t acks,
                 const std::vector<AckKey>& expected) {
  std::map<AckKey, Ack> got;
  std::set<AckKey> wanted(expected.begin(), expected.end());
  dds_entity_t ws = check(dds_create_waitset(p.entity()), "dds_create_waitset");
  dds_entity_t cond = check(dds_create_readcondition(acks, DDS_ANY_STATE), "readcondition");
  check(dds_waitset_attach(ws, cond, acks), "dds_waitset_attach");
  auto deadline = Clock::now() + std::chrono::milliseconds(c.timeoutMs);
  while (true) {
    takeAll<hatp_dds_UpdateAck>(acks, [&](const auto& sample) {
      Ack a = ackFrom(sample);
      if (wanted.count(a.key) && !got.count(a.key)) {
        printLine(ackToJson(a));
        got.emplace(a.key, std::move(a));
      }
    });
    if (got.size() == wanted.size() || Clock::now() >= deadline) break;
    auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - Clock::now());
    dds_waitset_wait(ws, nullptr, 0, std::max<int64_t>(0, left.count()));
  }
  int rc = 0;
  std::vector<std::string> missing;
  for (const auto& k : wanted) {
    auto it = got.find(k);
    if (it == got.end()) {
      missing.push_back(describeAckKey(k));
    } else if (it->second.outcome == hatp_dds_UPDATE_REJECTED) {
      std::cerr << "hatp-dds: hatpd rejected " << describeAckKey(k) << ": " << it->second.reason
                << "\n";
      rc = kExitRejected;
    } else if (it->second.outcome == hatp_dds_UPDATE_DUPLICATE) {
      std::cerr << "hatp-dds: " << describeAckKey(k)
                << ": already applied or superseded, nothing changed (last source_seq "
                << it->second.lastSourceSeq << ")\n";
    }
  }
  if (!missing.empty()) {
    std::cerr << "hatp-dds: no answer from hatpd within " << c.timeoutMs << " ms for "
              << missing.size() << " of " << wanted.size() << " samples:";
    for (const auto& m : missing) std::cerr << " " << m;
    std::cerr << "\n";
    if (rc == 0) rc = kExitUnanswered;
  }
  return rc;
}

// Publishes `samples` with `write`, after `waitReaders` readers matched, and waits until
// hatpd answered each (UpdateAck), the process keeping its writer meanwhile so that a hatpd
// that (re)starts in the meantime still receives them. Exit code.
template <class W, class K>
int publishAll(const Common& c, Topic topic, std::vector<json> samples, W write, K keyOf) {
  stampAll(samples);
  Participant p(c.dds);
  // The answers' reader before the writer: hatpd may answer as soon as it sees the writer.
  dds_entity_t acks = c.noAck ? 0 : p.reader(Topic::UpdateAck);
  dds_entity_t w = p.writer(topic);
  if (c.waitReaders > 0 && !waitForReaders(w, c.waitReaders, c.timeoutMs)) {
    std::cerr << "hatp-dds: no subscriber (hatpd --dds) within " << c.timeoutMs << " ms\n";
    return kExitUnanswered;
  }
  std::vector<AckKey> keys;
  for (const auto& s : samples) {
    write(w, s);  // throws std::invalid_argument with the JSON path
    keys.push_back(keyOf(s));
  }
  if (!c.noAck) return awaitAnswers(c, p, acks, keys);
  dds_return_t rc = dds_wait_for_acks(w, DDS_MSECS(c.timeoutMs));
  if (rc < 0) {
    std::cerr << "hatp-dds: samples not acknowledged: " << dds_strretcode(rc) << "\n";
    return kExitUnanswered;
  }
  return 0;
}

// ------------------------------------------------------------------ watch

int watch(const Common& c, const std::string& session, const std::string& agent,
          const std::vector<std::string>& topics, int64_t count, const std::string& untilState) {
  Participant p(c.dds);
  std::set<std::string> wanted(topics.begin(), topics.end());
  dds_entity_t ws = check(dds_create_waitset(p.entity()), "dds_create_waitset");
  dds_entity_t dispatches = 0, versions = 0, updates = 0, statuses = 0;
  auto attach = [&](dds_entity_t r) {
    dds_entity_t cond = check(dds_create_readcondition(r, DDS_ANY_STATE), "readcondition");
    check(dds_waitset_attach(ws, cond, r), "dds_waitset_attach");
    return r;
  };
  if (wanted.count("dispatch")) dispatches = attach(p.reader(Topic::PlanDispatch));
  if (wanted.count("version")) versions = attach(p.reader(Topic::PlanVersion));
  if (wanted.count("update")) updates = attach(p.reader(Topic::WorldUpdate));
  if (wanted.count("status")) statuses = attach(p.reader(Topic::ActionStatus));
  int64_t printed = 0;
  bool reached = false;
  auto deadline = Clock::now() + std::chrono::milliseconds(c.timeoutMs);
  auto emit = [&](json j) {
    if (!session.empty() && j.value("session", "") != session) return;
    if (!agent.empty() && j.contains("agent") && j["agent"] != agent) return;
    printLine(j);
    ++printed;
    if (!untilState.empty() && j.value("state", "") == untilState) reached = true;
  };
  while (Clock::now() < deadline) {
    if (count > 0 && printed >= count) return 0;
    if (reached) return 0;
    auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - Clock::now());
    dds_waitset_wait(ws, nullptr, 0, std::max<int64_t>(0, left.count()));
    if (versions)
      takeAll<hatp_dds_PlanVersion>(versions, [&](const auto& s) { emit(planVersionToJson(s)); });
    if (dispatches)
      takeAll<hatp_dds_PlanDispatch>(dispatches,
                                     [&](const auto& s) { emit(planDispatchToJson(s)); });
    if (updates)
      takeAll<hatp_dds_WorldUpdate>(updates, [&](const auto& s) {
        json j = worldUpdateToJson(s);
        j["topic"] = "WorldUpdate";
        emit(j);
      });
    if (statuses)
      takeAll<hatp_dds_ActionStatus>(statuses, [&](const auto& s) {
        json j = actionStatusToJson(s);
        j["topic"] = "ActionStatus";
        emit(j);
      });
  }
  // Without --count or --until the watch ends with its time limit: that is success.
  if (count > 0) return printed >= count ? 0 : 1;
  if (!untilState.empty()) return reached ? 0 : 1;
  return 0;
}

// ------------------------------------------------------------------ agent

struct AgentOptions {
  std::string session, agent;
  int64_t actionMs = 20;
  std::string failName;  // fail the first action of this name
  int failNth = 1;       // ... the n-th one
  std::string failReason = "simulated failure";
  bool keepGoing = false;  // on a failed plan, keep waiting for a new version
};

// Executes what the agent is dispatched: one action at a time, started then succeeded after
// `actionMs` (or failed, once, as asked). Ends when the session's plan is completed.
int agent(const Common& c, const AgentOptions& o) {
  Participant p(c.dds);
  dds_entity_t dispatches = p.reader(Topic::PlanDispatch);
  dds_entity_t versions = p.reader(Topic::PlanVersion);
  dds_entity_t statuses = p.writer(Topic::ActionStatus);
  dds_entity_t ws = check(dds_create_waitset(p.entity()), "dds_create_waitset");
  for (dds_entity_t r : {dispatches, versions}) {
    dds_entity_t cond = check(dds_create_readcondition(r, DDS_ANY_STATE), "readcondition");
    check(dds_waitset_attach(ws, cond, r), "dds_waitset_attach");
  }
  std::optional<json> dispatch;  // the latest dispatch for this agent
  std::string currentPlan, planState;
  std::set<std::pair<std::string, int>> begun;
  struct Busy {
    std::string plan;
    int action;
    std::string name;
    Clock::time_point until;
  };
  std::optional<Busy> busy;
  int seenFailName = 0;
  bool failedOnce = false;
  auto deadline = Clock::now() + std::chrono::milliseconds(c.timeoutMs);
  auto report = [&](const Busy& b, const char* status, const std::string& reason) {
    json st = {{"session", o.session},
               {"plan", b.plan},
               {"action", b.action},
               {"agent", o.agent},
               {"status", status}};
    if (!reason.empty()) st["reason"] = reason;
    int64_t t = nowNs();  // before the write: the report cannot be heard earlier
    writeActionStatus(statuses, st);
    printLine({{"agent", o.agent},
               {"event", status},
               {"plan", b.plan},
               {"action", b.action},
               {"name", b.name},
               {"t_ns", t}});
  };
  while (Clock::now() < deadline) {
    auto wake = busy ? std::min(busy->until, deadline) : deadline;
    auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(wake - Clock::now());
    dds_waitset_wait(ws, nullptr, 0, std::max<int64_t>(0, left.count()));
    takeAll<hatp_dds_PlanVersion>(versions, [&](const auto& s) {
      json v = planVersionToJson(s);
      if (v["session"] != o.session) return;
      currentPlan = v["plan"];
      planState = v["state"];
    });
    takeAll<hatp_dds_PlanDispatch>(dispatches, [&](const auto& s) {
      json d = planDispatchToJson(s);
      if (d["session"] == o.session && d["agent"] == o.agent) dispatch = d;
    });
    if (busy && Clock::now() >= busy->until) {
      bool fail = false;
      if (!o.failName.empty() && !failedOnce && busy->name == o.failName &&
          ++seenFailName == o.failNth)
        fail = failedOnce = true;
      report(*busy, fail ? "failed" : "succeeded", fail ? o.failReason : "");
      busy.reset();
    }
    if (!busy && planState == "completed") {
      printLine({{"agent", o.agent}, {"event", "completed"}, {"plan", currentPlan}});
      return 0;
    }
    if (!busy && planState == "failed" && !o.keepGoing) {
      printLine({{"agent", o.agent}, {"event", "plan_failed"}, {"plan", currentPlan}});
      return 1;
    }
    if (busy || !dispatch) continue;
    // Only the current version's work (a dispatch may be older than the version heard).
    if (!currentPlan.empty() && (*dispatch)["plan"] != currentPlan) continue;
    for (const auto& a : (*dispatch)["ready"]) {
      if (!a.value("actor", false)) continue;  // a partner of a joint action waits
      std::string plan = (*dispatch)["plan"];
      int id = a["id"];
      if (!begun.insert({plan, id}).second) continue;
      busy = Busy{plan, id, a["name"], Clock::now() + std::chrono::milliseconds(o.actionMs)};
      report(*busy, "started", "");
      break;
    }
  }
  printLine({{"agent", o.agent}, {"event", "timeout"}, {"plan", currentPlan}});
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hatp-dds: publish updates and statuses, print plans and dispatches (DDS)"};
  app.require_subcommand(1);
  Common c;
  app.add_option("--domain", c.dds.domain, "DDS domain id (default 0)");
  app.add_option("--partition", c.dds.partition, "DDS partition (default: none)");
  app.add_option("--timeout-ms", c.timeoutMs, "give up after this long (default 10000)");
  app.add_option("--wait-readers", c.waitReaders,
                 "publish once this many subscribers matched (default 1; 0: at once)");
  app.add_option("--security", c.dds.securityDir,
                 "DDS Security: certificates and signed governance/permissions in this directory");
  app.add_flag("--no-ack", c.noAck,
               "do not wait for hatpd's answers (UpdateAck), only for any reader's DDS "
               "acknowledgement");

  auto* update = app.add_subcommand("update", "publish a WorldUpdate");
  std::string session, source = "hatp-dds", jsonBody;
  int64_t sourceSeq = 0, seq = 0;
  std::vector<std::string> sets, adds, removes, observe;
  update->add_option("--session", session, "session id")->required();
  update->add_option("--source", source, "source name (default hatp-dds)");
  update->add_option("--source-seq", sourceSeq, "this source's update number (1, 2, ...)");
  update->add_option("--seq", seq, "session sequence number (as the HTTP field seq)");
  update->add_option("--set", sets, "ENTITY.ATTRIBUTE=VALUE (VALUE: JSON or a bare string)");
  update->add_option("--add", adds, "ENTITY.ATTRIBUTE=ELEMENT (sets)");
  update->add_option("--remove", removes, "ENTITY.ATTRIBUTE=ELEMENT (sets)");
  update->add_option("--observe", observe, "AGENT:ENTITY.ATTRIBUTE=VALUE (a belief)");
  update->add_option("--json", jsonBody,
                     "the update as JSON: {\"changes\": [...], \"observations\": [...], "
                     "\"occupancy\": [...]} (big clouds: use publish, one JSON line on stdin)");

  auto* status = app.add_subcommand("status", "publish an ActionStatus");
  std::string plan, state, reason, agentName;
  int action = -1;
  bool skipEffects = false;
  status->add_option("--session", session, "session id")->required();
  status->add_option("--plan", plan, "plan id")->required();
  status->add_option("--action", action, "action index in the plan")->required();
  status->add_option("--status", state, "started, succeeded or failed")
      ->required()
      ->check(CLI::IsMember({"started", "succeeded", "failed"}));
  status->add_option("--reason", reason, "why it failed");
  status->add_option("--agent", agentName, "the reporting agent");
  status->add_flag("--skip-effects", skipEffects, "do not apply the action's effects");

  auto* publish = app.add_subcommand(
      "publish", "publish JSON lines from stdin: {\"topic\": \"update\"|\"status\", ...}");

  auto* watchCmd = app.add_subcommand("watch", "print samples as JSON lines");
  std::vector<std::string> topics = {"version", "dispatch"};
  int64_t count = 0;
  std::string untilState;
  watchCmd->add_option("--session", session, "only this session");
  watchCmd->add_option("--agent", agentName, "only dispatches to this agent");
  watchCmd->add_option("--topics", topics, "version, dispatch, update, status")->delimiter(',');
  watchCmd->add_option("--count", count, "stop after this many samples");
  watchCmd->add_option("--until", untilState,
                       "stop at the first sample in this plan state (e.g. completed)");

  auto* agentCmd = app.add_subcommand("agent", "simulated agent: executes its dispatches");
  AgentOptions ao;
  agentCmd->add_option("--session", ao.session, "session id")->required();
  agentCmd->add_option("--agent", ao.agent, "agent name (as in the plan)")->required();
  agentCmd->add_option("--action-ms", ao.actionMs, "time each action takes (default 20)");
  agentCmd->add_option("--fail", ao.failName, "report the first action of this name failed");
  agentCmd->add_option("--fail-nth", ao.failNth, "... the n-th one instead (default 1)");
  agentCmd->add_option("--fail-reason", ao.failReason, "reason reported with the failure");
  agentCmd->add_flag("--keep-going", ao.keepGoing, "wait for a new plan when execution fails");

  CLI11_PARSE(app, argc, argv);
  try {
    if (*update) {
      auto parsed = jsonBody.empty() ? std::optional<json>(json::object())
                                     : hatp::server::parseJsonBody(jsonBody);
      json u = parsed ? std::move(*parsed) : json();
      if (!u.is_object()) {
        std::cerr << "hatp-dds: --json is not a JSON object\n";
        return 2;
      }
      u["session"] = session;
      u["source"] = source;
      if (sourceSeq > 0) u["source_seq"] = sourceSeq;
      if (seq > 0) u["seq"] = seq;
      if (!u.contains("changes")) u["changes"] = json::array();
      for (const auto& s : sets) u["changes"].push_back(parseAssignment(s, "value"));
      for (const auto& s : adds) u["changes"].push_back(parseAssignment(s, "add"));
      for (const auto& s : removes) u["changes"].push_back(parseAssignment(s, "remove"));
      for (const auto& s : observe) {
        size_t colon = s.find(':');
        if (colon == std::string::npos)
          throw std::invalid_argument("--observe " + s + ": AGENT:...");
        json o = parseAssignment(s.substr(colon + 1), "value");
        o["agent"] = s.substr(0, colon);
        if (!u.contains("observations")) u["observations"] = json::array();
        u["observations"].push_back(o);
      }
      return publishAll(c, Topic::WorldUpdate, {u}, writeWorldUpdate, worldUpdateAckKey);
    }
    if (*status) {
      json st = {{"session", session}, {"plan", plan}, {"action", action}, {"status", state}};
      if (!reason.empty()) st["reason"] = reason;
      if (!agentName.empty()) st["agent"] = agentName;
      if (skipEffects) st["skip_effects"] = true;
      return publishAll(c, Topic::ActionStatus, {st}, writeActionStatus, actionStatusAckKey);
    }
    if (*publish) {
      PublishLines lines = readPublishLines(std::cin);  // throws std::invalid_argument
      int rc = 0;
      if (!lines.updates.empty())
        rc = publishAll(c, Topic::WorldUpdate, lines.updates, writeWorldUpdate, worldUpdateAckKey);
      if (rc == 0 && !lines.statuses.empty())
        rc = publishAll(c, Topic::ActionStatus, lines.statuses, writeActionStatus,
                        actionStatusAckKey);
      return rc;
    }
    if (*watchCmd) return watch(c, session, agentName, topics, count, untilState);
    if (*agentCmd) return agent(c, ao);
  } catch (const std::invalid_argument& e) {
    std::cerr << "hatp-dds: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "hatp-dds: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
