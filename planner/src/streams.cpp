// The multi-agent view of a plan: streams, needed orderings (transitive reduction), schedule.
#include "hatp/streams.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <unordered_map>

#include "hatp/eval.hpp"
#include "hatp/json_text.hpp"
#include "hatp/plan_io.hpp"

namespace hatp {

using nlohmann::json;

namespace {

using Access = AccessLog::Access;

struct Cause {
  uint32_t from, to;
  AttrId attr;
  EntityId entity;
  CausalLink::Kind kind;
};

// Dense ids for the (attribute, entity) pairs the plan touches.
class PairIndex {
 public:
  explicit PairIndex(const Model& m) : entities_(m.entities.size()) {
    size_t product = m.attributes.size() * m.entities.size();
    if (product <= (size_t(1) << 22)) dense_.assign(product, kNone);
  }
  // The pair's id, allocating the next one for a new pair.
  uint32_t operator()(const Access& a) {
    size_t key = size_t(a.attr) * entities_ + a.entity;
    uint32_t& slot = dense_.empty() ? sparse_.try_emplace(key, kNone).first->second : dense_[key];
    if (slot == kNone) slot = count_++;
    return slot;
  }
  uint32_t count() const { return count_; }

 private:
  size_t entities_;
  std::vector<uint32_t> dense_;
  std::unordered_map<size_t, uint32_t> sparse_;
  uint32_t count_ = 0;
};

bool accessLess(const Access& a, const Access& b) {
  return a.attr != b.attr ? a.attr < b.attr : a.entity < b.entity;
}

void sortUnique(std::vector<Access>& v) {
  std::sort(v.begin(), v.end(), accessLess);
  v.erase(std::unique(v.begin(), v.end()), v.end());
}

// The candidate orderings as a DAG over plan indices: CSR by source, targets ascending, every
// edge from a lower to a higher index.
struct Dag {
  uint32_t n = 0;
  std::vector<uint32_t> begin, target;
};

// Transitive reduction, over a chain cover: `chain[v]` is a chain of v and `pos[v]` its
// position there; consecutive members of a chain are joined by paths. reach[v][c] = the least
// position in chain c of a node reachable from v (v included), so w is reachable from u iff
// reach[u][chain[w]] <= pos[w]. Successors are taken in ascending order: v -> w is redundant
// iff w is reachable from a successor before it (one after it cannot reach it).
// Memory n x chains; time O(E x chains).
void reduceByChains(const Dag& g, uint32_t chains, const std::vector<uint32_t>& chain,
                    const std::vector<uint32_t>& pos,
                    const std::vector<std::vector<std::pair<uint32_t, uint32_t>>>& memberships,
                    std::vector<char>& kept) {
  constexpr uint32_t kInf = kNone;
  std::vector<uint32_t> reach(size_t(g.n) * chains, kInf);
  for (uint32_t v = g.n; v-- > 0;) {
    uint32_t* mine = &reach[size_t(v) * chains];
    for (uint32_t e = g.begin[v]; e < g.begin[v + 1]; ++e) {
      uint32_t w = g.target[e];
      if (mine[chain[w]] <= pos[w]) kept[e] = 0;
      const uint32_t* theirs = &reach[size_t(w) * chains];
      for (uint32_t c = 0; c < chains; ++c) mine[c] = std::min(mine[c], theirs[c]);
    }
    for (auto [c, p] : memberships[v]) mine[c] = p;  // successors are further down the chain
  }
}

// Transitive reduction with bitsets, by column blocks so that memory stays n x kBlock bits:
// for the targets in [c0, c1), strict[v] = the block's nodes reachable from v by a path of at
// least one edge; v -> w is redundant iff w is in the union U of strict[u] over v's successors
// (w is not in strict[w], and a successor after w cannot reach it). Time O(E x n / 64).
void reduceByBitsets(const Dag& g, std::vector<char>& kept) {
  constexpr uint32_t kBlock = 4096;
  const uint32_t n = g.n;
  const uint32_t maxWords = (std::min(n, kBlock) + 63) / 64;
  std::vector<uint64_t> strict(size_t(n) * maxWords), u(maxWords);
  std::vector<char> nonEmpty(n);
  for (uint32_t c0 = 0; c0 < n; c0 += kBlock) {
    const uint32_t c1 = std::min(n, c0 + kBlock);
    const uint32_t words = (c1 - c0 + 63) / 64;
    std::fill(nonEmpty.begin(), nonEmpty.begin() + c1, 0);
    for (uint32_t v = c1; v-- > 0;) {
      // Bits at or below v are never set in the rows of v's successors.
      const uint32_t lo = v < c0 ? 0 : (v + 1 - c0) / 64;
      std::fill(u.begin(), u.begin() + words, 0);
      bool any = false;
      for (uint32_t e = g.begin[v]; e < g.begin[v + 1]; ++e) {
        uint32_t w = g.target[e];
        if (w >= c1) break;  // its row is empty in this block, and so are the next ones
        if (!nonEmpty[w]) continue;
        const uint64_t* row = &strict[size_t(w) * words];
        for (uint32_t k = lo; k < words; ++k) u[k] |= row[k];
        any = true;
      }
      uint64_t* mine = &strict[size_t(v) * words];
      std::copy(u.begin(), u.begin() + words, mine);
      for (uint32_t e = g.begin[v]; e < g.begin[v + 1]; ++e) {
        uint32_t w = g.target[e];
        if (w < c0) continue;
        if (w >= c1) break;
        uint32_t bit = w - c0;
        if (any && (u[bit / 64] >> (bit % 64) & 1)) kept[e] = 0;
        mine[bit / 64] |= uint64_t(1) << (bit % 64);
        any = true;
      }
      nonEmpty[v] = any;
    }
  }
}

}  // namespace

std::vector<std::pair<uint32_t, uint32_t>> transitiveReduction(
    uint32_t n, std::vector<std::pair<uint32_t, uint32_t>> edges) {
  std::erase_if(edges, [n](const auto& e) { return e.first >= e.second || e.second >= n; });
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  Dag dag;
  dag.n = n;
  dag.begin.assign(n + 1, 0);
  for (const auto& [from, to] : edges) {
    ++dag.begin[from + 1];
    dag.target.push_back(to);
  }
  for (uint32_t v = 0; v < n; ++v) dag.begin[v + 1] += dag.begin[v];
  std::vector<char> kept(edges.size(), 1);
  reduceByBitsets(dag, kept);
  std::vector<std::pair<uint32_t, uint32_t>> out;
  for (size_t e = 0; e < edges.size(); ++e)
    if (kept[e]) out.push_back(edges[e]);
  return out;
}

std::vector<EntityId> stepAgents(const Model& model, const PlanAction& action) {
  std::vector<EntityId> agents;
  for (uint32_t p : model.actions[action.action].agentParams) {
    if (p >= action.args.size()) continue;
    Value v = action.args[p];
    if (v == kNull) continue;
    auto e = static_cast<EntityId>(v);
    if (std::find(agents.begin(), agents.end(), e) == agents.end()) agents.push_back(e);
  }
  return agents;
}

TeamPlan analysePlan(const Model& model, const State& initial, const Plan& plan,
                     const std::vector<CausalLink>& required) {
  const auto n = static_cast<uint32_t>(plan.actions.size());
  TeamPlan team;

  // Agents of every action (flat) and the streams.
  std::vector<uint32_t> agentBegin(n + 1, 0);
  std::vector<EntityId> agentList;
  std::vector<uint32_t> streamOf(model.entities.size(), kNone);
  {
    std::vector<char> acts(model.entities.size(), 0);
    for (uint32_t i = 0; i < n; ++i) {
      for (EntityId a : stepAgents(model, plan.actions[i])) {
        agentList.push_back(a);
        acts[a] = 1;
      }
      agentBegin[i + 1] = static_cast<uint32_t>(agentList.size());
    }
    for (EntityId e = 0; e < model.entities.size(); ++e)
      if (acts[e]) {
        streamOf[e] = static_cast<uint32_t>(team.streams.size());
        team.streams.push_back({e, {}});
      }
  }

  // Replay, collecting the candidate orderings as we go.
  std::vector<Cause> causes;
  std::vector<std::pair<uint32_t, uint32_t>> edges;
  {
    State state = initial;
    Evaluator ev(model, state);
    AccessLog log;
    ev.log = &log;
    PairIndex pairs(model);
    std::vector<uint32_t> lastWriter;
    std::vector<std::vector<uint32_t>> readers;  // since the last write
    std::vector<uint32_t> lastOfStream(team.streams.size(), kNone);
    std::vector<Value> frame;
    std::vector<Access> reads, writes;
    auto dynamicOnly = [&model](std::vector<Access>& v) {
      std::erase_if(v, [&model](const Access& a) {
        return model.attributes[a.attr].isStatic || model.attributes[a.attr].derived;
      });
      sortUnique(v);
    };
    for (uint32_t i = 0; i < n; ++i) {
      const PlanAction& pa = plan.actions[i];
      const ActionSchema& schema = model.actions[pa.action];
      frame.assign(std::max<size_t>(schema.frameSize, pa.args.size()), kNull);
      std::copy(pa.args.begin(), pa.args.end(), frame.begin());
      log.clear();
      ev.alternative = pa.alternative;
      if (!ev.test(schema.precondition, frame.data()))
        throw std::runtime_error("plan action " + std::to_string(i) + " (" + actionText(model, pa) +
                                 "): its precondition does not hold");
      ev.number(schema.cost, frame.data(), 1.0);  // for their reads only
      ev.number(schema.duration, frame.data(), 1.0);
      ev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
      reads.swap(log.reads);
      writes.swap(log.writes);
      dynamicOnly(reads);
      dynamicOnly(writes);

      for (const Access& r : reads) {
        uint32_t p = pairs(r);
        if (p >= lastWriter.size()) {
          lastWriter.resize(p + 1, kNone);
          readers.resize(p + 1);
        }
        if (lastWriter[p] != kNone)
          causes.push_back({lastWriter[p], i, r.attr, r.entity, CausalLink::ProducerConsumer});
      }
      for (const Access& w : writes) {
        uint32_t p = pairs(w);
        if (p >= lastWriter.size()) {
          lastWriter.resize(p + 1, kNone);
          readers.resize(p + 1);
        }
        if (lastWriter[p] != kNone &&
            !std::binary_search(reads.begin(), reads.end(), w, accessLess))
          causes.push_back({lastWriter[p], i, w.attr, w.entity, CausalLink::Interference});
        for (uint32_t r : readers[p])
          causes.push_back({r, i, w.attr, w.entity, CausalLink::Interference});
      }
      for (const Access& w : writes) {
        uint32_t p = pairs(w);
        lastWriter[p] = i;
        readers[p].clear();
      }
      for (const Access& r : reads)
        if (!std::binary_search(writes.begin(), writes.end(), r, accessLess))
          readers[pairs(r)].push_back(i);

      for (uint32_t k = agentBegin[i]; k < agentBegin[i + 1]; ++k) {
        uint32_t s = streamOf[agentList[k]];
        team.streams[s].actions.push_back(i);
        if (lastOfStream[s] != kNone) edges.push_back({lastOfStream[s], i});
        lastOfStream[s] = i;
      }
    }
  }

  for (const CausalLink& r : required)
    if (r.from < r.to && r.to < n) causes.push_back({r.from, r.to, r.attr, r.entity, r.kind});

  // The candidate DAG (CSR) and its reduction.
  for (const Cause& c : causes) edges.push_back({c.from, c.to});
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  Dag dag;
  dag.n = n;
  dag.begin.assign(n + 1, 0);
  dag.target.resize(edges.size());
  for (size_t e = 0; e < edges.size(); ++e) {
    ++dag.begin[edges[e].first + 1];
    dag.target[e] = edges[e].second;
  }
  for (uint32_t v = 0; v < n; ++v) dag.begin[v + 1] += dag.begin[v];
  std::vector<char> kept(edges.size(), 1);
  {
    // Chains: the streams, and each action without an agent alone.
    std::vector<uint32_t> chain(n, kNone), pos(n, 0);
    std::vector<std::vector<std::pair<uint32_t, uint32_t>>> memberships(n);
    auto chains = static_cast<uint32_t>(team.streams.size());
    for (uint32_t s = 0; s < team.streams.size(); ++s) {
      const auto& acts = team.streams[s].actions;
      for (uint32_t k = 0; k < acts.size(); ++k) {
        memberships[acts[k]].push_back({s, k});
        if (chain[acts[k]] == kNone) chain[acts[k]] = s, pos[acts[k]] = k;
      }
    }
    for (uint32_t v = 0; v < n; ++v)
      if (chain[v] == kNone) {
        chain[v] = chains++;
        memberships[v].push_back({chain[v], 0});
      }
    // Per edge, `chains` operations against about n / 128 words for bitsets; the chain table
    // (n x chains x 4 bytes) is kept under 256 MB.
    if (chains <= 64 || (size_t(chains) * 16 <= n && size_t(n) * chains <= (size_t(1) << 26)))
      reduceByChains(dag, chains, chain, pos, memberships, kept);
    else
      reduceByBitsets(dag, kept);
  }
  for (size_t e = 0; e < edges.size(); ++e)
    if (kept[e]) team.order.push_back(edges[e]);

  // Links: the causes of kept edges, one per (attribute, entity); ProducerConsumer first.
  auto causeLess = [](const Cause& a, const Cause& b) {
    if (a.from != b.from) return a.from < b.from;
    if (a.to != b.to) return a.to < b.to;
    if (a.attr != b.attr) return a.attr < b.attr;
    if (a.entity != b.entity) return a.entity < b.entity;
    return a.kind < b.kind;
  };
  std::sort(causes.begin(), causes.end(), causeLess);
  auto hasAgent = [&](uint32_t action, EntityId agent) {
    auto first = agentList.begin() + agentBegin[action];
    auto last = agentList.begin() + agentBegin[action + 1];
    return std::find(first, last, agent) != last;
  };
  for (size_t k = 0; k < causes.size(); ++k) {
    const Cause& c = causes[k];
    if (k > 0 && causes[k - 1].from == c.from && causes[k - 1].to == c.to &&
        causes[k - 1].attr == c.attr && causes[k - 1].entity == c.entity)
      continue;
    if (!std::binary_search(team.order.begin(), team.order.end(), std::pair{c.from, c.to}))
      continue;
    CausalLink link{c.from, c.to, c.attr, c.entity, c.kind, true, false};
    for (uint32_t q = agentBegin[c.from]; q < agentBegin[c.from + 1]; ++q)
      if (hasAgent(c.to, agentList[q])) link.crossStream = false;
    for (uint32_t q = agentBegin[c.to]; q < agentBegin[c.to + 1]; ++q)
      if (!hasAgent(c.from, agentList[q])) link.synchronises = true;
    team.links.push_back(link);
  }

  // Earliest-start schedule over the reduced order (it has the same longest paths as the full
  // order when durations are non-negative).
  team.schedule.resize(n);
  std::vector<uint32_t> binder(n, kNone);  // the predecessor that ends last
  {
    size_t e = 0;
    for (uint32_t v = 0; v < n; ++v) {
      ScheduledAction& s = team.schedule[v];
      s.end = s.start + std::max(0.0, plan.actions[v].duration);
      team.makespan = std::max(team.makespan, s.end);
      for (; e < team.order.size() && team.order[e].first == v; ++e) {
        uint32_t w = team.order[e].second;
        if (binder[w] == kNone || s.end > team.schedule[w].start) {
          team.schedule[w].start = std::max(team.schedule[w].start, s.end);
          binder[w] = v;
        }
      }
    }
  }

  // Metrics per agent.
  for (const AgentStream& st : team.streams) {
    AgentMetrics m;
    m.agent = st.agent;
    m.start = team.schedule[st.actions.front()].start;
    m.end = team.schedule[st.actions.back()].end;
    for (size_t k = 0; k < st.actions.size(); ++k) {
      uint32_t a = st.actions[k];
      m.busy += team.schedule[a].end - team.schedule[a].start;
      m.effort += plan.actions[a].cost;
      if (k == 0) continue;
      double gap = team.schedule[a].start - team.schedule[st.actions[k - 1]].end;
      if (gap > 0 && binder[a] != kNone && !hasAgent(binder[a], st.agent)) m.waitingOnOthers += gap;
    }
    m.idleInSpan = std::max(0.0, (m.end - m.start) - m.busy);
    team.metrics.push_back(m);
  }
  return team;
}

std::string linkAttributeText(const Model& model, const CausalLink& link) {
  return model.entities[link.entity].name + "." + model.attributes[link.attr].name;
}

namespace {

// Indices of `items` by their agent's name: object members in the order nlohmann writes them.
template <class T>
std::vector<size_t> byAgentName(const Model& model, const std::vector<T>& items) {
  std::vector<size_t> order(items.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return model.entities[items[a].agent].name < model.entities[items[b].agent].name;
  });
  return order;
}

}  // namespace

