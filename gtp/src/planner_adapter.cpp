#include "hatp/gtp/planner_adapter.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>

#include "hatp/eval.hpp"
#include "hatp/gtp/visibility.hpp"

namespace hatp::gtp {

namespace {

using Clock = std::chrono::steady_clock;
constexpr size_t kRecent = 32;

int fixedArity(Predicate p) {
  switch (p) {
    case Predicate::Navigate:
      return 3;
    case Predicate::Pick:
      return 2;
    case Predicate::Place:
      return 3;
    case Predicate::Give:
      return 3;
    case Predicate::Show:
      return 3;
    case Predicate::MakeAccessible:
      return -1;  // 3 or 4
    case Predicate::See:
      return 2;
    case Predicate::Reach:
      return 2;
    case Predicate::PathLength:
      return 3;
    case Predicate::Count:
      break;
  }
  return -1;
}

class GeometricFunction : public hatp::ExternalFunction {
 public:
  GeometricFunction(PlannerAdapter* adapter, Predicate p) : adapter_(adapter), predicate_(p) {}
  hatp::BaseKind resultKind() const override {
    return predicate_ == Predicate::PathLength ? hatp::BaseKind::Number : hatp::BaseKind::Bool;
  }
  int arity() const override { return fixedArity(predicate_); }
  hatp::FunctionResult call(const hatp::FunctionCall& call) const override {
    return adapter_->evaluate(predicate_, call);
  }
  Predicate predicate() const { return predicate_; }

 private:
  PlannerAdapter* adapter_;
  Predicate predicate_;
};

nlohmann::json solutionJson(const GeometricSolution& s, const GeometricWorld& world) {
  nlohmann::json j;
  j["predicate"] = predicateName(s.predicate);
  j["args"] = s.args;
  j["alternative"] = s.alternative;
  const nlohmann::json task = s.task.toJson(world);
  for (auto it = task.begin(); it != task.end(); ++it) j[it.key()] = it.value();
  if (!s.details.is_null()) j["visibility"] = s.details;
  return j;
}

class GeometricAttachment : public hatp::Attachment {
 public:
  GeometricAttachment(std::shared_ptr<const GeometricSolution> s,
                      std::shared_ptr<const GeometricWorld> world)
      : solution_(std::move(s)), world_(std::move(world)) {}
  std::string toJson() const override { return solutionJson(*solution_, *world_).dump(); }

