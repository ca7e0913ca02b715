#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>

#include "responses.hpp"
#include "service_state.hpp"

namespace hatp::server {

Service::Service(boost::asio::io_context& io, std::unique_ptr<Store> store, ServiceConfig config,
                 FunctionRegistry registry)
    : io_(io),
      store_(std::move(store)),
      config_(std::move(config)),
      registry_(std::move(registry)) {
  SessionGeometry::addSymbolicFunctions(registry_);  // GTP domains compile without a scene
  started_ = std::chrono::steady_clock::now();
  for (size_t i = 0; i < std::max<size_t>(1, config_.workers); ++i)
    workers_.emplace_back([this] { workerLoop(); });
  snapshotter_ = std::thread([this] { snapshotLoop(); });
}

Service::~Service() {
  shutdown();
}

void Service::shutdown() {
  {
    std::lock_guard lock(queueMutex_);
    if (stopping_ && workers_.empty()) return;
    stopping_ = true;
  }
  {
    std::lock_guard lock(mutex_);
    for (auto& [id, job] : jobs_) job->cancel = true;
  }
  queueCv_.notify_all();
  for (auto& t : workers_)
    if (t.joinable()) t.join();
  workers_.clear();
  // Jobs still queued never ran: record them as cancelled.
  std::deque<std::shared_ptr<Job>> left;
  {
    std::lock_guard lock(queueMutex_);
    left.swap(queue_);
  }
  for (auto& job : left) {
    {
      std::lock_guard lock(mutex_);
      job->result = {{"status", "cancelled"}, {"reason", "server shutting down"}};
    }
    finishJob(job, JobStatus::Cancelled);
  }
  stopSnapshots();
}

size_t Service::queuedJobs() const {
  std::lock_guard lock(const_cast<std::mutex&>(queueMutex_));
  return queue_.size();
}

std::string Service::newId(char prefix) {
  std::lock_guard lock(mutex_);
  if (nextId_ >= idCeiling_) {
    // Reserve a block before handing out its first id, so that no id is given twice across
    // restarts (one store write per block, not per id).
    constexpr uint64_t kIdBlock = 64;
    try {
      nextId_ = store_->reserveIds(nextId_, kIdBlock);
      idCeiling_ = nextId_ + kIdBlock;
    } catch (const StoreError& e) {
      spdlog::error("reserving ids: {}", e.what());  // ids stay unique while the process lives
    }
  }
  return std::string(1, prefix) + std::to_string(nextId_++);
}

// In time that does not depend on where the first difference is: an early exit would let a
// client find the token byte by byte from the answer times.
static bool constantTimeEqual(std::string_view a, std::string_view b) {
  unsigned diff = a.size() != b.size();
  for (size_t i = 0, n = std::max(a.size(), b.size()); i < n; ++i)
    diff |= static_cast<unsigned char>(i < a.size() ? a[i] : 0) ^
            static_cast<unsigned char>(i < b.size() ? b[i] : 0);
  return diff == 0;
}

bool Service::authorized(const Request& r) const {
  if (config_.authToken.empty()) return true;
  return constantTimeEqual(r.authorization, "Bearer " + config_.authToken);
}

std::optional<Service::ExecutionView> Service::executionView(const std::string& sessionId,
                                                             const std::string& knownPlan) {
  std::shared_ptr<Session> s;
  {
    std::lock_guard lock(mutex_);
    s = findIn(sessions_, sessionId);
  }
  if (!s) return std::nullopt;
  ExecutionView v;
  std::lock_guard lock(s->mutex);
  v.plan = s->currentPlan;
  v.goal = s->goalText;
  v.version = s->version;
  v.invalid = s->invalid;
  v.replanPending = s->replanPending;
  v.done = s->done;
  v.running.assign(v.done.size(), false);
  for (const auto& [plan, action] : s->running) {
    if (plan != v.plan)
      v.carried.emplace_back(plan, static_cast<uint32_t>(action));
    else if (action < v.running.size())
      v.running[action] = true;
  }
  v.options = s->planOptions;
  if (!v.plan.empty()) {
    std::lock_guard l2(mutex_);
    auto job = findIn(jobs_, v.plan);
    if (job) {
      v.version = job->version;
      v.replaces = job->replaces;
      if (v.plan != knownPlan) v.result = job->result;
    }
  }
  return v;
}

void Service::watchSessions(
    std::function<void(const std::string&, std::shared_ptr<EventLog>)> watcher) {
  std::vector<std::pair<std::string, std::shared_ptr<EventLog>>> existing;
  {
    std::lock_guard lock(mutex_);
    sessionWatcher_ = watcher;
    for (auto& [id, s] : sessions_) existing.emplace_back(id, s->events);
  }
  for (auto& [id, log] : existing) watcher(id, log);
}

std::shared_ptr<EventLog> Service::events(const std::string& sessionId) {
  std::lock_guard lock(mutex_);
  auto s = findIn(sessions_, sessionId);
  return s ? s->events : nullptr;
}

}  // namespace hatp::server
