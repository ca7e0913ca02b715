#pragma once
// A session's event log: what the server-sent-events stream and the DDS bridge read.
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace hatp::server {

struct Event {
  uint64_t id;
  std::string type;
  nlohmann::json data;
  // The event as a server-sent-events frame ("id:", "event:", "data:"), built once when it
  // is published and shared by every stream that sends it.
  std::shared_ptr<const std::string> sse;
};

// A session's event log; subscribers are called (on the publisher's thread) for each new
// event and must only queue it.
class EventLog {
 public:
  explicit EventLog(size_t keep) : keep_(keep) {}
  uint64_t publish(std::string type, nlohmann::json data);
  // Events after `afterId`, then every new one through `listener` until unsubscribed.
  uint64_t subscribe(uint64_t afterId, std::function<void(const Event&)> listener,
                     std::vector<Event>& backlog);
  void unsubscribe(uint64_t token);
  void close();  // the session is gone: listeners get an event of type "closed"

 private:
  std::mutex mutex_;
  std::recursive_mutex deliverMutex_;  // held from numbering to the end of delivery
  size_t keep_;
  uint64_t nextId_ = 1;
  std::deque<Event> events_;
  // Shared so that publishing copies pointers, not functions, to call outside the lock.
  std::map<uint64_t, std::shared_ptr<const std::function<void(const Event&)>>> listeners_;
  uint64_t nextToken_ = 1;
  bool closed_ = false;
};

}  // namespace hatp::server