void writeTeamPlanMembers(JsonText& w, const Model& model, const Plan& plan, const TeamPlan& team) {
  w.key("links").beginArray();
  for (const CausalLink& l : team.links) {
    w.beginObject();
    w.key("attribute").string(linkAttributeText(model, l));
    w.key("cross_stream").boolean(l.crossStream);
    w.key("from").integer(l.from);
    w.key("kind").string(l.kind == CausalLink::ProducerConsumer ? "producer-consumer"
                         : l.kind == CausalLink::Interference   ? "interference"
                                                                : "observation");
    w.key("synchronises").boolean(l.synchronises);
    w.key("to").integer(l.to);
    w.endObject();
  }
  w.endArray();
  w.key("makespan").number(team.makespan);
  w.key("metrics").beginObject();
  for (size_t i : byAgentName(model, team.metrics)) {
    const AgentMetrics& m = team.metrics[i];
    w.key(model.entities[m.agent].name).beginObject();
    w.key("busy").number(m.busy);
    w.key("effort").number(m.effort);
    w.key("end").number(m.end);
    w.key("idle").number(m.idleInSpan);
    w.key("start").number(m.start);
    w.key("waiting_on_others").number(m.waitingOnOthers);
    w.endObject();
  }
  w.endObject();
  w.key("order").beginArray();
  for (const auto& [from, to] : team.order) w.beginArray().integer(from).integer(to).endArray();
  w.endArray();
  w.key("schedule").beginArray();
  for (size_t i = 0; i < team.schedule.size(); ++i) {
    w.beginObject();
    w.key("action").string(actionText(model, plan.actions[i]));
    w.key("end").number(team.schedule[i].end);
    w.key("id").integer(i);
    w.key("start").number(team.schedule[i].start);
    w.endObject();
  }
  w.endArray();
  w.key("streams").beginObject();
  for (size_t i : byAgentName(model, team.streams)) {
    w.key(model.entities[team.streams[i].agent].name).beginArray();
    for (uint32_t a : team.streams[i].actions) w.integer(a);
    w.endArray();
  }
  w.endObject();
}

json teamPlanToJson(const Model& model, const Plan& plan, const TeamPlan& team) {
  return json::parse(
      jsonObjectText([&](JsonText& w) { writeTeamPlanMembers(w, model, plan, team); }));
}

}  // namespace hatp
