#include "hatp/dds/dds_bridge.hpp"

#include <spdlog/spdlog.h>

#include "hatp/server/validation.hpp"

namespace hatp::dds {

using nlohmann::json;

DdsBridge::DdsBridge(server::Service& service, const DdsOptions& options)
    : service_(service), participant_(options) {
  updates_ = participant_.reader(Topic::WorldUpdate);
  statuses_ = participant_.reader(Topic::ActionStatus);
  versions_ = participant_.writer(Topic::PlanVersion);
  dispatches_ = participant_.writer(Topic::PlanDispatch);
  acks_ = participant_.writer(Topic::UpdateAck);
  waitset_ = check(dds_create_waitset(participant_.entity()), "dds_create_waitset");
  guard_ = check(dds_create_guardcondition(participant_.entity()), "dds_create_guardcondition");
  check(dds_waitset_attach(waitset_, guard_, 0), "dds_waitset_attach");
  for (dds_entity_t r : {updates_, statuses_}) {
    dds_entity_t cond =
        check(dds_create_readcondition(r, DDS_ANY_STATE), "dds_create_readcondition");
    check(dds_waitset_attach(waitset_, cond, r), "dds_waitset_attach");
  }
}

DdsBridge::~DdsBridge() {
  stop();
}

void DdsBridge::start() {
  thread_ = std::thread([this] { run(); });
}

void DdsBridge::stop() {
  if (stopping_.exchange(true)) return;
  dds_set_guardcondition(guard_, true);
  if (thread_.joinable()) thread_.join();
}

void DdsBridge::run() {
  dds_attach_t triggered[4];
  while (!stopping_) {
    dds_return_t n = dds_waitset_wait(waitset_, triggered, 4, DDS_INFINITY);
    if (stopping_) break;
    if (n < 0) {
      spdlog::error("dds: waitset: {}", dds_strretcode(n));
      break;
    }
    // World updates first: a status often refers to a world the same source just reported.
    takeAll<hatp_dds_WorldUpdate>(updates_, [&](const auto& u) { onUpdate(u); });
    takeAll<hatp_dds_ActionStatus>(statuses_, [&](const auto& s) { onStatus(s); });
    flush();
  }
}

// What arrived together is applied in arrival order, one group (one journal commit) per run of
// samples for the same session.
namespace {
// The Service's error message ("unknown entity 'NOPE' (at /changes/0)") for the sample's writer.
std::string errorText(const json& body) {
  const json& e = body.contains("error") ? body["error"] : body;
  if (e.is_object() && e.contains("message") && e["message"].is_string()) return e["message"];
  return body.dump();
}
}  // namespace

void DdsBridge::flush() {
  size_t i = 0;
  while (i < pending_.size()) {
    size_t j = i;
    std::vector<json> bodies;
    while (j < pending_.size() && pending_[j].session == pending_[i].session &&
           bodies.size() < kMaxGroup)
      bodies.push_back(std::move(pending_[j++].body));
    std::vector<server::Response> rs = service_.updateGroup(pending_[i].session, bodies);
    for (size_t k = 0; k < rs.size(); ++k) {
      const Pending& p = pending_[i + k];
      const json& r = rs[k].body;
      if (rs[k].status != 200) {
        reject(p.session, p.what, r.dump(), p.key, errorText(r));
      } else if (r.value("applied", false)) {
        ++counters_.applied;
        answer({p.key, hatp_dds_UPDATE_APPLIED, r.value("seq", int64_t(0)), 0, ""});
      } else {
        ++counters_.duplicates;
        answer({p.key, hatp_dds_UPDATE_DUPLICATE, r.value("seq", int64_t(0)),
                r.value("last_source_seq", int64_t(0)), r.value("reason", "")});
      }
    }
    i = j;
  }
  pending_.clear();
}

void DdsBridge::answer(Ack ack) {
  try {
    writeUpdateAck(acks_, ack);
  } catch (const DdsError& e) {
    // The writer times out and may publish again (then answered as a duplicate).
    spdlog::warn("dds: answering {}: {}", describeAckKey(ack.key), e.what());
    return;
  }
  answered_.push_back(std::move(ack.key));
  if (answered_.size() > kAcksKept) {
    unregisterUpdateAck(acks_, answered_.front());
    answered_.pop_front();
  }
}

void DdsBridge::reject(const std::string& session, const std::string& what, const std::string& why,
                       const AckKey& key, std::string told) {
  ++counters_.rejected;
  spdlog::warn("dds: {} rejected: {}", what, why);
  if (auto log = service_.events(session))
    log->publish("update_rejected", {{"via", "dds"}, {"sample", what}, {"error", why}});
  answer({key, hatp_dds_UPDATE_REJECTED, 0, 0, told.empty() ? why : std::move(told)});
}

void DdsBridge::apply(const std::string& session, json body, const std::string& what, AckKey key) {
  if (auto v = server::validateRequest("update_request", body))
    return reject(session, what,
                  "does not match update_request at '" + (v->path.empty() ? "/" : v->path) +
                      "': " + v->message,
                  key);
  pending_.push_back({session, std::move(body), what, std::move(key)});
}

void DdsBridge::onUpdate(const hatp_dds_WorldUpdate& u) {
  std::string session = u.session ? u.session : "";
  std::string what = describeSample(u);
  json body;
  std::string error;
  if (!worldUpdateToRequest(u, body, error)) return reject(session, what, error, ackKeyOf(u));
  apply(session, body, what, ackKeyOf(u));
}

void DdsBridge::onStatus(const hatp_dds_ActionStatus& s) {
  std::string session = s.session ? s.session : "";
  std::string what = describeSample(s);
  json body;
  std::string error;
  if (!actionStatusToRequest(s, body, error)) return reject(session, what, error, ackKeyOf(s));
  apply(session, body, what, ackKeyOf(s));
}

void DdsBridge::planVersion(const PlanVersionInfo& p) {
  SampleArena arena;
  hatp_dds_PlanVersion s{};
  s.session = arena.str(p.session);
  s.plan = arena.str(p.plan);
  s.version = p.version;
  s.goal = arena.str(p.goal);
  s.state = static_cast<hatp_dds_PlanState>(p.state);
  s.reason = arena.str(p.reason);
  s.replaces = arena.str(p.replaces);
  const auto& actions = p.steps->actions;
  auto* as = arena.buffer<hatp_dds_PlanAction>(actions.size());
  for (size_t i = 0; i < actions.size(); ++i) {
    as[i] = hatp_dds_PlanAction{};
    as[i].id = static_cast<int32_t>(actions[i].id);
    as[i].name = arena.str(actions[i].name);
    as[i].args = arena.strings(actions[i].args);
    as[i].agents = arena.strings(actions[i].agents);
    as[i].cost = actions[i].cost;
    as[i].duration = actions[i].duration;
  }
  s.actions._buffer = as;
  s.actions._length = s.actions._maximum = static_cast<uint32_t>(actions.size());
  const auto& order = p.steps->order;
  auto* os = arena.buffer<hatp_dds_Ordering>(order.size());
  for (size_t i = 0; i < order.size(); ++i)
    os[i] = {static_cast<int32_t>(order[i].first), static_cast<int32_t>(order[i].second)};
  s.order._buffer = os;
  s.order._length = s.order._maximum = static_cast<uint32_t>(order.size());
  auto* ds = arena.buffer<int32_t>(p.done.size());
  for (size_t i = 0; i < p.done.size(); ++i) ds[i] = static_cast<int32_t>(p.done[i]);
  s.done._buffer = ds;
  s.done._length = s.done._maximum = static_cast<uint32_t>(p.done.size());
  s.timestamp_ns = p.timestampNs;
  dds_return_t rc = dds_write(versions_, &s);
  if (rc < 0) spdlog::error("dds: writing PlanVersion {}: {}", p.plan, dds_strretcode(rc));
}

void DdsBridge::dispatch(const PlanVersionInfo& p, const AgentDispatch& d) {
  SampleArena arena;
  hatp_dds_PlanDispatch s{};
  s.session = arena.str(d.session);
  s.agent = arena.str(d.agent);
  s.plan = arena.str(d.plan);
  s.version = d.version;
  s.state = static_cast<hatp_dds_PlanState>(d.state);
  const auto& actions = p.steps->actions;
  auto* rs = arena.buffer<hatp_dds_DispatchedAction>(d.ready.size());
  for (size_t i = 0; i < d.ready.size(); ++i) {
    const ExecAction& a = actions[d.ready[i]];
    rs[i] = hatp_dds_DispatchedAction{};
    rs[i].id = static_cast<int32_t>(a.id);
    rs[i].name = arena.str(a.name);
    rs[i].args = arena.strings(a.args);
    rs[i].agents = arena.strings(a.agents);
    rs[i].actor = !a.agents.empty() && a.agents[0] == d.agent;
  }
  s.ready._buffer = rs;
  s.ready._length = s.ready._maximum = static_cast<uint32_t>(d.ready.size());
  auto* run = arena.buffer<int32_t>(d.running.size());
  for (size_t i = 0; i < d.running.size(); ++i) run[i] = static_cast<int32_t>(d.running[i]);
  s.running._buffer = run;
  s.running._length = s.running._maximum = static_cast<uint32_t>(d.running.size());
  s.remaining = static_cast<int32_t>(d.remaining);
  s.dispatch_seq = d.dispatchSeq;
  s.timestamp_ns = d.timestampNs;
  dds_return_t rc = dds_write(dispatches_, &s);
  if (rc < 0) spdlog::error("dds: writing PlanDispatch {}: {}", d.agent, dds_strretcode(rc));
}

}  // namespace hatp::dds