 private:
  std::shared_ptr<const GeometricSolution> solution_;
  std::shared_ptr<const GeometricWorld> world_;
};

void collectCalls(const hatp::Model& m, uint32_t id,
                  std::vector<std::pair<uint32_t, uint32_t>>& out) {
  // (function index, call node)
  if (id == hatp::kNone) return;
  const hatp::ExprNode& n = m.exprs[id];
  switch (n.op) {
    case hatp::Op::Const:
    case hatp::Op::Var:
      return;
    case hatp::Op::And:
    case hatp::Op::Or:
      for (uint32_t i = 0; i < n.b; ++i) collectCalls(m, m.lists[n.a + i], out);
      return;
    case hatp::Op::Call:
      out.emplace_back(uint32_t(n.imm), id);
      for (uint32_t i = 0; i < n.b; ++i) collectCalls(m, m.lists[n.a + i], out);
      return;
    case hatp::Op::Exist:
      collectCalls(m, n.b, out);
      return;
    case hatp::Op::Forall:
      collectCalls(m, n.b, out);
      collectCalls(m, n.c, out);
      return;
    case hatp::Op::Neg:
    case hatp::Op::Not:
      collectCalls(m, n.a, out);
      return;
    case hatp::Op::AtomGet:
    case hatp::Op::SetSize:
      collectCalls(m, n.a, out);
      return;
    default:
      collectCalls(m, n.a, out);
      collectCalls(m, n.b, out);
      return;
  }
}

}  // namespace

const char* predicateName(Predicate p) {
  switch (p) {
    case Predicate::Navigate:
      return "canNavigate";
    case Predicate::Pick:
      return "canPick";
    case Predicate::Place:
      return "canPlace";
    case Predicate::Give:
      return "canGive";
    case Predicate::Show:
      return "canShow";
    case Predicate::MakeAccessible:
      return "canMakeAccessible";
    case Predicate::See:
      return "canSee";
    case Predicate::Reach:
      return "canReach";
    case Predicate::PathLength:
      return "pathLength";
    case Predicate::Count:
      break;
  }
  return "?";
}

bool movesWorld(Predicate p) {
  return p != Predicate::See && p != Predicate::Reach && p != Predicate::PathLength;
}

nlohmann::json AdapterStats::toJson() const {
  return {{"calls", calls},       {"cache_hits", cacheHits},
          {"computed", computed}, {"failures", failures},
          {"applied", applied},   {"undone", undone},
          {"repairs", repairs},   {"repair_attempts", repairAttempts},
          {"rechosen", rechosen}, {"geometry_ms", geometrySeconds * 1000}};
}

bool PlannerAdapter::Query::operator==(const Query& o) const {
  return predicate == o.predicate && argc == o.argc && state == o.state &&
         std::equal(args, args + 4, o.args);
}

size_t PlannerAdapter::QueryHash::operator()(const Query& q) const {
  uint64_t h = q.state ^ (uint64_t(q.predicate) << 56) ^ (uint64_t(q.argc) << 48);
  for (int i = 0; i < 4; ++i) h = (h ^ uint64_t(uint32_t(q.args[i]))) * 0x100000001B3ull;
  return size_t(h ^ (h >> 29));
}

PlannerAdapter::PlannerAdapter(std::shared_ptr<GeometricWorld> world, AdapterOptions options)
    : world_(std::move(world)), options_(std::move(options)) {
  if (!world_) throw std::invalid_argument("PlannerAdapter: no world");
  if (options_.strategy != 1 && options_.strategy != 2)
    throw std::invalid_argument("geometric strategy must be 1 or 2, not " +
                                std::to_string(options_.strategy));
  if (options_.alternatives < 1) options_.alternatives = 1;
  for (int p = 0; p < int(Predicate::Count); ++p)
    functions_.push_back(std::make_shared<GeometricFunction>(this, Predicate(p)));
  baseHash_ = worldHash();
}

PlannerAdapter::~PlannerAdapter() = default;

void PlannerAdapter::registerFunctions(hatp::FunctionRegistry& registry) {
  for (int p = 0; p < int(Predicate::Count); ++p)
    registry.add(predicateName(Predicate(p)), functions_[size_t(p)]);
}

void PlannerAdapter::bind(const hatp::Model& model) {
  model_ = &model;
  const size_t n = model.entities.size();
  agentOf_.assign(n, -1);
  objectOf_.assign(n, -1);
  locationOf_.assign(n, -1);
  supportOf_.assign(n, -1);
  for (size_t e = 0; e < n; ++e) {
    const std::string& name = model.entities[e].name;
    agentOf_[e] = world_->agentIndex(name);
    objectOf_[e] = world_->objectIndex(name);
    locationOf_[e] = world_->locationIndex(name);
    supportOf_[e] = world_->supportIndex(name);
    if (supportOf_[e] < 0 && objectOf_[e] >= 0)
      for (size_t s = 0; s < world_->supports().size(); ++s)
        if (world_->supports()[s].furniture == objectOf_[e]) {
          supportOf_[e] = int(s);
          break;
        }
  }
  actions_.assign(model.actions.size(), {});
  for (size_t a = 0; a < model.actions.size(); ++a) {
    const hatp::ActionSchema& action = model.actions[a];
    std::vector<std::pair<uint32_t, uint32_t>> calls;
    collectCalls(model, action.precondition, calls);
    ActionInfo& info = actions_[a];
    int moving = 0;
    std::string names;
    for (const auto& [fn, node] : calls) {
      const auto* f = dynamic_cast<const GeometricFunction*>(model.functions[fn].external.get());
      if (!f) continue;
      bool ours = false;
      for (const auto& mine : functions_) ours = ours || mine.get() == f;
      if (!ours) continue;
      ActionCall ac;
      ac.predicate = f->predicate();
      const hatp::ExprNode& call = model.exprs[node];
      for (uint32_t i = 0; i < call.b; ++i) {
        const hatp::ExprNode& arg = model.exprs[model.lists[call.a + i]];
        if (arg.op == hatp::Op::Var && arg.a < action.params.size())
          ac.params.push_back(int32_t(arg.a));
        else if (arg.op == hatp::Op::Const && arg.imm >= 0 && size_t(arg.imm) < n)
          ac.params.push_back(-2 - int32_t(arg.imm));
        else
          ac.params.push_back(-1);  // computed: matched by predicate only
      }
      if (movesWorld(ac.predicate)) {
        ++moving;
        names += std::string(names.empty() ? "" : " and ") + predicateName(ac.predicate);
      }
      info.calls.push_back(std::move(ac));
    }
    info.geometric = !info.calls.empty();
    if (moving > 1) {
      std::string where = action.loc.file < model.sources.names.size()
                              ? model.sources.names[action.loc.file] + ":" +
                                    std::to_string(action.loc.line) + ":" +
                                    std::to_string(action.loc.column) + ": "
                              : "";
      throw std::invalid_argument(where + "action '" + action.name + "' calls " + names +
                                  ", which both change the geometric world; split it into two "
                                  "actions");
    }
  }
}

uint64_t PlannerAdapter::worldHash() const {
  // The occupancy map is not in snapshots (sensors change it, not actions): its version is.
  return world_->snapshot().hash() ^ (world_->occupancy().version() * 0x9E3779B97F4A7C15ull);
}

namespace {
void mix(uint64_t& h, const void* data, size_t n) {
  auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
}
void mix(uint64_t& h, double v) {
  if (v == 0) v = 0;  // -0 == 0
  mix(h, &v, sizeof v);
}
void mixAgent(uint64_t& h, const GeometricWorld& w, int a) {
  const Agent& agent = w.agent(a);
  mix(h, &a, sizeof a);
  mix(h, agent.base.x);
  mix(h, agent.base.y);
  mix(h, agent.base.theta);
  for (Eigen::Index i = 0; i < agent.joints.size(); ++i) mix(h, agent.joints[i]);
}
void mixObject(uint64_t& h, const GeometricWorld& w, int o) {
  const Object& obj = w.object(o);
  mix(h, &o, sizeof o);
  for (int i = 0; i < 12; ++i) mix(h, obj.pose.matrix().data()[i]);
  const int holder = obj.heldBy ? obj.heldBy->agent : -1;
  mix(h, &holder, sizeof holder);
  if (obj.heldBy)
    for (int i = 0; i < 12; ++i) mix(h, obj.heldBy->linkToObject.matrix().data()[i]);
}
Eigen::AlignedBox3d grown(Eigen::AlignedBox3d b, double by) {
  b.min() -= Eigen::Vector3d::Constant(by);
  b.max() += Eigen::Vector3d::Constant(by);
  return b;
}
}  // namespace

PlannerAdapter::Query PlannerAdapter::cacheKey(const Query& q) const {
  Query key = q;
  key.state = dependencyHash(q);
  return key;
}

// What a query's answer depends on: the agents and objects it names, every other agent and
// object whose bounds meet the region it works in (the named agents' reach and footprint, the
// viewer's line of sight), and the occupancy map. Navigation (and making accessible on any
// support) works everywhere: the whole state.
uint64_t PlannerAdapter::dependencyHash(const Query& q) const {
  const GeometricWorld& w = *world_;
  const bool everywhere = q.predicate == Predicate::Navigate ||
                          q.predicate == Predicate::PathLength ||
                          (q.predicate == Predicate::MakeAccessible && q.argc == 3);
  if (everywhere) return q.state;
  std::vector<int> agents, objects;
  for (int i = 0; i < q.argc; ++i) {
    if (const int a = scene(q.args[i], 'a'); a >= 0) agents.push_back(a);
    if (const int o = scene(q.args[i], 'o'); o >= 0) {
      objects.push_back(o);
    } else if (const int sp = scene(q.args[i], 's'); sp >= 0) {
      objects.push_back(w.supports()[size_t(sp)].furniture);
    }
  }
  // A giver may turn and step up to 0.4 m before the hand-over.
  const double slack = q.predicate == Predicate::Give ? 0.6 : 0.15;
  std::vector<Eigen::AlignedBox3d> region;
  auto bodiesOf = [&](int a) {
    Eigen::AlignedBox3d b;
    for (const auto& lb : w.agent(a).bodies) b.extend(w.collision().bounds(lb.body));
    for (const auto& o : w.objects())
      if (o.heldBy && o.heldBy->agent == a) b.extend(w.collision().bounds(o.body));
    return b;
  };
  for (int a : agents) {
    region.push_back(grown(bodiesOf(a), slack));
    for (size_t e = 0; e < w.agent(a).effectors.size(); ++e) {
      const KinematicChain& chain = w.agent(a).effectors[e].chain;
      const Eigen::Vector3d c = w.chainBasePose(a, int(e)) * chain.reachCenter();
      const double r = chain.maxReach() + 0.15 + slack;
      region.emplace_back(c - Eigen::Vector3d::Constant(r), c + Eigen::Vector3d::Constant(r));
    }
  }
  for (int o : objects) region.push_back(grown(w.collision().bounds(w.object(o).body), 0.05));
  // Lines of sight: from the viewer's eye over everything above.
  if ((q.predicate == Predicate::See || q.predicate == Predicate::Show) && !agents.empty()) {
    const int viewer = agents.back();
    if (w.agent(viewer).eye) {
      Eigen::AlignedBox3d sight;
      for (const auto& b : region) sight.extend(b);
      sight.extend(w.eyePosition(viewer));
      region.push_back(sight);
    }
  }
  auto meets = [&](const Eigen::AlignedBox3d& b) {
    for (const auto& r : region)
      if (r.intersects(b)) return true;
    return false;
  };
  uint64_t h = 14695981039346656037ull;
  const uint64_t occupancy = w.occupancy().version();
  mix(h, &occupancy, sizeof occupancy);
  for (int a = 0; a < int(w.agents().size()); ++a)
    if (std::find(agents.begin(), agents.end(), a) != agents.end() || meets(bodiesOf(a)))
      mixAgent(h, w, a);
  for (int o = 0; o < int(w.objects().size()); ++o) {
    const Object& obj = w.object(o);
    const bool named = std::find(objects.begin(), objects.end(), o) != objects.end();
    if (named ||
        (obj.heldBy &&
         std::find(agents.begin(), agents.end(), obj.heldBy->agent) != agents.end()) ||
        meets(w.collision().bounds(obj.body)))
      mixObject(h, w, o);
  }
  return h;
}

uint64_t PlannerAdapter::stateHash() const {
  return stack_.empty() ? baseHash_ : stack_.back().hashAfter;
}

std::string PlannerAdapter::entityName(int32_t e) const {
  if (!model_ || e < 0 || size_t(e) >= model_->entities.size()) return "NULL";
  return model_->entities[size_t(e)].name;
}

int PlannerAdapter::scene(int32_t e, char kind) const {
  if (e < 0 || size_t(e) >= agentOf_.size()) return -1;
  switch (kind) {
    case 'a':
      return agentOf_[size_t(e)];
    case 'o':
      return objectOf_[size_t(e)];
    case 'l':
      return locationOf_[size_t(e)];
    case 's':
      return supportOf_[size_t(e)];
  }
  return -1;
}

void PlannerAdapter::badArgument(Predicate p, int32_t entity, const char* what) const {
  throw hatp::EvalError(hatp::SourceLoc{}, std::string(predicateName(p)) + ": '" +
                                               entityName(entity) + "' is not " + what +
                                               " of the scene '" + world_->name() + "'");
}

TaskResult PlannerAdapter::runTask(const Query& q, const TaskOptions& o) {
  auto need = [&](int i, char kind, const char* what) {
    int v = scene(q.args[i], kind);
    if (v < 0) badArgument(q.predicate, q.args[i], what);
    return v;
  };
  GeometricWorld& w = *world_;
  switch (q.predicate) {
    case Predicate::Pick:
      return pickTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"), o);
    case Predicate::Place:
      return placeTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                       need(2, 's', "a support"), o);
    case Predicate::Give:
      return giveTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                      need(2, 'a', "an agent"), o);
    case Predicate::Show:
      return showTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                      need(2, 'a', "an agent"), o);
    case Predicate::MakeAccessible:
      if (q.argc == 3)
        return makeAccessibleTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                                  need(2, 'a', "an agent"), -1, o);
      return makeAccessibleTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                                need(3, 'a', "an agent"), need(2, 's', "a support"), o);
    default:
      break;
  }
  return {};
}

