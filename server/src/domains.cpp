// Domains: compiled once when posted, kept with their source and a summary.
#include "hatp/planning.hpp"
#include "responses.hpp"
#include "service_state.hpp"

namespace hatp::server {

std::shared_ptr<Service::Domain> Service::compileDomain(const std::string& id,
                                                        const std::string& name,
                                                        const std::string& source,
                                                        Response* error) {
  ModelInput in;
  in.domainName = name.empty() ? "domain" : name;
  in.domainText = source;
  std::shared_ptr<const Model> model;
  try {
    model = compileModel(in, registry_);
  } catch (const DiagnosticError& e) {
    *error = errorResponse(400, "invalid_domain", "the domain has errors",
                           {{"diagnostics", diagnosticsJson(e.diagnostics())}});
    return nullptr;
  }
  auto d = std::make_shared<Domain>();
  d->id = id;
  d->name = name;
  d->source = source;
  json actions = json::array(), methods = json::array(), types = json::array();
  for (const auto& a : model->actions) actions.push_back(a.name);
  for (const auto& ct : model->compoundTasks) methods.push_back(ct.name);
  for (const auto& t : model->types) types.push_back(t.name);
  d->summary = {{"types", types},
                {"actions", actions},
                {"tasks", methods},
                {"entities", model->entities.size()},
                {"warnings", diagnosticsJson(model->warnings)}};
  return d;
}

Response Service::postDomain(const json& body) {
  std::string id = newId('d');
  Response err;
  auto d = compileDomain(id, body.value("name", id), body["source"].get<std::string>(), &err);
  if (!d) return err;
  d->createdMs = nowMs();
  try {
    store_->putDomain({d->id, d->name, d->source, d->createdMs});
  } catch (const StoreError& e) {
    return errorResponse(500, "storage_error", e.what());
  }
  std::lock_guard lock(mutex_);
  domains_[id] = d;
  json out = {{"id", id}, {"name", d->name}, {"summary", d->summary}};
  return ok(out, 201);
}

Response Service::listDomains() {
  std::lock_guard lock(mutex_);
  json out = json::array();
  for (auto& [id, d] : domains_) out.push_back({{"id", id}, {"name", d->name}});
  return ok({{"domains", out}});
}

Response Service::getDomain(const std::string& id) {
  std::lock_guard lock(mutex_);
  auto it = domains_.find(id);
  if (it == domains_.end()) return errorResponse(404, "not_found", "no domain " + id);
  const Domain& d = *it->second;
  return ok({{"id", d.id}, {"name", d.name}, {"source", d.source}, {"summary", d.summary}});
}

Response Service::deleteDomain(const std::string& id) {
  std::lock_guard lock(mutex_);
  if (!domains_.count(id)) return errorResponse(404, "not_found", "no domain " + id);
  for (auto& [sid, s] : sessions_)
    if (s->domainId == id)
      return errorResponse(409, "in_use", "domain " + id + " is used by session " + sid,
                           {{"session", sid}});
  try {
    store_->deleteDomain(id);
  } catch (const StoreError& e) {
    return errorResponse(500, "storage_error", e.what());
  }
  domains_.erase(id);
  return ok({{"deleted", id}});
}

}  // namespace hatp::server
