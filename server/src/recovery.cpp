// Recovery: domains, sessions (from their newest snapshot, then the journal after it) and plan
// records rebuilt from the store at start-up; the default domain and session of a fresh server.
#include <spdlog/spdlog.h>

#include <algorithm>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "responses.hpp"
#include "service_state.hpp"

namespace hatp::server {

static uint64_t idNumber(const std::string& id) {
  if (id.size() < 2) return 0;
  try {
    return std::stoull(id.substr(1));
  } catch (...) {
    return 0;
  }
}

uint64_t Service::loadDomains(bool onlyNew) {
  uint64_t maxId = 0;
  for (const auto& d : store_->domains()) {
    maxId = std::max(maxId, idNumber(d.id));
    if (onlyNew) {
      std::lock_guard lock(mutex_);
      if (domains_.count(d.id)) continue;
    }
    Response err;
    auto dom = compileDomain(d.id, d.name, d.source, &err);
    if (!dom) {
      spdlog::warn("recover: domain {} no longer compiles, skipped", d.id);
      continue;
    }
    dom->createdMs = d.createdMs;
    std::lock_guard lock(mutex_);
    domains_[d.id] = dom;
  }
  return maxId;
}

void Service::recover() {
  restore("");
}

void Service::restore(const std::string& only) {
  uint64_t maxId = loadDomains(!only.empty());
  std::vector<std::shared_ptr<Session>> executed;  // sessions executing a plan
  for (const auto& stored : store_->sessions()) {
    if (!only.empty() && stored.id != only) continue;
    Response err;
    auto s = buildSession(stored, &err);
    maxId = std::max(maxId, idNumber(stored.id));
    if (!s) {
      spdlog::warn("recover: session {} cannot be rebuilt: {}", stored.id, err.body.dump());
      continue;
    }
    // The plans first, so that action statuses in the journal find their plan.
    std::vector<StoredPlan> plans = store_->plans(stored.id);
    {
      std::lock_guard lock(mutex_);
      for (auto& p : plans) {
        auto job = std::make_shared<Job>();
        job->id = p.id;
        job->sessionId = p.sessionId;
        job->model = s->model;
        job->goalText = p.record.value("goal", "");
        job->options = p.record.value("options", json::object());
        job->version = p.record.value("version", 0);
        job->status = jobStatusNamed(p.record.value("status", "failed"));
        if (auto r = p.record.find("result"); r != p.record.end()) job->result = std::move(*r);
        job->replaces = p.record.value("replaces", "");
        job->refused = p.record.value("refused", "");
        job->createdMs = p.record.value("created_ms", int64_t(0));
        if (!job->finished()) {
          job->status = JobStatus::Cancelled;
          job->result = {{"status", "cancelled"}, {"reason", "interrupted by a server restart"}};
        }
        jobs_[p.id] = job;
        maxId = std::max(maxId, idNumber(p.id));
        // The newest plan the check accepted is the one executed (as before the restart);
        // what-if plans ("adopt": false) never were.
        if (job->status == JobStatus::Succeeded && job->refused.empty() &&
            job->options.value("adopt", true) && job->version >= s->version) {
          s->currentPlan = job->id;
          s->goalText = job->goalText;
          s->planOptions = job->options;
          s->done.assign(job->result.value("actions", json::array()).size(), false);
          s->invalid = false;
        }
        s->version = std::max(s->version, job->version);
      }
    }
    plans = {};  // the records' results now live in the jobs
    // The newest snapshot, then the journal after it, page by page: neither the time nor the
    // memory of a restart grows with the history (issue 16, defect 12).
    int64_t after = 0;
    std::optional<StoredSnapshot> snap;
    try {
      snap = store_->snapshot(stored.id);
    } catch (const StoreError& e) {
      spdlog::warn("recover: session {}: snapshot unreadable: {}", stored.id, e.what());
    }
    // (A session with a scene is replayed whole: its snapshot cannot rebuild the geometry.)
    if (snap && snapshotRestorable(*s)) {
      std::lock_guard lock(s->mutex);
      if (std::string why = restoreSnapshot(*s, *snap); why.empty())
        after = snap->seq;
      else  // restoreSnapshot changed nothing
        spdlog::warn(
            "recover: session {}: snapshot at seq {} not used ({}): replaying what is left of "
            "the journal (pruned up to --journal-keep behind the snapshot)",
            stored.id, snap->seq, why);
    }
    uint64_t replayed = replayJournal(*s, after);
    {
      std::lock_guard lock(s->mutex);
      // What the replay rebuilt goes into the next snapshot (soon: "since" is long ago); a
      // session with more plan versions than kept is snapshotted, and so pruned, soon too.
      s->unsnapshotted = replayed;
      s->unsnapshottedSinceMs = 0;
      s->snapshotSeq = after;
    }
    // Execution state (rebuilt by the replay: which actions started, succeeded, failed). A
    // failure in the current plan means its replacement was never made: the plan is invalid.
    if (auto r = s->runs.find(s->currentPlan); r != s->runs.end())
      for (const auto& [action, run] : r->second)
        if (run == Session::Run::Failed) s->invalid = true;
    if (s->planOptions.is_object() && s->planOptions.value("execute", false)) executed.push_back(s);
    std::lock_guard lock(mutex_);
    sessions_[stored.id] = s;
  }
  if (only.empty())
    for (const auto& p : store_->plans("")) maxId = std::max(maxId, idNumber(p.id));
  {
    std::lock_guard lock(mutex_);
    nextId_ = std::max({nextId_, maxId + 1, store_->idCeiling()});
    if (only.empty())
      spdlog::info("recovered {} domains, {} sessions, {} plans", domains_.size(), sessions_.size(),
                   jobs_.size());
  }
#if defined(__GLIBC__)
  // What recovery freed (pages of the journal, the plan records read) goes back to the system
  // rather than staying in the heap as the resident size of a restarted server.
  malloc_trim(0);
#endif
  // Plans in execution are checked against the recovered world (a replan interrupted by the
  // restart is made again).
  for (const auto& s : executed) checkPlanStillValid(s, "an action failed before the restart");
}

uint64_t Service::replayJournal(Session& s, int64_t afterSeq) {
  constexpr size_t kPage = 512;
  uint64_t replayed = 0;
  for (;;) {
    std::vector<StoredUpdate> page = store_->updatesPage(s.id, afterSeq, kPage);
    if (page.empty()) break;
    afterSeq = page.back().seq;
    std::lock_guard lock(s.mutex);
    for (const auto& u : page) {
      Session::Savepoint replaying(s);
      if (auto e = applyUpdate(s, u.body, true, nullptr))
        spdlog::warn("recover: session {} update {} no longer applies: {}", s.id, u.seq,
                     e->body.dump());  // `replaying` undoes what it did
      else
        replaying.commit();
      s.lastSeq = std::max(s.lastSeq, u.seq);
      if (u.body.value("source_seq", int64_t(0)) > 0) {
        int64_t& last = s.sourceSeqs[u.body.value("source", "")];
        last = std::max(last, u.body["source_seq"].get<int64_t>());
      }
      ++replayed;
    }
    if (page.size() < kPage) break;
  }
  return replayed;
}

void Service::ensureDefault(const std::string& name, const std::string& domain,
                            const std::string& state, const std::string& sessionName) {
  {
    std::lock_guard lock(mutex_);
    for (auto& [id, d] : domains_)
      if (d->name == name) return;
  }
  Response r = postDomain({{"name", name}, {"source", domain}});
  if (r.status != 201) {
    spdlog::error("default domain {} does not compile: {}", name, r.body.dump());
    return;
  }
  Response s = postSession({{"domain", r.body["id"]}, {"name", sessionName}, {"state", state}});
  if (s.status != 201) spdlog::error("default session {} failed: {}", sessionName, s.body.dump());
}

}  // namespace hatp::server