std::shared_ptr<GeometricSolution> PlannerAdapter::compute(const Query& q, int firstCandidate) {
  auto s = std::make_shared<GeometricSolution>();
  s->predicate = q.predicate;
  for (int i = 0; i < q.argc; ++i) s->args.push_back(entityName(q.args[i]));
  auto need = [&](int i, char kind, const char* what) {
    int v = scene(q.args[i], kind);
    if (v < 0) badArgument(q.predicate, q.args[i], what);
    return v;
  };
  TaskOptions o = options_.task;
  o.firstCandidate = firstCandidate;
  GeometricWorld& w = *world_;
  const auto t0 = Clock::now();
  // Manipulation first without arm motions (poses and IK only, a few ms): when no candidate
  // passes that, none passes with motions either, and the answer is false without a planner
  // run; otherwise the full task starts at the first candidate that did.
  const bool manipulation = q.predicate == Predicate::Pick || q.predicate == Predicate::Place ||
                            q.predicate == Predicate::Give || q.predicate == Predicate::Show ||
                            q.predicate == Predicate::MakeAccessible;
  if (manipulation && o.planMotions) {
    o.planMotions = false;
    TaskResult quick = runTask(q, o);
    o.planMotions = true;
    if (!quick.ok) {
      s->task = std::move(quick);
      stats_.geometrySeconds += std::chrono::duration<double>(Clock::now() - t0).count();
      ++stats_.computed;
      return s;
    }
    o.firstCandidate = quick.candidate;
  }
  switch (q.predicate) {
    case Predicate::Navigate:
      s->task = navigateTask(w, need(0, 'a', "an agent"), need(2, 'l', "a location"), o);
      break;
    case Predicate::Pick:
      s->task = pickTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"), o);
      break;
    case Predicate::Place:
      s->task = placeTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                          need(2, 's', "a support"), o);
      break;
    case Predicate::Give:
      s->task = giveTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                         need(2, 'a', "an agent"), o);
      break;
    case Predicate::Show:
      s->task = showTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                         need(2, 'a', "an agent"), o);
      break;
    case Predicate::MakeAccessible:
      if (q.argc == 3)
        s->task = makeAccessibleTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                                     need(2, 'a', "an agent"), -1, o);
      else
        s->task = makeAccessibleTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"),
                                     need(3, 'a', "an agent"), need(2, 's', "a support"), o);
      break;
    case Predicate::See: {
      VisibilityResult v =
          canSee(w, need(0, 'a', "an agent"), need(1, 'o', "an object"), o.visibility);
      s->task.task = "see";
      s->task.ok = v.visible;
      s->task.reason = v.reason;
      s->task.candidates = 1;
      s->task.candidate = v.visible ? 0 : -1;
      s->details = v.toJson();
      break;
    }
    case Predicate::Reach:
      s->task = reachTask(w, need(0, 'a', "an agent"), need(1, 'o', "an object"), o);
      break;
    case Predicate::PathLength:
    case Predicate::Count:
      break;
  }
  stats_.geometrySeconds += std::chrono::duration<double>(Clock::now() - t0).count();
  ++stats_.computed;
  return s;
}

