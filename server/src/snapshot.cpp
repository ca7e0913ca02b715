// Session snapshots (issue 16, defect 12): a session's state as one record of the store, so that
// recovery starts from it and replays only the journal after it; and the retention of the
// journal and of old plan versions behind it (docs/api.md, "Durability").
//
// What a snapshot holds is what the replay of the journal rebuilds: the world, every agent's
// beliefs, the execution bookkeeping (action runs of every plan, the done set of the current
// plan), the last seq and each source's last source_seq, the count of updates applied. What the
// replay does not rebuild is not in it either: the current plan, its goal and options come from
// the plan records, and `invalid` is decided again after the tail is replayed, as at a full
// recovery. Values are written by name (entities, strings, attributes), not by their ids, so
// that a snapshot outlives a change in how a build numbers them.
//
// Crash safety. A snapshot is taken under the session's lock, where every applied update is
// already in the journal, and carries the seq of the last: the snapshot at S plus the journal
// after S is the session. The journal is pruned only after the snapshot is committed, and never
// beyond it; plan records are pruned under the same lock as the snapshot, so that no update
// after it can name a pruned plan (a report on one is refused: no such plan).
#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "responses.hpp"
#include "service_state.hpp"

namespace hatp::server {

namespace {

constexpr int kSnapshotFormat = 1;
constexpr size_t kPruneRound = 2000;  // journal rows deleted per store call

// A value by name where ids are the model's numbering; raw bits otherwise (a Number is a
// double's bits: exact).
json encodeValue(const Model& m, ValueType type, Value v) {
  if (v == kNull) return nullptr;
  switch (type.kind) {
    case BaseKind::String:
      return v >= 0 && static_cast<size_t>(v) < m.symbols.size() ? json(m.symbols[v]) : json();
    case BaseKind::Entity:
      return v >= 0 && static_cast<size_t>(v) < m.entities.size() ? json(m.entities[v].name)
                                                                  : json();
    default:
      return v;
  }
}

bool decodeValue(const Model& m, ValueType type, const json& j, Value& out) {
  if (j.is_null()) {
    out = kNull;
    return true;
  }
  switch (type.kind) {
    case BaseKind::String:
      out = j.is_string() ? m.findSymbol(j.get<std::string>()) : kNone;
      return out != kNone;
    case BaseKind::Entity:
      out = j.is_string() ? m.findEntity(j.get<std::string>()) : kNone;
      return out != kNone;
    default:
      if (!j.is_number_integer()) return false;
      out = j.get<Value>();
      return true;
  }
}

// {attribute: {entity: value or [elements]}}, every attribute of every entity.
json encodeState(const Model& m, const State& s) {
  json out = json::object();
  for (AttrId a = 0; a < m.attributes.size(); ++a) {
    const AttributeInfo& info = m.attributes[a];
    json values = json::object();
    for (EntityId e = 0; e < m.entities.size(); ++e) {
      if (!m.isInstance(e, info.owner)) continue;
      if (info.isSet) {
        json items = json::array();
        for (Value v : s.set(a, e)) items.push_back(encodeValue(m, info.valueType, v));
        values[m.entities[e].name] = std::move(items);
      } else {
        values[m.entities[e].name] = encodeValue(m, info.valueType, s.atom(a, e));
      }
    }
    out[info.name] = std::move(values);
  }
  return out;
}

// Sets `s` to the encoded state (trailed, then committed). Why not, or empty.
std::string decodeState(const Model& m, const json& j, State& s) {
  if (!j.is_object()) return "not an object";
  for (AttrId a = 0; a < m.attributes.size(); ++a) {
    const AttributeInfo& info = m.attributes[a];
    auto values = j.find(info.name);
    if (values == j.end() || !values->is_object()) return "attribute " + info.name + " missing";
    for (EntityId e = 0; e < m.entities.size(); ++e) {
      if (!m.isInstance(e, info.owner)) continue;
      const std::string& name = m.entities[e].name;
      auto it = values->find(name);
      if (it == values->end()) return info.name + " of " + name + " missing";
      Value v;
      if (info.isSet) {
        if (!it->is_array()) return info.name + " of " + name + ": not a set";
        std::vector<Value> before(s.set(a, e).begin(), s.set(a, e).end());
        for (Value old : before) s.erase(a, e, old);
        for (const json& item : *it) {
          if (!decodeValue(m, info.valueType, item, v))
            return info.name + " of " + name + ": unknown value " + item.dump();
          s.insert(a, e, v);
        }
      } else {
        if (!decodeValue(m, info.valueType, *it, v))
          return info.name + " of " + name + ": unknown value " + it->dump();
        s.assign(a, e, v);
      }
    }
  }
  s.commit();
  return "";
}

// Appends `lines` to `path` and syncs it: what is archived is on disk before it is deleted.
void appendAndSync(const std::filesystem::path& path, const std::string& lines) {
  std::error_code ec;
  std::filesystem::create_directories(path.parent_path(), ec);
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) throw StoreError("archive " + path.string() + ": " + std::strerror(errno));
  size_t done = 0;
  while (done < lines.size()) {
    ssize_t n = ::write(fd, lines.data() + done, lines.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      std::string why = std::strerror(errno);
      ::close(fd);
      throw StoreError("archive " + path.string() + ": " + why);
    }
    done += static_cast<size_t>(n);
  }
  int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) throw StoreError("archive " + path.string() + ": fsync failed");
}

}  // namespace

