// Routing: a request to the Service member that answers it.
#include <algorithm>

#include "hatp/server/json_body.hpp"
#include "hatp/server/validation.hpp"
#include "responses.hpp"
#include "service_state.hpp"

namespace hatp::server {

static std::vector<std::string> splitPath(const std::string& path) {
  std::vector<std::string> parts;
  size_t i = 0;
  while (i < path.size()) {
    while (i < path.size() && path[i] == '/') ++i;
    size_t j = path.find('/', i);
    if (j == std::string::npos) j = path.size();
    if (j > i) parts.push_back(path.substr(i, j - i));
    i = j;
  }
  return parts;
}

void Service::handle(const Request& req, std::function<void(Response)> done) {
  auto parts = splitPath(req.path);
  auto notFound = [&] {
    done(errorResponse(404, "not_found", "no route " + req.method + " " + req.path));
  };
  if (parts.size() < 2 || parts[0] != "v1") return notFound();
  const std::string& head = parts[1];
  if (head == "health" && parts.size() == 2 && req.method == "GET") return done(health());
  if (!authorized(req))
    return done(errorResponse(401, "unauthorized", "missing or wrong bearer token"));
  if (head == "version" && parts.size() == 2 && req.method == "GET")
    return done(ok({{"name", "hatpd"}, {"version", "0.1.0"}, {"api", "v1"}}));

  json body;
  bool needsBody = req.method == "POST";
  if (needsBody) {
    JsonBodyError why;
    auto parsed = parseJsonBody(req.body, &why);
    if (!parsed) {
      std::string message = "request body is not valid JSON: ";
      message += why.message;
      message += " (at byte " + std::to_string(why.offset) + ")";
      return done(
          errorResponse(400, "invalid_json", message, {{"path", "/"}, {"offset", why.offset}}));
    }
    body = std::move(*parsed);
  }
  auto validated = [&](const char* schema) -> bool {
    if (auto v = validateRequest(schema, body)) {
      done(invalidBody(*v));
      return false;
    }
    return true;
  };
  const std::string& m = req.method;
  size_t n = parts.size();
  if (head == "domains") {
    if (n == 2 && m == "POST") return validated("domain_request") ? done(postDomain(body)) : void();
    if (n == 2 && m == "GET") return done(listDomains());
    if (n == 3 && m == "GET") return done(getDomain(parts[2]));
    if (n == 3 && m == "DELETE") return done(deleteDomain(parts[2]));
  } else if (head == "sessions") {
    if (n == 2 && m == "POST")
      return validated("session_request") ? done(postSession(body)) : void();
    if (n == 2 && m == "GET") return done(listSessions());
    if (n == 3 && m == "GET") return done(getSession(parts[2]));
    if (n == 3 && m == "DELETE") return done(deleteSession(parts[2]));
    if (n == 5 && m == "GET" && parts[3] == "beliefs") return done(getBeliefs(parts[2], parts[4]));
    if (n == 4 && m == "GET" && parts[3] == "divergences") return done(getDivergences(parts[2]));
    if (n == 4 && m == "POST" && parts[3] == "updates")
      return validated("update_request") ? done(postUpdate(parts[2], body)) : void();
    if (n == 4 && m == "POST" && parts[3] == "plans")
      return validated("plan_request") ? postPlan(parts[2], body, done) : void();
    if (n == 4 && m == "POST" && parts[3] == "execute") {  // a plan request in execute mode
      if (!validated("plan_request")) return;
      body["options"]["execute"] = true;
      return postPlan(parts[2], body, done);
    }
  } else if (head == "plans") {
    if (n == 3 && m == "GET") {
      int64_t wait = 0;
      auto it = req.query.find("wait_ms");
      if (it != req.query.end()) {
        try {
          wait = std::stoll(it->second);
        } catch (...) {
          return done(errorResponse(400, "invalid_query", "wait_ms must be an integer",
                                    {{"path", "?wait_ms"}}));
        }
      }
      return getPlan(parts[2], std::clamp<int64_t>(wait, 0, config_.maxWaitMs), done);
    }
    if (n == 3 && m == "DELETE") return done(deletePlan(parts[2]));
  } else if (head == "plan" && n == 2 && m == "POST") {
    return validated("stateless_plan_request") ? postStatelessPlan(body, done) : void();
  }
  notFound();
}

Response Service::health() const {
  double up = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
  return ok({{"status", "ok"}, {"uptime_s", up}, {"queued_jobs", queuedJobs()}});
}

}  // namespace hatp::server
