// Stateless planning (POST /v1/plan): HATP or HDDL text planned without a session, compiled
// models cached by their text.
#include <boost/asio/post.hpp>

#include "hatp/hddl.hpp"
#include "hatp/planning.hpp"
#include "hatp/social_rules.hpp"
#include "responses.hpp"
#include "service_state.hpp"

namespace hatp::server {

std::shared_ptr<const Model> Service::cachedModel(const std::string& key) {
  std::lock_guard lock(cacheMutex_);
  for (auto it = modelCache_.begin(); it != modelCache_.end(); ++it)
    if (it->first == key) {
      // Most recently used first.
      auto entry = *it;
      modelCache_.erase(it);
      modelCache_.push_front(entry);
      return entry.second;
    }
  return nullptr;
}

void Service::cacheModel(const std::string& key, std::shared_ptr<const Model> model) {
  std::lock_guard lock(cacheMutex_);
  modelCache_.push_front({key, std::move(model)});
  while (modelCache_.size() > 16) modelCache_.pop_back();
}

// POST /v1/plan with {"hddl": {"domain", "problem"}}: the problem's own task network is the
// goal; the first plan by default (as `hatp plan --hddl`), with the IPC plan text.
void Service::postStatelessHddl(const json& body, std::function<void(Response)> done) {
  HddlInput in;
  in.domainText = body["hddl"]["domain"].get<std::string>();
  in.problemText = body["hddl"]["problem"].get<std::string>();
  HddlProblem problem;
  try {
    problem = compileHddl(in, registry_);
  } catch (const DiagnosticError& e) {
    return done(
        errorResponse(400, "invalid_domain", "the HDDL domain or problem has errors",
                      {{"path", "/hddl"}, {"diagnostics", diagnosticsJson(e.diagnostics())}}));
  }
  std::string goalText;
  for (const auto& g : problem.goal) {
    if (!goalText.empty()) goalText += "; ";
    goalText += g.text;
  }
  json options = body.value("options", json::object());
  if (!options.contains("mode")) options["mode"] = "first";
  auto state = std::make_unique<State>(*problem.model);
  Response err;
  auto job = submit(nullptr, problem.model, std::move(state), std::move(problem.goal), goalText,
                    options, &err, "", true);
  if (!job) return done(err);
  answerWhenFinished(job, std::move(done));
}

void Service::postStatelessPlan(const json& body, std::function<void(Response)> done) {
  if (body.contains("hddl")) return postStatelessHddl(body, std::move(done));
  ModelInput in;
  in.domainName = "domain";
  in.domainText = body["domain"].get<std::string>();
  if (body.contains("state")) in.states.push_back({"state", body["state"].get<std::string>()});
  if (body.contains("functions"))
    for (auto& [name, value] : body["functions"].items())
      in.functionBindings.push_back(name + "=" +
                                    (value.is_string() ? value.get<std::string>() : value.dump()));
  json options = body.value("options", json::object());
  try {
    addRequestRules(in, options.value("social_rules", json()));
  } catch (const std::invalid_argument& e) {
    return done(
        errorResponse(400, "invalid_options", e.what(), {{"path", "/options/social_rules/add"}}));
  }
  // Scripts send the same domain again and again: compiled models are cached by their text.
  std::string key = in.domainText + '\x1f' + (in.states.empty() ? "" : in.states[0].second);
  for (const auto& f : in.functionBindings) key += '\x1f' + f;
  for (const auto& [name, text] : in.socialRules) key += '\x1e' + text;
  std::shared_ptr<const Model> model = cachedModel(key);
  if (!model) {
    try {
      model = compileModel(in, registry_);
    } catch (const DiagnosticError& e) {
      return done(
          errorResponse(400, "invalid_domain", "the domain or state has errors",
                        {{"path", "/domain"}, {"diagnostics", diagnosticsJson(e.diagnostics())}}));
    }
    cacheModel(key, model);
  }
  std::string goalText = body["goal"].get<std::string>();
  Goal goal;
  try {
    goal = compileGoal(*model, goalText);
  } catch (const DiagnosticError& e) {
    return done(
        errorResponse(400, "invalid_goal", e.what(),
                      {{"path", "/goal"}, {"diagnostics", diagnosticsJson(e.diagnostics())}}));
  }
  auto state = std::make_unique<State>(*model);
  Response err;
  auto job = submit(nullptr, model, std::move(state), std::move(goal), goalText, options, &err);
  if (!job) return done(err);
  answerWhenFinished(job, std::move(done));
}

void Service::answerWhenFinished(const std::shared_ptr<Job>& job,
                                 std::function<void(Response)> done) {
  // Answer with the plan itself (its result, serialized once) when the job finishes; the job
  // is then forgotten.
  std::lock_guard lock(mutex_);
  auto finishOnce = [this, done, job] {
    Response plain;
    {
      std::lock_guard l(mutex_);
      if (job->resultText)
        plain.raw = job->resultText;
      else  // cancelled before it ran: finishJob has not serialized it yet
        plain.body = job->result;
      jobs_.erase(job->id);
    }
    done(std::move(plain));
  };
  if (job->finished()) {
    boost::asio::post(io_, finishOnce);
  } else {
    job->resultWaiters.push_back(std::move(finishOnce));
  }
}

}  // namespace hatp::server