StoredSnapshot Service::encodeSnapshot(Session& s) {
  const Model& m = *s.model;
  json beliefs = json::object();
  for (auto& [agent, belief] : s.beliefs) beliefs[m.entities[agent].name] = encodeState(m, *belief);
  json runs = json::object();
  for (const auto& [plan, actions] : s.runs) {
    json each = json::object();
    for (const auto& [index, run] : actions)
      each[std::to_string(index)] = run == Session::Run::Started     ? "started"
                                    : run == Session::Run::Succeeded ? "succeeded"
                                                                     : "failed";
    if (!each.empty()) runs[plan] = std::move(each);
  }
  json state = {{"format", kSnapshotFormat},
                {"seq", s.lastSeq},
                {"world", encodeState(m, *s.world)},
                {"beliefs", std::move(beliefs)},
                {"current_plan", s.currentPlan},
                {"done", s.done},
                {"runs", std::move(runs)},
                {"source_seqs", s.sourceSeqs},
                {"updates_applied", s.updatesApplied}};
  StoredSnapshot out{s.id, s.lastSeq, std::move(state), "", nowMs()};
  // The scene: what SessionGeometry can say of itself today. It cannot be restored from this
  // (joint values and grasps are not in it), so recovery replays the journal of a session with
  // a scene whole; the occupancy snapshot (issue 19) will go here, in the same opaque field.
  if (s.geometry)
    out.geometry =
        json{{"format", "scene_state"}, {"restorable", false}, {"state", s.geometry->stateJson()}}
            .dump();
  return out;
}

bool Service::snapshotRestorable(const Session& s) const {
  return !s.geometry;
}

std::string Service::restoreSnapshot(Session& s, const StoredSnapshot& snap) {
  if (!snapshotRestorable(s)) return "the session's scene cannot be restored from a snapshot";
  const json& st = snap.state;
  if (!st.is_object() || st.value("format", 0) != kSnapshotFormat) return "unknown snapshot format";
  const Model& m = *s.model;
  // Decoded into copies first: a snapshot that fails half-way changes nothing.
  State world = *s.world;
  std::map<EntityId, State> beliefs;
  std::map<std::string, std::map<size_t, Session::Run>> runs;
  std::map<std::string, int64_t> sourceSeqs;
  uint64_t updatesApplied;
  std::vector<bool> done = s.done;
  try {
    if (std::string why = decodeState(m, st.at("world"), world); !why.empty())
      return "world: " + why;
    for (auto& [agent, belief] : s.beliefs) {
      const std::string& name = m.entities[agent].name;
      if (!st.at("beliefs").contains(name)) return "beliefs of " + name + " missing";
      State b = *belief;
      if (std::string why = decodeState(m, st["beliefs"][name], b); !why.empty())
        return "beliefs of " + name + ": " + why;
      beliefs.emplace(agent, std::move(b));
    }
    for (const auto& [plan, actions] : st.at("runs").items())
      for (const auto& [index, run] : actions.items()) {
        std::string name = run.get<std::string>();
        runs[plan][std::stoul(index)] = name == "started"     ? Session::Run::Started
                                        : name == "succeeded" ? Session::Run::Succeeded
                                                              : Session::Run::Failed;
      }
    sourceSeqs = st.at("source_seqs").get<std::map<std::string, int64_t>>();
    updatesApplied = st.at("updates_applied").get<uint64_t>();
    // The done set is the current plan's: kept if the plan records chose the same one, else
    // read from its runs (a plan adopted after the snapshot has none before it).
    if (st.at("current_plan").get<std::string>() == s.currentPlan &&
        st.at("done").size() == done.size()) {
      done = st["done"].get<std::vector<bool>>();
    } else if (auto r = runs.find(s.currentPlan); r != runs.end()) {
      for (const auto& [index, run] : r->second)
        if (run == Session::Run::Succeeded && index < done.size()) done[index] = true;
    }
  } catch (const std::exception& e) {
    return std::string("corrupt snapshot: ") + e.what();
  }
  *s.world = std::move(world);
  for (auto& [agent, b] : beliefs) *s.beliefs[agent] = std::move(b);
  s.runs = std::move(runs);
  s.running.clear();
  for (const auto& [plan, actions] : s.runs)
    for (const auto& [index, run] : actions)
      if (run == Session::Run::Started) s.running.insert({plan, index});
  s.sourceSeqs = std::move(sourceSeqs);
  s.updatesApplied = updatesApplied;
  s.done = std::move(done);
  s.lastSeq = snap.seq;
  s.snapshotSeq = snap.seq;
  return "";
}

