// The service's side of several nodes on one database (ownership.hpp, cluster.hpp): requests for
// a session another node owns are redirected there (307 with Location); sessions created and
// deleted here are leased and released; a session taken over is reloaded from the store.
//
// Redirect, not proxy: the owner's address is in the database, every client of the API follows
// a 307 (curl -L, Python's http.client with a loop, the JavaScript client), the event stream
// then runs directly between the client and the owner (a proxy would hold a connection on two
// nodes for its whole life and add a hop to every update), and a node never forwards a request
// on someone's behalf (no confused deputy with the bearer token). 307, not 302/303, keeps the
// method and the body of a POST.
#include <spdlog/spdlog.h>

#include "hatp/server/ownership.hpp"
#include "responses.hpp"
#include "service_state.hpp"
#include "session.hpp"

namespace hatp::server {

namespace {

std::string percentEncoded(const std::string& text) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  for (unsigned char c : text) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~') {
      out += static_cast<char>(c);
    } else {
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  return out;
}

std::string queryString(const std::map<std::string, std::string>& query) {
  std::string out;
  for (const auto& [k, v] : query)
    out += (out.empty() ? "?" : "&") + percentEncoded(k) + "=" + percentEncoded(v);
  return out;
}

}  // namespace

std::optional<Response> Service::servedElsewhere(const std::string& id, const Request& request) {
  if (!ownership_) return std::nullopt;
  std::optional<std::string> where = ownership_->servedElsewhere(id);
  if (!where) return std::nullopt;
  if (where->empty()) {
    Response r = errorResponse(503, "no_owner",
                               "no node can serve session " + id +
                                   " now (this node cannot reach the database, or the session "
                                   "is being taken over); try again");
    r.headers.emplace_back("Retry-After", "1");
    return r;
  }
  std::string location = *where + request.path + queryString(request.query);
  Response r = errorResponse(307, "moved", "session " + id + " is served by the node at " + *where,
                             {{"location", location}});
  r.headers.emplace_back("Location", location);
  return r;
}

std::optional<Response> Service::clusterCheck(const Request& req,
                                              const std::vector<std::string>& parts,
                                              std::function<void(Response)>& done) {
  if (!ownership_ || parts.size() < 2) return std::nullopt;
  const std::string& what = parts[1];
  if (what == "sessions" && parts.size() >= 3) {
    if (auto r = servedElsewhere(parts[2], req)) return r;
    if (req.method == "DELETE" && parts.size() == 3)
      done = [this, id = parts[2], inner = std::move(done)](Response r) {
        if (r.status == 200) ownership_->deleted(id);
        inner(std::move(r));
      };
    return std::nullopt;
  }
  if (what == "plans" && parts.size() == 3) {
    std::string session;
    {
      std::lock_guard lock(mutex_);
      if (auto job = findIn(jobs_, parts[2])) session = job->sessionId;
    }
    if (session.empty()) {
      try {
        if (auto stored = store_->plan(parts[2])) session = stored->sessionId;
      } catch (const StoreError& e) {
        return errorResponse(500, "storage_error", e.what());
      }
    }
    if (!session.empty()) return servedElsewhere(session, req);
    return std::nullopt;
  }
  // Domains and sessions made on other nodes since this one started: compiled on first need.
  if (what == "domains" || (what == "sessions" && req.method == "POST")) {
    try {
      loadDomains(true);
    } catch (const StoreError& e) {
      return errorResponse(500, "storage_error", e.what());
    }
  }
  if (what == "sessions" && req.method == "POST" && parts.size() == 2)
    done = [this, inner = std::move(done)](Response r) {
      if (r.status == 201) ownership_->created(r.body.value("id", ""));
      inner(std::move(r));
    };
  return std::nullopt;
}

void Service::adoptSession(const std::string& id) {
  std::shared_ptr<Session> before;
  {
    std::lock_guard lock(mutex_);
    before = findIn(sessions_, id);
  }
  try {
    restore(id);
  } catch (const StoreError& e) {
    spdlog::error("cluster: reloading session {}: {}", id, e.what());
    return;
  }
  std::shared_ptr<Session> now;
  std::function<void(const std::string&, std::shared_ptr<EventLog>)> watcher;
  {
    std::lock_guard lock(mutex_);
    now = findIn(sessions_, id);
    watcher = sessionWatcher_;
  }
  // Streams of the stale copy end: their clients reconnect with Last-Event-ID and reach the
  // copy just loaded.
  if (before && before != now) before->events->close();
  if (now && watcher) watcher(id, now->events);
  spdlog::info("cluster: session {} reloaded from the store (seq {})", id,
               now ? now->lastSeq : int64_t(0));
}

Response Service::clusterView() {
  if (!ownership_)
    return ok({{"node_id", nullptr},
               {"nodes", json::array()},
               {"leases", json::array()},
               {"single", true}});
  try {
    return ok(ownership_->describe());
  } catch (const StoreError& e) {
    return errorResponse(500, "storage_error", e.what());
  }
}

}  // namespace hatp::server
