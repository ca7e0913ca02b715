#include "hatp/server/event_log.hpp"

namespace hatp::server {

using nlohmann::json;

static std::shared_ptr<const std::string> sseFrame(const Event& e) {
  if (e.type == "closed") return std::make_shared<const std::string>("event: closed\ndata: {}\n\n");
  return std::make_shared<const std::string>("id: " + std::to_string(e.id) + "\nevent: " + e.type +
                                             "\ndata: " + e.data.dump() + "\n\n");
}

uint64_t EventLog::publish(std::string type, json data) {
  std::vector<std::shared_ptr<const std::function<void(const Event&)>>> targets;
  Event ev;
  // Numbered and delivered under one lock, so every listener receives the events in id order
  // even when threads publish at once (the executor's and the workers' events crossed; a
  // client resuming with Last-Event-ID could then skip one). Recursive: a listener may publish.
  std::lock_guard delivering(deliverMutex_);
  {
    std::lock_guard lock(mutex_);
    if (closed_) return 0;
    ev = Event{nextId_++, std::move(type), std::move(data), nullptr};
    ev.sse = sseFrame(ev);
    events_.push_back(ev);
    while (events_.size() > keep_) events_.pop_front();
    for (auto& [k, l] : listeners_) targets.push_back(l);
  }
  for (auto& l : targets) (*l)(ev);
  return ev.id;
}

uint64_t EventLog::subscribe(uint64_t afterId, std::function<void(const Event&)> listener,
                             std::vector<Event>& backlog) {
  std::lock_guard lock(mutex_);
  for (const auto& e : events_)
    if (e.id > afterId) backlog.push_back(e);
  if (closed_) {
    backlog.push_back({nextId_, "closed", json::object(), nullptr});
    backlog.back().sse = sseFrame(backlog.back());
    return 0;
  }
  uint64_t token = nextToken_++;
  listeners_[token] =
      std::make_shared<const std::function<void(const Event&)>>(std::move(listener));
  return token;
}

void EventLog::unsubscribe(uint64_t token) {
  std::lock_guard lock(mutex_);
  listeners_.erase(token);
}

void EventLog::close() {
  std::vector<std::shared_ptr<const std::function<void(const Event&)>>> targets;
  Event ev;
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    closed_ = true;
    ev = {nextId_++, "closed", json::object(), nullptr};
    ev.sse = sseFrame(ev);
    for (auto& [k, l] : listeners_) targets.push_back(l);
    listeners_.clear();
  }
  for (auto& l : targets) (*l)(ev);
}

}  // namespace hatp::server