// Under the session's lock, after its snapshot is committed: the plan versions beyond the
// newest `planKeep` or older than `planMaxAgeMs`, except the current plan, plans with a running
// action and unfinished jobs. They leave the store (archived first when asked) and memory.
void Service::prunePlans(Session& s) {
  const RetentionConfig& rc = config_.retention;
  if (rc.planKeep < 0 && rc.planMaxAgeMs <= 0) return;
  std::vector<std::shared_ptr<Job>> finished;
  {
    std::lock_guard lock(mutex_);
    for (auto& [id, job] : jobs_)
      if (job->sessionId == s.id && job->finished() && id != s.currentPlan) finished.push_back(job);
  }
  std::sort(finished.begin(), finished.end(),
            [](const auto& a, const auto& b) { return a->version > b->version; });
  const int64_t now = nowMs();
  std::vector<std::shared_ptr<Job>> drop;
  for (size_t i = 0; i < finished.size(); ++i) {
    const Job& job = *finished[i];
    bool running = false;
    for (const auto& [plan, index] : s.running) running = running || plan == job.id;
    if (running) continue;
    int64_t at = std::max(job.createdMs, job.finishedMs);
    bool tooMany = rc.planKeep >= 0 && i >= static_cast<size_t>(rc.planKeep);
    bool tooOld = rc.planMaxAgeMs > 0 && at > 0 && now - at > rc.planMaxAgeMs;
    if (tooMany || tooOld) drop.push_back(finished[i]);
  }
  if (drop.empty()) return;
  std::vector<std::string> ids;
  std::string lines;
  for (const auto& job : drop) {
    ids.push_back(job->id);
    if (!rc.archiveDir.empty()) lines += json{{"plan", jobJson(*job)}}.dump() + "\n";
  }
  try {
    if (!rc.archiveDir.empty())
      appendAndSync(std::filesystem::path(rc.archiveDir) / (s.id + ".plans.jsonl"), lines);
    for (size_t i = 0; i < ids.size(); i += 256)
      store_->deletePlans(std::vector<std::string>(
          ids.begin() + static_cast<std::ptrdiff_t>(i),
          ids.begin() + static_cast<std::ptrdiff_t>(std::min(ids.size(), i + 256))));
  } catch (const StoreError& e) {
    spdlog::error("retention: plans of session {}: {}", s.id, e.what());
    return;  // kept in memory too: what the store has and what is served stay the same
  }
  std::lock_guard lock(mutex_);
  for (const auto& id : ids) {
    jobs_.erase(id);
    s.runs.erase(id);
  }
  spdlog::info("retention: session {}: {} plan versions {}", s.id, ids.size(),
               rc.archiveDir.empty() ? "dropped" : "archived");
}

