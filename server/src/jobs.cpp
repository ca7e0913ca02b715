// The plan job queue: submission (options checked, limits), the workers, a job's run and its
// end (the session's current plan, the record, events, waiters); the plan routes.
#include <spdlog/spdlog.h>

#include <boost/asio/steady_timer.hpp>
#include <chrono>

#include "hatp/beliefs/extension.hpp"
#include "hatp/hddl.hpp"
#include "hatp/json_text.hpp"
#include "hatp/plan_io.hpp"
#include "hatp/planning.hpp"
#include "hatp/social_rules.hpp"
#include "hatp/streams.hpp"
#include "responses.hpp"
#include "service_state.hpp"

namespace hatp::server {

const char* jobStatusName(JobStatus status) {
  switch (status) {
    case JobStatus::Queued:
      return "queued";
    case JobStatus::Running:
      return "running";
    case JobStatus::Succeeded:
      return "succeeded";
    case JobStatus::Failed:
      return "failed";
    case JobStatus::Cancelled:
      return "cancelled";
  }
  return "failed";
}

JobStatus jobStatusNamed(const std::string& name) {
  for (JobStatus s :
       {JobStatus::Running, JobStatus::Succeeded, JobStatus::Failed, JobStatus::Cancelled})
    if (name == jobStatusName(s)) return s;
  return JobStatus::Queued;
}

static SearchOptions searchOptionsFrom(const json& o, const ServiceConfig& cfg) {
  SearchOptions so;
  so.mode = o.value("mode", "optimal") == "first" ? SearchMode::First : SearchMode::Optimal;
  int64_t limit =
      std::min<int64_t>(o.value("time_limit_ms", cfg.defaultTimeLimitMs), cfg.maxTimeLimitMs);
  so.timeLimit = std::chrono::milliseconds(limit);
  if (o.contains("node_limit")) so.nodeLimit = o["node_limit"].get<uint64_t>();
  if (o.contains("depth_limit")) so.depthLimit = o["depth_limit"].get<uint32_t>();
  return so;
}

std::shared_ptr<Service::Job> Service::submit(std::shared_ptr<Session> session,
                                              std::shared_ptr<const Model> model,
                                              std::unique_ptr<State> state, Goal goal,
                                              std::string goalText, const json& options,
                                              Response* error, const std::string& replaces,
                                              bool hddl, uint64_t snapshotUpdates,
                                              const std::map<EntityId, State>* beliefs) {
  auto job = std::make_shared<Job>();
  job->hddl = hddl;
  job->replaces = replaces;
  job->id = newId('p');
  job->sessionId = session ? session->id : "";
  job->model = std::move(model);
  job->state = std::move(state);
  job->goal = std::move(goal);
  job->goalText = std::move(goalText);
  job->options = options;
  job->search = searchOptionsFrom(options, config_);
  if (hddl && job->search.mode == SearchMode::First) applyHddlSearchDefaults(job->search);
  job->search.cancel = &job->cancel;
  if (options.contains("social_rules")) {
    const json& rules = options["social_rules"];
    if (session && rules.is_object() && rules.contains("add")) {
      *error = errorResponse(400, "invalid_options",
                             "a session plans with its domain's rules: 'add' is for POST /v1/plan "
                             "(put new rules in the domain's socialRules block)",
                             {{"path", "/options/social_rules/add"}});
      return nullptr;
    }
    try {
      checkSocialRules(*job->model, rules);
    } catch (const std::invalid_argument& e) {
      *error = errorResponse(400, "invalid_options", e.what(), {{"path", "/options/social_rules"}});
      return nullptr;
    }
  }
  if (options.value("geometric", false) && !(session && session->geometry)) {
    *error = errorResponse(400, "invalid_options",
                           "geometric planning needs a session created with a scene",
                           {{"path", "/options/geometric"}});
    return nullptr;
  }
  if (options.value("belief_aware", false)) {
    try {
      job->beliefModel = beliefs::compileBeliefModel(*job->model);
    } catch (const DiagnosticError& e) {
      *error = errorResponse(
          400, "invalid_options", "the domain's observability or beliefs blocks have errors",
          {{"path", "/options/belief_aware"}, {"diagnostics", diagnosticsJson(e.diagnostics())}});
      return nullptr;
    }
    if (!job->beliefModel->declared) {
      *error = errorResponse(400, "invalid_options",
                             "belief-aware planning needs an observability block in the domain",
                             {{"path", "/options/belief_aware"}});
      return nullptr;
    }
    if (beliefs) {  // a replan's, taken with its world snapshot
      for (EntityId a : job->beliefModel->agents)
        if (auto it = beliefs->find(a); it != beliefs->end()) job->beliefs.emplace(a, it->second);
    } else if (session) {
      std::lock_guard sl(session->mutex);
      for (EntityId a : job->beliefModel->agents)
        if (auto it = session->beliefs.find(a); it != session->beliefs.end())
          job->beliefs.emplace(a, *it->second);
    }
  }
  job->createdMs = nowMs();
  {
    std::lock_guard lock(queueMutex_);
    if (stopping_) {
      *error = errorResponse(503, "shutting_down", "the server is shutting down");
      error->headers.push_back({"Retry-After", "5"});
      return nullptr;
    }
    if (queue_.size() >= config_.maxQueuedJobs) {
      *error = errorResponse(503, "queue_full", "too many plan jobs queued; retry later",
                             {{"queued", queue_.size()}});
      error->headers.push_back({"Retry-After", "1"});
      return nullptr;
    }
    if (session) {
      std::lock_guard sl(session->mutex);
      if (session->activeJobs >= static_cast<int>(config_.maxJobsPerSession)) {
        *error =
            errorResponse(429, "too_many_jobs", "this session has too many plan jobs in progress");
        error->headers.push_back({"Retry-After", "1"});
        return nullptr;
      }
      ++session->activeJobs;
      job->version = ++session->version;
      job->sessionUpdates = snapshotUpdates;
    }
    {
      std::lock_guard lock2(mutex_);
      jobs_[job->id] = job;
    }
    // Recorded and announced before a worker can see it, so "plan_queued" comes first and the
    // stored record never goes back from finished to queued.
    if (session) {
      try {
        store_->putPlan({job->id, job->sessionId, jobJson(*job), nowMs()});
      } catch (const StoreError& e) {
        spdlog::error("storing plan {}: {}", job->id, e.what());
      }
      session->events->publish(
          "plan_queued", {{"plan", job->id}, {"version", job->version}, {"goal", job->goalText}});
    }
    queue_.push_back(job);
  }
  queueCv_.notify_one();
  return job;
}

void Service::workerLoop() {
  while (true) {
    std::shared_ptr<Job> job;
    {
      std::unique_lock lock(queueMutex_);
      queueCv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      job = queue_.front();
      queue_.pop_front();
    }
    runJob(job);
  }
}

void Service::runJob(const std::shared_ptr<Job>& job) {
  // A session with a scene searches geometrically, one search at a time: a job that finds
  // its session's geometry busy is parked (still queued) and queued again when it is free.
  std::unique_ptr<SessionGeometry::Search> geometrySearch;
  if (GeometryOptions::from(job->options).enabled && !job->cancel) {
    std::shared_ptr<Session> gs;
    {
      std::lock_guard lock(mutex_);
      gs = findIn(sessions_, job->sessionId);
    }
    if (gs && gs->geometry) {
      // A replan starts where the running actions will have brought the world, in its
      // geometry as in its state (invalidation()).
      std::vector<SessionGeometry::Running> running;
      if (!job->replaces.empty()) {
        std::lock_guard lock(gs->mutex);
        running = runningActions(*gs, true);
      }
      geometrySearch = gs->geometry->trySearch(
          GeometryOptions::from(job->options),
          [this, job] {
            {
              std::lock_guard lock(queueMutex_);
              queue_.push_front(job);
            }
            queueCv_.notify_one();
          },
          running);
      if (!geometrySearch) return;
    }
  }
  std::shared_ptr<Session> session;
  {
    std::lock_guard lock(mutex_);
    if (job->cancel) {
      job->result = {{"status", "cancelled"}};
    } else {
      job->status = JobStatus::Running;
      job->startedMs = nowMs();
    }
    session = findIn(sessions_, job->sessionId);
  }
  JobStatus status = JobStatus::Cancelled;
  if (job->status == JobStatus::Running) {
    if (session) session->events->publish("progress", {{"plan", job->id}, {"status", "running"}});
    // The search judged by the social rules, then the team's view: one stream per agent,
    // causal links, schedule, per-agent metrics, the rules' scores.
    PlanningRequest request;
    request.search = job->search;
    request.socialRules = job->options.value("social_rules", json());
    std::unique_ptr<beliefs::BeliefExtension> beliefExtension;
    if (job->beliefModel) {
      std::map<EntityId, const State*> given;
      for (const auto& [agent, belief] : job->beliefs) given[agent] = &belief;
      beliefExtension = std::make_unique<beliefs::BeliefExtension>(job->beliefModel, given);
      request.extensions.push_back(beliefExtension.get());
    }
    if (geometrySearch) request.extensions.push_back(geometrySearch->extension());
    // A stateless request only answers with the text: no tree is built and torn down.
    request.textOnly = job->sessionId.empty();
    PlanningOutcome run;
    try {
      run = planForTeam(*job->model, *job->state, job->goal, std::move(request));
    } catch (const std::exception& e) {  // overrides are checked at submission: not expected
      run.result.status = PlanStatus::Error;
      run.result.error = e.what();
      run.json = resultToJson(*job->model, run.result);
    }
    if (geometrySearch && run.result.plan) geometrySearch->keep(job->id, *run.result.plan);
    geometrySearch.reset();  // the next job of the session may search (deferred changes land)
    SearchResult& r = run.result;
    json result;
    std::shared_ptr<const std::string> text;
    if (!run.text.empty()) {  // the goal (and the IPC plan) go into the object's text
      std::string t = std::move(run.text);
      t.pop_back();
      t += ",\"goal\":";
      appendJsonString(t, job->goalText);
      if (job->hddl && r.plan) {
        t += ",\"ipc\":";
        appendJsonString(t, planToIpc(*job->model, *r.plan));
      }
      t += '}';
      text = std::make_shared<const std::string>(std::move(t));
      result = {{"status", statusName(r.status)}};  // all the job record reads of it
    } else {
      result = std::move(run.json);
      result["goal"] = job->goalText;
      if (job->hddl && r.plan) result["ipc"] = planToIpc(*job->model, *r.plan);
      text = std::make_shared<const std::string>(result.dump());
    }
    std::lock_guard lock(mutex_);
    job->result = std::move(result);
    job->resultText = std::move(text);
    if (!(job->cancel && r.status == PlanStatus::Cancelled))
      status = r.plan ? JobStatus::Succeeded : JobStatus::Failed;
  }
  finishJob(job, status);
}

void Service::finishJob(const std::shared_ptr<Job>& job, JobStatus status) {
  std::vector<std::function<void(Response)>> waiters;
  std::vector<std::function<void()>> resultWaiters;
  std::shared_ptr<Session> session;
  {
    std::lock_guard lock(mutex_);
    session = findIn(sessions_, job->sessionId);
    if (!job->resultText) job->resultText = std::make_shared<const std::string>(job->result.dump());
  }
  // Readers see the job finished only together with the session's bookkeeping: a client that
  // got the finished plan finds it current when it reports the execution of its actions.
  auto markFinished = [&] {
    std::lock_guard lock(mutex_);
    job->status = status;
    job->finishedMs = nowMs();
    waiters.swap(job->waiters);
    resultWaiters.swap(job->resultWaiters);
  };
  bool becameCurrent = false;
  // The invariant of the live loop: a plan becomes the one executed only if the session's own
  // check accepts it now. A plan it refuses is planned again if the world changed while it was
  // planned (within the replan budget), else the session is stalled until the next update.
  std::string refused;
  std::unique_ptr<Invalidation> retry;
  std::string stallToSay;
  if (!session) markFinished();
  if (session) {
    {
      std::lock_guard lock(session->mutex);
      --session->activeJobs;
      if (!job->replaces.empty()) session->replanPending = false;
      // The newest successful version becomes the plan being executed.
      if (status == JobStatus::Succeeded) {
        std::shared_ptr<Job> current;
        {
          std::lock_guard l2(mutex_);
          current = session->currentPlan.empty() ? nullptr : jobs_[session->currentPlan];
        }
        // A what-if plan ("adopt": false) is only an answer: the plan executed stays.
        const bool adopt = job->options.value("adopt", true);
        if (adopt && (!current || current->version < job->version)) {
          // Symbolically, and geometrically where the world changed while it was planned.
          refused = replayPlan(*session, job->id, job->result["actions"], {},
                               beliefAware(job->options), true);
          if (refused.empty())
            refused = geometricCheck(*session, job->id, job->result["actions"], {}, true, nullptr);
          if (refused.empty()) {
            session->currentPlan = job->id;
            session->goalText = job->goalText;
            session->planOptions = job->options;
            session->done.assign(job->result["actions"].size(), false);
            session->invalid = false;
            session->stalled.clear();
            becameCurrent = true;
          } else if (session->updatesApplied != job->sessionUpdates &&
                     job->options.value("replan", true)) {
            retry = invalidation(*session, job->id, job->goalText, job->options,
                                 "world changed while planning: " + refused);
          } else {
            std::string why = "the plan found is not executable: " + refused;
            if (markStalled(*session, why)) stallToSay = why;
          }
        }
      }
      if (!refused.empty()) {
        std::lock_guard l2(mutex_);
        job->refused = refused;
      }
      markFinished();
    }
    try {
      store_->putPlan({job->id, job->sessionId, jobJson(*job), nowMs()});
    } catch (const StoreError& e) {
      spdlog::error("storing plan {}: {}", job->id, e.what());
    }
    json ev = {{"plan", job->id},
               {"version", job->version},
               {"status", jobStatusName(job->status)},
               {"result_status", job->result.value("status", "")},
               {"cost", job->result.value("cost", json())}};
    // No plan: where the search failed deepest, in one sentence (result.explanation has it all).
    if (auto e = job->result.find("explanation"); e != job->result.end() && e->is_object())
      ev["why"] = e->value("message", "");
    if (job->status == JobStatus::Succeeded) {
      session->events->publish("plan_found", ev);
      if (!job->replaces.empty() && becameCurrent)
        session->events->publish(
            "replanned",
            {{"plan", job->id}, {"replaces", job->replaces}, {"version", job->version}});
    } else {
      session->events->publish(
          job->status == JobStatus::Cancelled ? "plan_cancelled" : "plan_failed", ev);
    }
    if (!stallToSay.empty()) publishStall(*session, job->id, stallToSay);
    if (retry) replan(session, std::move(retry));
  }
  // Waiters hand their answer to their connection's strand: called here, not through one more
  // hop on the io_context (a thread wake-up per request).
  for (auto& w : resultWaiters) w();
  if (waiters.empty()) return;
  Response r;
  {
    std::lock_guard lock(mutex_);
    r = jobResponse(*job);
  }
  for (auto& w : waiters) w(r);
}

Response Service::jobResponse(const Job& job) const {
  if (!job.finished() || !job.resultText) return ok(jobJson(job));
  json envelope = jobJson(job, false);
  std::string text = envelope.dump();
  text.pop_back();  // the closing brace: the result goes last
  text += ",\"result\":";
  text += *job.resultText;
  text += '}';
  Response r;
  r.raw = std::make_shared<const std::string>(std::move(text));
  return r;
}

json Service::jobJson(const Job& job, bool withResult) const {
  json out = {{"id", job.id},
              {"status", jobStatusName(job.status)},
              {"goal", job.goalText},
              {"options", job.options},
              {"created_ms", job.createdMs}};
  if (!job.sessionId.empty()) {
    out["session"] = job.sessionId;
    out["version"] = job.version;
  }
  if (!job.replaces.empty()) out["replaces"] = job.replaces;
  if (!job.refused.empty()) out["refused"] = job.refused;
  if (withResult && job.finished()) out["result"] = job.result;
  return out;
}

void Service::postPlan(const std::string& sessionId, const json& body,
                       std::function<void(Response)> done) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, sessionId);
  }
  if (!s) return done(errorResponse(404, "not_found", "no session " + sessionId));
  std::string goalText = body["goal"].get<std::string>();
  Goal goal;
  try {
    goal = compileGoal(*s->model, goalText);
  } catch (const DiagnosticError& e) {
    return done(
        errorResponse(400, "invalid_goal", e.what(),
                      {{"path", "/goal"}, {"diagnostics", diagnosticsJson(e.diagnostics())}}));
  }
  std::unique_ptr<State> snapshot;
  uint64_t snapshotUpdates = 0;
  {
    std::lock_guard lock(s->mutex);
    snapshot = std::make_unique<State>(*s->world);
    snapshotUpdates = s->updatesApplied;
    s->replansLeft = kReplansPerUpdate;
  }
  Response err;
  json options = body.value("options", json::object());
  auto job = submit(s, s->model, std::move(snapshot), std::move(goal), goalText, options, &err, "",
                    false, snapshotUpdates);
  if (!job) return done(err);
  Response r =
      ok({{"id", job->id}, {"status", "queued"}, {"version", job->version}, {"session", sessionId}},
         202);
  r.headers.push_back({"Location", "/v1/plans/" + job->id});
  done(r);
}

