#pragma once
// A client of hatpd (API v1, docs/api.md) for robot software: synchronous calls over
// Boost.Beast (the server's HTTP stack), answers as nlohmann::json, and the session event
// stream read on a background thread with Last-Event-ID resume.
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>

namespace hatp::client {

using nlohmann::json;
using Millis = std::chrono::milliseconds;

// An error answer of the server: the HTTP status and its {"error": {code, message, details}}.
class Error : public std::runtime_error {
 public:
  Error(int status, std::string code, std::string message, json details,
        std::optional<double> retryAfter = std::nullopt);
  int status() const { return status_; }
  const std::string& code() const { return code_; }
  const std::string& serverMessage() const { return message_; }
  const json& details() const { return details_; }
  // Seconds from the Retry-After header (429, 503).
  std::optional<double> retryAfter() const { return retryAfter_; }

 private:
  int status_;
  std::string code_, message_;
  json details_;
  std::optional<double> retryAfter_;
};

// The server could not be reached in time, or its answer was not HTTP/JSON.
class TransportError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Event {
  std::optional<uint64_t> id;  // absent only for "closed"
  std::string type;
  json data;
};

struct EventStreamOptions {
  std::optional<uint64_t> lastEventId;  // resume after this event
  bool reconnect = true;
  Millis retry{500};          // first pause before reconnecting (doubles, up to 10 s)
  Millis idleTimeout{60000};  // no byte (not even a heartbeat) for this long: reconnect
};

class EventStream;

class Client {
 public:
  // `baseUrl`: "http://HOST[:PORT]". Throws std::invalid_argument for anything else.
  explicit Client(const std::string& baseUrl = "http://127.0.0.1:8080", std::string token = "",
                  Millis timeout = Millis(30000));

  const std::string& host() const { return host_; }
  const std::string& port() const { return port_; }

  // One request on its own connection; returns the JSON answer, throws Error/TransportError.
  json request(const std::string& method, const std::string& target,
               const std::optional<json>& body = std::nullopt,
               std::optional<Millis> timeout = std::nullopt) const;

  json health() const;
  json version() const;

  json createDomain(const std::string& source, const std::optional<std::string>& name = {}) const;
  json listDomains() const;  // the array
  json getDomain(const std::string& id) const;
  json deleteDomain(const std::string& id) const;

  // `body`: a session_request (`domain` required; `state`, `name`, `beliefs`, `agents`, `scene`).
  json createSession(const json& body) const;
  json listSessions() const;                        // the array
  json findSession(const std::string& name) const;  // Error 404 if none
  json getSession(const std::string& id) const;
  json deleteSession(const std::string& id) const;
  json getBeliefs(const std::string& id, const std::string& agent) const;
  json getDivergences(const std::string& id) const;  // agent -> differences
  // `update`: an update_request (`changes`, `observations`, `action_status`, `seq`, `source`).
  json postUpdate(const std::string& id, const json& update) const;

  json requestPlan(const std::string& sessionId, const std::string& goal,
                   const json& options = json::object()) const;
  json getPlan(const std::string& id, std::optional<Millis> wait = std::nullopt) const;
  // Long-polls until the job has finished; TransportError after `timeout`.
  json waitPlan(const std::string& id, Millis timeout = Millis(60000)) const;
  json cancelPlan(const std::string& id) const;
  // Stateless planning (POST /v1/plan): the result object.
  json plan(const json& request) const;

  // Starts following a session's events (connects at once, on a thread).
  std::unique_ptr<EventStream> events(const std::string& sessionId,
                                      EventStreamOptions options = {}) const;

 private:
  friend class EventStream;
  std::string host_, port_, token_;
  Millis timeout_;
};

// The events of one session. `next` waits for the next event; the reader thread reconnects
// after a dropped or idle connection, asking for the events after the last one received, so
// none kept by the server is lost or repeated. The stream ends with the "closed" event.
class EventStream {
 public:
  EventStream(const Client& client, std::string sessionId, EventStreamOptions options);
  ~EventStream();
  EventStream(const EventStream&) = delete;
  EventStream& operator=(const EventStream&) = delete;

  // The next event, or nullopt after `timeout` or once the stream has ended (see ended()).
  // Rethrows an error answer of the server (404: no such session, 401).
  std::optional<Event> next(Millis timeout);
  // Reads until `pred` holds; nullopt after `timeout` or at the end.
  template <class Pred>
  std::optional<Event> waitFor(Pred pred, Millis timeout) {
    auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      auto left = std::chrono::duration_cast<Millis>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return std::nullopt;
      auto e = next(left);
      if (!e) return std::nullopt;
      if (pred(*e)) return e;
    }
  }
  // True once the first connection has been answered (later events are seen); waits.
  bool waitConnected(Millis timeout);
  bool ended();
  std::optional<uint64_t> lastEventId();
  int connections();
  // Ends the current connection; the stream reconnects and resumes.
  void dropConnection();
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hatp::client