const std::shared_ptr<const GeometricSolution>* PlannerAdapter::solutionAt(const Query& q,
                                                                           uint32_t alternative,
                                                                           std::string* failure) {
  Entry local;
  Entry* e = &local;
  if (options_.cache) e = &cache_[cacheKey(q)];
  const bool known = alternative < e->solutions.size() || e->exhausted;
  if (known) ++stats_.cacheHits;
  // Alternatives are found in order: the k-th resumes after the (k-1)-th's candidate.
  while (e->solutions.size() <= alternative && !e->exhausted) {
    auto s = compute(q, e->nextCandidate);
    if (s->task.ok) {
      s->alternative = uint32_t(e->solutions.size());
      e->nextCandidate = s->task.candidate + 1;
      if (e->nextCandidate >= s->task.candidates) e->exhausted = true;
      e->solutions.push_back(std::move(s));
    } else {
      e->exhausted = true;
      e->failure = s->task.reason;
    }
  }
  if (alternative < e->solutions.size()) {
    if (!options_.cache) {
      // Keep the answer alive beyond this call.
      static thread_local std::shared_ptr<const GeometricSolution> held;
      held = e->solutions[alternative];
      return &held;
    }
    return &e->solutions[alternative];
  }
  if (failure) *failure = e->failure.empty() ? "no further alternative" : e->failure;
  return nullptr;
}