// Outside the session's lock: the journal up to `journalKeep` behind the snapshot at `seq`
// leaves the store, in rounds (archived first when asked). Nothing at or after the snapshot is
// ever touched, so it needs no lock of the session's.
void Service::pruneJournal(const std::string& sessionId, int64_t seq) {
  const RetentionConfig& rc = config_.retention;
  if (rc.journalKeep < 0) return;
  const int64_t upto = seq - rc.journalKeep;
  if (upto <= 0) return;
  size_t total = 0;
  try {
    if (rc.archiveDir.empty()) {
      for (size_t n; (n = store_->deleteUpdates(sessionId, upto, kPruneRound)) > 0;) total += n;
    } else {
      auto path = std::filesystem::path(rc.archiveDir) / (sessionId + ".updates.jsonl");
      for (;;) {
        std::vector<StoredUpdate> page = store_->updatesPage(sessionId, 0, kPruneRound);
        while (!page.empty() && page.back().seq > upto) page.pop_back();
        if (page.empty()) break;
        std::string lines;
        for (const auto& u : page)
          lines +=
              json{{"seq", u.seq}, {"received_ms", u.receivedMs}, {"body", u.body}}.dump() + "\n";
        appendAndSync(path, lines);
        total += store_->deleteUpdates(sessionId, page.back().seq, page.size());
      }
    }
  } catch (const StoreError& e) {
    spdlog::error("retention: journal of session {}: {}", sessionId, e.what());
  }
  if (total > 0)
    spdlog::info("retention: session {}: {} journal entries up to seq {} {}", sessionId, total,
                 upto, rc.archiveDir.empty() ? "dropped" : "archived");
}

bool Service::takeSnapshot(const std::shared_ptr<Session>& s, bool force) {
  const RetentionConfig& rc = config_.retention;
  int64_t seq;
  bool restorable;
  {
    std::lock_guard lock(s->mutex);
    {
      std::lock_guard l2(mutex_);
      if (findIn(sessions_, s->id) != s) return false;  // deleted meanwhile
    }
    const int64_t now = nowMs();
    bool byCount = rc.snapshotEveryUpdates > 0 && s->unsnapshotted >= rc.snapshotEveryUpdates;
    bool byTime = s->unsnapshotted > 0 && rc.snapshotEveryMs > 0 &&
                  now - s->unsnapshottedSinceMs >= rc.snapshotEveryMs;
    bool byPlans = rc.planKeep >= 0 && s->version - s->versionAtPrune > rc.planKeep;
    if (!(force ? s->unsnapshotted > 0 || byPlans : byCount || byTime || byPlans)) return false;
    try {
      store_->putSnapshot(encodeSnapshot(*s));
    } catch (const StoreError& e) {
      spdlog::error("snapshot of session {}: {}", s->id, e.what());
      return false;  // tried again at the next round
    }
    s->unsnapshotted = 0;
    s->snapshotSeq = s->lastSeq;
    s->versionAtPrune = s->version;
    seq = s->lastSeq;
    restorable = snapshotRestorable(*s);
    if (restorable) prunePlans(*s);
  }
  // A session whose snapshot cannot stand for its journal keeps the journal whole.
  if (restorable) pruneJournal(s->id, seq);
  return true;
}

void Service::noteJournaled(Session& s, size_t updates) {
  if (updates == 0) return;
  if (s.unsnapshotted == 0) s.unsnapshottedSinceMs = nowMs();
  s.unsnapshotted += updates;
  const uint64_t every = config_.retention.snapshotEveryUpdates;
  if (every > 0 && s.unsnapshotted >= every) {
    {
      std::lock_guard lock(snapshotMutex_);
      snapshotWake_ = true;
    }
    snapshotCv_.notify_one();
  }
}

void Service::snapshotLoop() {
  std::unique_lock lock(snapshotMutex_);
  for (;;) {
    snapshotCv_.wait_for(lock, std::chrono::seconds(1),
                         [&] { return snapshotStop_ || snapshotWake_; });
    if (snapshotStop_) return;
    snapshotWake_ = false;
    lock.unlock();
    snapshotAll(false);
    lock.lock();
  }
}

void Service::snapshotAll(bool force) {
  std::vector<std::shared_ptr<Session>> sessions;
  {
    std::lock_guard lock(mutex_);
    for (auto& [id, s] : sessions_) sessions.push_back(s);
  }
  for (const auto& s : sessions) takeSnapshot(s, force);
}

void Service::stopSnapshots() {
  {
    std::lock_guard lock(snapshotMutex_);
    if (snapshotStop_) return;
    snapshotStop_ = true;
  }
  snapshotCv_.notify_one();
  if (snapshotter_.joinable()) snapshotter_.join();
  snapshotAll(true);  // a clean stop leaves nothing to replay
}

}  // namespace hatp::server
