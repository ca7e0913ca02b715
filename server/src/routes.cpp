// Routing: the route table (method, path pattern, body schema, handler) and the order of the
// checks every request goes through.
#include <algorithm>
#include <string_view>

#include "hatp/server/json_body.hpp"
#include "hatp/server/ownership.hpp"
#include "hatp/server/validation.hpp"
#include "responses.hpp"
#include "service_state.hpp"

namespace hatp::server {

namespace {

std::vector<std::string> splitPath(const std::string& path) {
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

// What a handler gets: the request, the path's parameters in order, the parsed body (POST)
// and the answer's callback.
struct RouteCall {
  const Request& request;
  std::vector<std::string> params;
  json& body;
  std::function<void(Response)>& done;
};

struct Route {
  std::string_view method;
  // The path after /v1, one entry per segment; ":" stands for a parameter.
  std::vector<std::string_view> pattern;
  const char* schema;  // the body's schema (schemas/NAME.schema.json), or null
  bool open;           // answered without the bearer token
  void (*handler)(Service&, RouteCall&);
};

// The route's parameters when `parts` (the path, "v1" first) matches its pattern.
std::optional<std::vector<std::string>> matchRoute(const Route& route, const std::string& method,
                                                   const std::vector<std::string>& parts) {
  if (route.method != method || route.pattern.size() + 1 != parts.size()) return std::nullopt;
  std::vector<std::string> params;
  for (size_t i = 0; i < route.pattern.size(); ++i) {
    if (route.pattern[i] == ":")
      params.push_back(parts[i + 1]);
    else if (route.pattern[i] != parts[i + 1])
      return std::nullopt;
  }
  return params;
}

}  // namespace

// Checks in this order: a route under /v1 (404), the bearer token unless the route is open
// (401), a POST body that is JSON (400 invalid_json, before 404 for an unknown POST route), the
// body's schema (400 invalid_request with its JSON path); then the handler.
void Service::handle(const Request& req, std::function<void(Response)> done) {
  // Lambdas in a member: the handlers reach the private route members.
  static const std::vector<Route> kRoutes = {
      {"GET", {"health"}, nullptr, true, [](Service& s, RouteCall& c) { c.done(s.health()); }},
      {"GET",
       {"version"},
       nullptr,
       false,
       [](Service&, RouteCall& c) {
         c.done(ok({{"name", "hatpd"}, {"version", "0.1.0"}, {"api", "v1"}}));
       }},
      {"POST",
       {"domains"},
       "domain_request",
       false,
       [](Service& s, RouteCall& c) { c.done(s.postDomain(c.body)); }},
      {"GET",
       {"domains"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.listDomains()); }},
      {"GET",
       {"domains", ":"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.getDomain(c.params[0])); }},
      {"DELETE",
       {"domains", ":"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.deleteDomain(c.params[0])); }},
      {"POST",
       {"sessions"},
       "session_request",
       false,
       [](Service& s, RouteCall& c) { c.done(s.postSession(c.body)); }},
      {"GET",
       {"sessions"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.listSessions()); }},
      {"GET",
       {"sessions", ":"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.getSession(c.params[0])); }},
      {"DELETE",
       {"sessions", ":"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.deleteSession(c.params[0])); }},
      {"GET",
       {"sessions", ":", "beliefs", ":"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.getBeliefs(c.params[0], c.params[1])); }},
      {"GET",
       {"sessions", ":", "divergences"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.getDivergences(c.params[0])); }},
      {"GET",
       {"sessions", ":", "occupancy"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) {
         auto it = c.request.query.find("keys");
         const bool keys =
             it != c.request.query.end() && (it->second == "true" || it->second == "1");
         c.done(s.getOccupancy(c.params[0], keys));
       }},
      {"POST",
       {"sessions", ":", "updates"},
       "update_request",
       false,
       [](Service& s, RouteCall& c) { c.done(s.postUpdate(c.params[0], c.body)); }},
      {"POST",
       {"sessions", ":", "plans"},
       "plan_request",
       false,
       [](Service& s, RouteCall& c) { s.postPlan(c.params[0], c.body, c.done); }},
      {"POST",
       {"sessions", ":", "execute"},
       "plan_request",
       false,
       [](Service& s, RouteCall& c) {  // a plan request in execute mode
         c.body["options"]["execute"] = true;
         s.postPlan(c.params[0], c.body, c.done);
       }},
      {"GET",
       {"plans", ":"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) {
         int64_t wait = 0;
         if (auto it = c.request.query.find("wait_ms"); it != c.request.query.end()) {
           try {
             wait = std::stoll(it->second);
           } catch (...) {
             return c.done(errorResponse(400, "invalid_query", "wait_ms must be an integer",
                                         {{"path", "?wait_ms"}}));
           }
         }
         s.getPlan(c.params[0], std::clamp<int64_t>(wait, 0, s.config_.maxWaitMs), c.done);
       }},
      {"DELETE",
       {"plans", ":"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.deletePlan(c.params[0])); }},
      {"GET",
       {"cluster"},
       nullptr,
       false,
       [](Service& s, RouteCall& c) { c.done(s.clusterView()); }},
      {"POST",
       {"plan"},
       "stateless_plan_request",
       false,
       [](Service& s, RouteCall& c) { s.postStatelessPlan(c.body, c.done); }},
  };

  auto parts = splitPath(req.path);
  auto notFound = [&] {
    done(errorResponse(404, "not_found", "no route " + req.method + " " + req.path));
  };
  if (parts.size() < 2 || parts[0] != "v1") return notFound();
  const Route* route = nullptr;
  std::vector<std::string> params;
  for (const Route& r : kRoutes)
    if (auto p = matchRoute(r, req.method, parts)) {
      route = &r;
      params = std::move(*p);
      break;
    }
  if (!(route && route->open) && !authorized(req))
    return done(errorResponse(401, "unauthorized", "missing or wrong bearer token"));
  json body;
  if (req.method == "POST") {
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
  if (!route) return notFound();
  if (route->schema)
    if (auto v = validateRequest(route->schema, body)) return done(invalidBody(*v));
  if (auto moved = clusterCheck(req, parts, done)) return done(std::move(*moved));
  RouteCall call{req, std::move(params), body, done};
  route->handler(*this, call);
}

Response Service::health() const {
  double up = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
  json out = {{"status", "ok"}, {"uptime_s", up}, {"queued_jobs", queuedJobs()}};
  if (ownership_) out["cluster"] = ownership_->health();
  return ok(out);
}

}  // namespace hatp::server