std::shared_ptr<const hatp::Attachment> PlannerAdapter::attach(
    const std::shared_ptr<const GeometricSolution>& s) const {
  return std::make_shared<GeometricAttachment>(s, world_);
}

hatp::FunctionResult PlannerAdapter::evaluate(Predicate predicate, const hatp::FunctionCall& call) {
  if (gate_ && !gate_()) {
    hatp::FunctionResult symbolic;
    symbolic.number = 1;
    std::shared_ptr<const StoredAnswers> stored;
    {
      std::lock_guard<std::mutex> lock(storedMutex_);
      stored = stored_;
    }
    if (stored) {
      std::string label =
          predicateName(predicate == Predicate::PathLength ? Predicate::Navigate : predicate);
      label += "(";
      for (size_t i = 0; i < call.args.size(); ++i) {
        const hatp::Value v = call.args[i];
        label += (i ? ", " : "") + (v >= 0 && size_t(v) < call.model.entities.size()
                                        ? call.model.entities[size_t(v)].name
                                        : std::string("NULL"));
      }
      label += ")";
      if (auto it = stored->find(label); it != stored->end()) {
        if (predicate == Predicate::PathLength)
          symbolic.number = it->second.length;
        else
          symbolic.number = it->second.ok ? 1 : 0;
        return symbolic;
      }
    }
    if (predicate != Predicate::PathLength) return symbolic;
    symbolic.number = 0;
    auto centre = [&](hatp::Value v) -> std::optional<Eigen::Vector2d> {
      if (v < 0 || size_t(v) >= call.model.entities.size()) return std::nullopt;
      const int l = world_->locationIndex(call.model.entities[size_t(v)].name);
      if (l < 0) return std::nullopt;
      const Location& loc = world_->locations()[size_t(l)];
      return loc.pose ? Eigen::Vector2d(loc.pose->x, loc.pose->y) : loc.region.center();
    };
    if (call.args.size() == 3)
      if (auto a = centre(call.args[1]), b = centre(call.args[2]); a && b)
        symbolic.number = (*a - *b).norm();
    return symbolic;
  }
  ++stats_.calls;
  if (&call.model != model_) bind(call.model);
  Query q;
  q.predicate = predicate;
  const size_t argc = call.args.size();
  if ((predicate == Predicate::MakeAccessible && argc != 3 && argc != 4) ||
      (fixedArity(predicate) >= 0 && argc != size_t(fixedArity(predicate))))
    throw hatp::EvalError(hatp::SourceLoc{}, std::string(predicateName(predicate)) + " takes " +
                                                 (predicate == Predicate::MakeAccessible
                                                      ? std::string("3 or 4")
                                                      : std::to_string(fixedArity(predicate))) +
                                                 " arguments, " + std::to_string(argc) + " given");
  q.argc = uint8_t(argc);
  hatp::FunctionResult result;
  for (size_t i = 0; i < argc; ++i) {
    if (call.args[i] == hatp::kNull) {
      ++stats_.failures;
      return result;  // NULL entity: false
    }
    q.args[i] = int32_t(call.args[i]);
  }
  if (searchState_ && &call.state != searchState_ && !replay_.empty()) {
    // A replay of the plan found (the geometry is back at the start): its own solutions.
    const Predicate as = predicate == Predicate::PathLength ? Predicate::Navigate : predicate;
    for (const auto& [rq, sol] : replay_) {
      if (rq.predicate != as || rq.argc != q.argc || !std::equal(rq.args, rq.args + 4, q.args))
        continue;
      if (predicate == Predicate::PathLength) {
        const auto& path = sol->task.basePath;
        for (size_t i = 1; i < path.size(); ++i)
          result.number += std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y);
      } else {
        result.number = 1;
        result.attachment = attach(sol);
      }
      return result;
    }
  }
  q.state = stateHash();
  if (predicate == Predicate::PathLength) {
    // The same query as canNavigate's, usually answered from the cache.
    q.predicate = Predicate::Navigate;
    const uint32_t alt = options_.strategy == 2 ? call.alternative : 0;
    if (alt < options_.alternatives)
      if (auto* found = solutionAt(q, alt, nullptr)) {
        const auto& path = (*found)->task.basePath;
        for (size_t i = 1; i < path.size(); ++i)
          result.number += std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y);
      }
    return result;
  }
  lastAlternative_ = call.alternative;
  const bool alternatives = options_.strategy == 2 && movesWorld(predicate);
  const uint32_t alt = alternatives ? call.alternative : 0;
  std::shared_ptr<const GeometricSolution> s;
  std::string failure = "no alternative " + std::to_string(alt) + " (at most " +
                        std::to_string(options_.alternatives) + ")";
  if (alt < options_.alternatives) {
    if (auto* found = solutionAt(q, alt, &failure)) s = *found;
  }
  if (!s && options_.strategy == 1 && !repairing_ && !stack_.empty()) {
    s = repair(q);
    q.state = stateHash();
  }
  Recent r;
  r.call.query = q;
  r.call.alternative = alt;
  r.call.solution = s;
  r.serial = ++serial_;
  if (recent_.size() < kRecent)
    recent_.push_back(std::move(r));
  else
    recent_[serial_ % kRecent] = std::move(r);
  if (!s) {
    ++stats_.failures;
    std::string args;
    for (int i = 0; i < q.argc; ++i) args += (i ? ", " : "") + entityName(q.args[i]);
    lastFailure_ = std::string(predicateName(predicate)) + "(" + args + "): " + failure;
    return result;
  }
  result.number = 1;
  result.attachment = attach(s);
  if (alternatives && alt + 1 < options_.alternatives && options_.cache) {
    const Entry& e = cache_[cacheKey(q)];
    result.moreAlternatives = e.solutions.size() > alt + 1 || !e.exhausted;
  } else if (alternatives && alt + 1 < options_.alternatives) {
    result.moreAlternatives = true;
  }
  return result;
}