void Service::getPlan(const std::string& id, int64_t waitMs, std::function<void(Response)> done) {
  std::shared_ptr<Job> job;
  {
    std::lock_guard lock(mutex_);
    auto it = jobs_.find(id);
    if (it == jobs_.end()) return done(errorResponse(404, "not_found", "no plan " + id));
    job = it->second;
    if (job->finished() || waitMs <= 0) return done(jobResponse(*job));
    // Long-poll: answer when the job finishes or the wait expires, whichever comes first.
    auto answered = std::make_shared<std::atomic<bool>>(false);
    auto timer =
        std::make_shared<boost::asio::steady_timer>(io_, std::chrono::milliseconds(waitMs));
    job->waiters.push_back([done, answered, timer](Response r) {
      if (answered->exchange(true)) return;
      timer->cancel();
      done(std::move(r));
    });
    timer->async_wait([this, job, done, answered, timer](const boost::system::error_code&) {
      if (answered->exchange(true)) return;
      Response r;
      {
        std::lock_guard lock(mutex_);
        r = jobResponse(*job);
      }
      done(std::move(r));
    });
  }
}

Response Service::deletePlan(const std::string& id) {
  std::lock_guard lock(mutex_);
  auto it = jobs_.find(id);
  if (it == jobs_.end()) return errorResponse(404, "not_found", "no plan " + id);
  Job& job = *it->second;
  if (job.finished())
    return errorResponse(409, "finished", "plan " + id + " is already " + jobStatusName(job.status),
                         {{"status", jobStatusName(job.status)}});
  job.cancel = true;
  return ok({{"id", id}, {"status", "cancelling"}}, 202);
}

}  // namespace hatp::server