bool PlannerAdapter::afterApply(const hatp::StepView& step, hatp::State& state) {
  if (&state.model() != model_) bind(state.model());
  if (step.action >= actions_.size() || !actions_[step.action].geometric) return true;
  const ActionInfo& info = actions_[step.action];
  Applied rec;
  rec.action = step.action;
  rec.hashBefore = stateHash();
  for (const ActionCall& ac : info.calls) {
    Query want;
    want.predicate = ac.predicate;
    want.argc = uint8_t(ac.params.size());
    bool exact = true;
    for (size_t i = 0; i < ac.params.size() && i < 4; ++i) {
      int32_t p = ac.params[i];
      if (p >= 0 && size_t(p) < step.args.size())
        want.args[i] = int32_t(step.args[size_t(p)]);
      else if (p <= -2)
        want.args[i] = -2 - p;
      else
        exact = false;
    }
    want.state = rec.hashBefore;
    // The latest call of this query in this state: the one the precondition just made.
    const Recent* best = nullptr;
    for (const Recent& r : recent_) {
      const Query& q = r.call.query;
      bool match = exact ? q == want : (q.predicate == want.predicate && q.state == want.state);
      if (match && (!best || r.serial > best->serial)) best = &r;
    }
    if (!best) continue;  // not evaluated (short-circuited)
    rec.calls.push_back(best->call);
    if (movesWorld(ac.predicate) && best->call.solution && rec.effect < 0)
      rec.effect = int(rec.calls.size() - 1);
  }
  rec.before = world_->snapshot();
  if (rec.effect >= 0) {
    applyChanges(*world_, rec.calls[size_t(rec.effect)].solution->task.changes);
    ++stats_.applied;
    rec.hashAfter = worldHash();
  } else {
    rec.hashAfter = rec.hashBefore;
  }
  stack_.push_back(std::move(rec));
  state.pushUndo(this, stack_.size() - 1);
  return true;
}

std::string PlannerAdapter::applyExecuted(const hatp::Model& model, uint32_t action,
                                          const std::vector<hatp::Value>& args,
                                          uint32_t alternative) {
  if (&model != model_) bind(model);
  if (action >= actions_.size() || !actions_[action].geometric) return "";
  // The world as it is now (changed since the last search): no trail, a fresh base hash.
  stack_.clear();
  recent_.clear();
  baseHash_ = worldHash();
  for (const ActionCall& ac : actions_[action].calls) {
    if (!movesWorld(ac.predicate)) continue;
    Query q;
    q.predicate = ac.predicate;
    q.argc = uint8_t(ac.params.size());
    std::string names;
    for (size_t i = 0; i < ac.params.size() && i < 4; ++i) {
      const int32_t p = ac.params[i];
      if (p >= 0 && size_t(p) < args.size())
        q.args[i] = int32_t(args[size_t(p)]);
      else if (p <= -2)
        q.args[i] = -2 - p;
      else
        return std::string(predicateName(ac.predicate)) + ": an argument is not a parameter";
      names += (i ? ", " : "") + entityName(q.args[i]);
    }
    q.state = baseHash_;
    std::string failure = "no solution";
    const std::shared_ptr<const GeometricSolution>* s = nullptr;
    if (alternative < options_.alternatives) s = solutionAt(q, alternative, &failure);
    if (!s && alternative > 0) s = solutionAt(q, 0, &failure);
    if (!s) return std::string(predicateName(ac.predicate)) + "(" + names + "): " + failure;
    applyChanges(*world_, (*s)->task.changes);
    ++stats_.applied;
    baseHash_ = worldHash();
    return "";
  }
  return "";
}

void PlannerAdapter::undo(uint64_t token) {
  if (token >= stack_.size()) return;
  world_->restore(stack_[token].before);
  stack_.resize(token);
  ++stats_.undone;
}

bool PlannerAdapter::checksHold(Applied& rec) {
  for (size_t i = 0; i < rec.calls.size(); ++i) {
    if (int(i) == rec.effect) continue;
    CallRecord& c = rec.calls[i];
    c.query.state = rec.hashBefore;
    const bool wasTrue = c.solution != nullptr;
    auto* s = solutionAt(c.query, c.alternative, nullptr);
    if ((s != nullptr) != wasTrue) return false;
    c.solution = s ? *s : nullptr;
  }
  return true;
}

// Replays the applied actions from k on (the world is in the state after k - 1), choosing
// instances for their geometric effects, and finally evaluates the failing query.
bool PlannerAdapter::resolveFrom(size_t k, uint32_t minAlternative, size_t n, const Query& failing,
                                 std::shared_ptr<const GeometricSolution>& out, uint32_t& budget) {
  if (k == n) {
    if (budget == 0) return false;
    --budget;
    Query f = failing;
    f.state = n ? stack_[n - 1].hashAfter : baseHash_;
    if (auto* s = solutionAt(f, 0, nullptr)) {
      out = *s;
      return true;
    }
    return false;
  }
  Applied& rec = stack_[k];
  if (minAlternative == 0) {
    // A later action: replayed in the new state.
    rec.before = world_->snapshot();
    rec.hashBefore = k ? stack_[k - 1].hashAfter : baseHash_;
    if (!checksHold(rec)) return false;
    if (rec.effect < 0) {
      rec.hashAfter = rec.hashBefore;
      return resolveFrom(k + 1, 0, n, failing, out, budget);
    }
  }
  CallRecord& effect = rec.calls[size_t(rec.effect)];
  effect.query.state = rec.hashBefore;
  for (uint32_t a = minAlternative; a < options_.alternatives && budget > 0; ++a) {
    --budget;
    auto* s = solutionAt(effect.query, a, nullptr);
    if (!s) break;
    applyChanges(*world_, (*s)->task.changes);
    if (a != effect.alternative || *s != effect.solution) ++stats_.rechosen;
    effect.alternative = a;
    effect.solution = *s;
    rec.hashAfter = worldHash();
    if (resolveFrom(k + 1, 0, n, failing, out, budget)) return true;
    world_->restore(rec.before);
  }
  return false;
}

std::shared_ptr<const GeometricSolution> PlannerAdapter::repair(const Query& failing) {
  ++stats_.repairAttempts;
  repairing_ = true;
  const size_t n = stack_.size();
  const std::vector<Applied> saved = stack_;
  const GeometricSnapshot now = world_->snapshot();
  uint32_t budget = options_.backtrackBudget;
  std::shared_ptr<const GeometricSolution> out;
  for (size_t j = n; j-- > 0 && budget > 0;) {
    if (stack_[j].effect < 0) continue;
    world_->restore(stack_[j].before);
    const uint32_t next = stack_[j].calls[size_t(stack_[j].effect)].alternative + 1;
    if (resolveFrom(j, next, n, failing, out, budget)) {
      ++stats_.repairs;
      repairing_ = false;
      return out;
    }
    stack_ = saved;
  }
  stack_ = saved;
  world_->restore(now);
  repairing_ = false;
  return nullptr;
}

void PlannerAdapter::prepare(hatp::SearchOptions& options) {
  options.hooks.push_back(this);
  options.maxAlternatives = options_.strategy == 2 ? options_.alternatives : 1;
  stack_.clear();
  recent_.clear();
  captured_.clear();
  replay_.clear();
  searchState_ = nullptr;
  hasCapture_ = false;
  lastFailure_.clear();
  baseHash_ = worldHash();
  auto user = options.onPlan;
  options.onPlan = [this, user](const hatp::Plan& plan) {
    // The stack holds one record per geometric action of the plan, in order.
    captured_.assign(plan.actions.size(), {});
    replay_.clear();
    size_t k = 0;
    for (size_t i = 0; i < plan.actions.size(); ++i) {
      const uint32_t a = plan.actions[i].action;
      if (a >= actions_.size() || !actions_[a].geometric) continue;
      if (k >= stack_.size() || stack_[k].action != a) {
        captured_.clear();
        break;
      }
      for (const CallRecord& c : stack_[k].calls)
        if (c.solution) {
          captured_[i].push_back(c.solution);
          replay_.emplace_back(c.query, c.solution);
        }
      ++k;
    }
    hasCapture_ = !captured_.empty() || plan.actions.empty();
    if (user) user(plan);
  };
}

void PlannerAdapter::finish(hatp::SearchResult& result) {
  if (!result.plan || !hasCapture_ || captured_.size() != result.plan->actions.size()) return;
  for (size_t i = 0; i < captured_.size(); ++i) {
    auto& action = result.plan->actions[i];
    if (action.action >= actions_.size() || !actions_[action.action].geometric) continue;
    action.attachments.clear();
    for (const auto& s : captured_[i]) action.attachments.push_back(attach(s));
  }
}

void PlannerAdapter::setStoredAnswers(const StoredPlan& plan, const RecheckReport* report) {
  auto answers = std::make_shared<StoredAnswers>();
  for (size_t k = 0; k < plan.steps.size(); ++k) {
    const StoredSolution& s = plan.steps[k];
    StoredAnswer a;
    for (size_t i = 1; i < s.task.basePath.size(); ++i)
      a.length += std::hypot(s.task.basePath[i].x - s.task.basePath[i - 1].x,
                             s.task.basePath[i].y - s.task.basePath[i - 1].y);
    if (report)
      for (const StepVerdict& v : report->broken) a.ok = a.ok && v.step != k;
    (*answers)[s.label] = a;
  }
  std::lock_guard<std::mutex> lock(storedMutex_);
  stored_ = std::move(answers);
}

void PlannerAdapter::clearStoredAnswers() {
  std::lock_guard<std::mutex> lock(storedMutex_);
  stored_.reset();
}

StoredPlan PlannerAdapter::storedPlan(const hatp::Plan& plan) {
  StoredPlan out;
  if (!hasCapture_ || captured_.size() != plan.actions.size()) return out;
  for (size_t i = 0; i < captured_.size(); ++i)
    for (const auto& sol : captured_[i]) {
      StoredSolution s;
      s.action = i;
      s.task = sol->task;
      std::string args;
      for (size_t k = 0; k < sol->args.size(); ++k) {
        const std::string& name = sol->args[k];
        args += (k ? ", " : "") + name;
        if (const int a = world_->agentIndex(name); a >= 0) s.agents.push_back(a);
        if (const int o = world_->objectIndex(name); o >= 0) {
          s.objects.push_back(o);
        } else if (const int sp = world_->supportIndex(name); sp >= 0) {
          s.objects.push_back(world_->supports()[size_t(sp)].furniture);
        }
      }
      s.label = std::string(predicateName(sol->predicate)) + "(" + args + ")";
      out.steps.push_back(std::move(s));
    }
  prepareStoredPlan(*world_, out);
  return out;
}

void PlannerAdapter::prepare(hatp::SearchOptions& options, const hatp::State& initial) {
  if (&initial.model() != model_) bind(initial.model());
  prepare(options);
  searchState_ = &initial;
}

void PlannerAdapter::annotate(const hatp::SearchResult& result, nlohmann::json& out) {
  if (result.plan && out.contains("actions") && out["actions"].is_array() &&
      out["actions"].size() == result.plan->actions.size()) {
    // The solutions as finally chosen (finish()), or the ones the search attached.
    const bool captured = hasCapture_ && captured_.size() == result.plan->actions.size();
    for (size_t i = 0; i < result.plan->actions.size(); ++i) {
      const auto& action = result.plan->actions[i];
      nlohmann::json list = nlohmann::json::array();
      if (captured && action.action < actions_.size() && actions_[action.action].geometric) {
        for (const auto& s : captured_[i]) list.push_back(solutionJson(*s, *world_));
      } else {
        for (const auto& a : action.attachments)
          list.push_back(nlohmann::json::parse(a->toJson(), nullptr, false));
      }
      if (!list.empty()) out["actions"][i]["attachments"] = list;
    }
  }
  out["geometry"] = {{"scene", world_->name()},
                     {"strategy", options_.strategy},
                     {"alternatives", options_.alternatives},
                     {"stats", stats_.toJson()}};
  if (!lastFailure_.empty()) out["geometry"]["last_failure"] = lastFailure_;
}

std::unique_ptr<PlannerAdapter> loadPlannerAdapter(const std::string& sceneFile,
                                                   AdapterOptions options) {
  auto world = std::make_shared<GeometricWorld>(loadSceneFile(sceneFile));
  return std::make_unique<PlannerAdapter>(std::move(world), std::move(options));
}

hatp::SearchResult planWithGeometry(const hatp::Model& model, hatp::State& state,
                                    const hatp::Goal& goal, hatp::SearchOptions options,
                                    PlannerAdapter& adapter) {
  adapter.bind(model);
  adapter.prepare(options);
  hatp::SearchResult result = hatp::search(model, state, goal, options);
  adapter.finish(result);
  return result;
}

}  // namespace hatp::gtp
