// The team view of a plan: streams, needed orderings, schedule, metrics, pictures.
#include "hatp/streams.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <iostream>
#include <map>
#include <optional>
#include <random>
#include <set>

#include "hatp/eval.hpp"
#include "hatp/plan_render.hpp"
#include "test_util.hpp"

namespace hatp::test {
namespace {

using Edge = std::pair<uint32_t, uint32_t>;

Plan dwrPlan(const Model& m) {
  SearchResult r = plan(m, "Transport(C1,P21); Transport(C2,P22)");
  EXPECT_TRUE(r.plan) << r.error;
  return r.plan ? *r.plan : Plan{};
}

std::shared_ptr<const Model> cleanTable() {
  return compile(readSource("examples/cleantable/cleantable.hatp"),
                 readSource("examples/cleantable/problem.hatp"));
}

// Index of the first action whose text is `text`, or -1.
int find(const Model& m, const Plan& p, const std::string& text) {
  for (size_t i = 0; i < p.actions.size(); ++i)
    if (actionText(m, p.actions[i]) == text) return static_cast<int>(i);
  return -1;
}

std::vector<std::string> streamTexts(const Model& m, const Plan& p, const TeamPlan& t,
                                     const std::string& agent) {
  for (const AgentStream& s : t.streams)
    if (m.entities[s.agent].name == agent) {
      std::vector<std::string> out;
      for (uint32_t a : s.actions) out.push_back(actionText(m, p.actions[a]));
      return out;
    }
  return {};
}

std::vector<const CausalLink*> linksBetween(const TeamPlan& t, int from, int to) {
  std::vector<const CausalLink*> out;
  for (const CausalLink& l : t.links)
    if (static_cast<int>(l.from) == from && static_cast<int>(l.to) == to) out.push_back(&l);
  return out;
}

std::set<std::string> attrsBetween(const Model& m, const TeamPlan& t, int from, int to) {
  std::set<std::string> out;
  for (const CausalLink* l : linksBetween(t, from, to)) out.insert(linkAttributeText(m, *l));
  return out;
}

// The generators of the partial order: link orderings plus consecutive stream actions.
std::vector<Edge> generators(const TeamPlan& t) {
  std::set<Edge> s;
  for (const CausalLink& l : t.links) s.insert({l.from, l.to});
  for (const AgentStream& st : t.streams)
    for (size_t k = 1; k < st.actions.size(); ++k) s.insert({st.actions[k - 1], st.actions[k]});
  return {s.begin(), s.end()};
}

// Transitive closure as a reachability matrix (small plans only).
std::vector<std::vector<char>> closure(size_t n, const std::vector<Edge>& edges) {
  std::vector<std::vector<char>> r(n, std::vector<char>(n, 0));
  for (auto [a, b] : edges) r[a][b] = 1;
  for (size_t k = 0; k < n; ++k)
    for (size_t i = 0; i < n; ++i)
      if (r[i][k])
        for (size_t j = 0; j < n; ++j)
          if (r[k][j]) r[i][j] = 1;
  return r;
}

// A random topological order of `edges` over n nodes (Kahn's algorithm, random ready node).
std::vector<uint32_t> randomOrder(size_t n, const std::vector<Edge>& edges, std::mt19937& rng) {
  std::vector<std::vector<uint32_t>> succ(n);
  std::vector<int> indeg(n, 0);
  for (auto [a, b] : edges) {
    succ[a].push_back(b);
    ++indeg[b];
  }
  std::vector<uint32_t> ready, out;
  for (uint32_t v = 0; v < n; ++v)
    if (!indeg[v]) ready.push_back(v);
  while (!ready.empty()) {
    size_t k = std::uniform_int_distribution<size_t>(0, ready.size() - 1)(rng);
    uint32_t v = ready[k];
    ready.erase(ready.begin() + static_cast<long>(k));
    out.push_back(v);
    for (uint32_t w : succ[v])
      if (--indeg[w] == 0) ready.push_back(w);
  }
  return out;  // shorter than n if the edges have a cycle
}

// Replays the plan's actions in `order`: the final state, or nullopt if a precondition fails
// (or the domain raises a run-time error).
std::optional<State> replay(const Model& m, const Plan& p, const std::vector<uint32_t>& order) {
  State s(m);
  Evaluator ev(m, s);
  std::vector<Value> frame;
  try {
    for (uint32_t i : order) {
      const PlanAction& a = p.actions[i];
      const ActionSchema& schema = m.actions[a.action];
      frame.assign(std::max<size_t>(schema.frameSize, a.args.size()), kNull);
      std::copy(a.args.begin(), a.args.end(), frame.begin());
      if (!ev.test(schema.precondition, frame.data())) return std::nullopt;
      ev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
    }
  } catch (const EvalError&) {
    return std::nullopt;
  }
  return s;
}

std::vector<uint32_t> identity(size_t n) {
  std::vector<uint32_t> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = static_cast<uint32_t>(i);
  return v;
}

// The dynamic (attribute, entity) pairs each action reads and writes, and its agents.
struct Accesses {
  std::vector<std::set<std::pair<AttrId, EntityId>>> reads, writes;
  std::vector<std::set<EntityId>> agents;
};

Accesses accesses(const Model& m, const Plan& p) {
  Accesses out;
  State s(m);
  Evaluator ev(m, s);
  AccessLog log;
  ev.log = &log;
  std::vector<Value> frame;
  for (const PlanAction& a : p.actions) {
    const ActionSchema& schema = m.actions[a.action];
    frame.assign(std::max<size_t>(schema.frameSize, a.args.size()), kNull);
    std::copy(a.args.begin(), a.args.end(), frame.begin());
    log.clear();
    ev.test(schema.precondition, frame.data());
    ev.number(schema.cost, frame.data(), 1);
    ev.number(schema.duration, frame.data(), 1);
    ev.applyEffects(schema.effectsBegin, schema.effectsEnd, frame.data());
    auto keep = [&m](const std::vector<AccessLog::Access>& v) {
      std::set<std::pair<AttrId, EntityId>> r;
      for (const auto& x : v)
        if (!m.attributes[x.attr].isStatic) r.insert({x.attr, x.entity});
      return r;
    };
    out.reads.push_back(keep(log.reads));
    out.writes.push_back(keep(log.writes));
    auto ag = stepAgents(m, a);
    out.agents.emplace_back(ag.begin(), ag.end());
  }
  return out;
}

bool meets(const std::set<std::pair<AttrId, EntityId>>& a,
           const std::set<std::pair<AttrId, EntityId>>& b) {
  for (const auto& x : a)
    if (b.count(x)) return true;
  return false;
}

// Every pair i < j that must stay ordered, by the definition (quadratic): conflicting
// accesses (write/read, write/write, read/write), and, unless `dataOnly`, a shared agent.
std::vector<Edge> naiveOrderings(const Accesses& acc, bool dataOnly) {
  std::vector<Edge> out;
  size_t n = acc.reads.size();
  for (uint32_t i = 0; i < n; ++i)
    for (uint32_t j = i + 1; j < n; ++j) {
      bool data = meets(acc.writes[i], acc.reads[j]) || meets(acc.writes[i], acc.writes[j]) ||
                  meets(acc.reads[i], acc.writes[j]);
      bool agent = false;
      for (EntityId a : acc.agents[i]) agent = agent || acc.agents[j].count(a);
      if (data || (!dataOnly && agent)) out.push_back({i, j});
    }
  return out;
}

// The transitive reduction, by brute force.
std::vector<Edge> bruteReduction(size_t n, const std::vector<Edge>& edges) {
  auto r = closure(n, edges);
  std::vector<Edge> out;
  for (uint32_t i = 0; i < n; ++i)
    for (uint32_t j = 0; j < n; ++j) {
      if (!r[i][j]) continue;
      bool implied = false;
      for (size_t k = 0; k < n && !implied; ++k) implied = r[i][k] && r[k][j];
      if (!implied) out.push_back({i, j});
    }
  return out;
}

// Checks the properties every analysis must have; `samples` random linearisations.
void checkTeamPlan(const Model& m, const Plan& p, const TeamPlan& t, int samples,
                   std::mt19937& rng) {
  const size_t n = p.actions.size();
  std::optional<State> original = replay(m, p, identity(n));
  ASSERT_TRUE(original) << "the plan itself must replay";

  // The reduction is exactly the brute-force reduction of the definition's orderings, and the
  // links with the consecutive stream actions generate it.
  Accesses acc = accesses(m, p);
  std::vector<Edge> expected = bruteReduction(n, naiveOrderings(acc, false));
  EXPECT_EQ(t.order, expected);
  std::vector<Edge> gens = generators(t);
  EXPECT_EQ(closure(n, gens), closure(n, t.order));
  for (const Edge& e : t.order) {
    bool link = !linksBetween(t, static_cast<int>(e.first), static_cast<int>(e.second)).empty();
    bool stream = false;
    for (EntityId a : acc.agents[e.first]) stream = stream || acc.agents[e.second].count(a);
    EXPECT_TRUE(link || stream) << e.first << "->" << e.second;
  }
  for (const CausalLink& l : t.links) {
    EXPECT_TRUE(std::binary_search(t.order.begin(), t.order.end(), Edge{l.from, l.to}));
    std::pair<AttrId, EntityId> x{l.attr, l.entity};
    EXPECT_TRUE(acc.writes[l.from].count(x) || acc.reads[l.from].count(x));
    EXPECT_TRUE(acc.writes[l.to].count(x) || acc.reads[l.to].count(x));
    EXPECT_EQ(l.kind == CausalLink::ProducerConsumer,
              acc.writes[l.from].count(x) && acc.reads[l.to].count(x));
    bool share = false, fresh = false;
    for (EntityId a : acc.agents[l.to]) (acc.agents[l.from].count(a) ? share : fresh) = true;
    EXPECT_EQ(l.crossStream, !share);
    EXPECT_EQ(l.synchronises, fresh);
  }

  // Every sampled linearisation is a valid plan reaching the same final state.
  for (int k = 0; k < samples; ++k) {
    std::vector<uint32_t> order = randomOrder(n, gens, rng);
    ASSERT_EQ(order.size(), n);
    std::optional<State> s = replay(m, p, order);
    ASSERT_TRUE(s) << "linearisation " << k << " is not valid";
    EXPECT_TRUE(*s == *original) << "linearisation " << k << " changes the final state";
  }

  // Schedule: predecessors end before their successors start, agents do one thing at a time.
  for (auto [a, b] : t.order) EXPECT_LE(t.schedule[a].end, t.schedule[b].start + 1e-9);
  for (size_t i = 0; i < n; ++i) {
    EXPECT_NEAR(t.schedule[i].end - t.schedule[i].start, std::max(0.0, p.actions[i].duration),
                1e-9);
    EXPECT_LE(t.schedule[i].end, t.makespan + 1e-9);
    // Earliest start: at 0 or when some predecessor ends.
    bool tight = t.schedule[i].start == 0;
    for (auto [a, b] : t.order)
      if (b == i && t.schedule[a].end == t.schedule[i].start) tight = true;
    EXPECT_TRUE(tight) << "action " << i << " could start earlier";
  }
  ASSERT_EQ(t.metrics.size(), t.streams.size());
  for (size_t s = 0; s < t.streams.size(); ++s) {
    const AgentMetrics& mt = t.metrics[s];
    double busy = 0, effort = 0;
    for (uint32_t a : t.streams[s].actions) {
      busy += std::max(0.0, p.actions[a].duration);
      effort += p.actions[a].cost;
    }
    EXPECT_DOUBLE_EQ(mt.busy, busy);
    EXPECT_DOUBLE_EQ(mt.effort, effort);
    EXPECT_NEAR(mt.idleInSpan, mt.end - mt.start - busy, 1e-9);
    EXPECT_NEAR(mt.waitingOnOthers, mt.idleInSpan, 1e-9);
  }
}

// For the ordering from -> to (a link), a linearisation of `edges` without it that puts `to`
// before `from` and that is invalid or reaches another final state, if one is found among a
// greedy order and `tries` random ones.
bool hasWitness(const Model& m, const Plan& p, std::vector<Edge> edges, Edge link, int tries,
                std::mt19937& rng) {
  const size_t n = p.actions.size();
  std::optional<State> original = replay(m, p, identity(n));
  std::erase(edges, link);
  edges.push_back({link.second, link.first});
  for (int k = 0; k <= tries; ++k) {
    std::vector<uint32_t> order;
    if (k == 0) {
      // Greedy: to and its ancestors first, in plan order, then the rest.
      auto r = closure(n, edges);
      for (uint32_t v = 0; v < n; ++v)
        if (v == link.second || r[v][link.second]) order.push_back(v);
      for (uint32_t v = 0; v < n; ++v)
        if (v != link.second && !r[v][link.second]) order.push_back(v);
    } else {
      order = randomOrder(n, edges, rng);
    }
    if (order.size() != n) return false;  // the link is implied by the others
    std::optional<State> s = replay(m, p, order);
    if (!s || !(*s == *original)) return true;
  }
  return false;
}

// ---------------------------------------------------------------- DWR

TEST(Streams, DwrStreams) {
  auto m = dwr();
  Plan p = dwrPlan(*m);
  ASSERT_EQ(p.actions.size(), 11u);
  State init(*m);
  TeamPlan t = analysePlan(*m, init, p);
  ASSERT_EQ(t.streams.size(), 3u);
  EXPECT_EQ(m->entities[t.streams[0].agent].name, "R1");
  EXPECT_EQ(m->entities[t.streams[1].agent].name, "K1");
  EXPECT_EQ(m->entities[t.streams[2].agent].name, "K2");
  EXPECT_EQ(
      streamTexts(*m, p, t, "R1"),
      (std::vector<std::string>{"Load(K1, R1, C1)", "Move(R1, L1, L2, L2)", "Unload(K2, R1, C1)",
                                "Move(R1, L2, L1, L1)", "Load(K1, R1, C2)", "Move(R1, L1, L2, L2)",
                                "Unload(K2, R1, C2)"}));
  EXPECT_EQ(streamTexts(*m, p, t, "K1"),
            (std::vector<std::string>{"Take(K1, C1, P11)", "Load(K1, R1, C1)", "Take(K1, C2, P12)",
                                      "Load(K1, R1, C2)"}));
  EXPECT_EQ(streamTexts(*m, p, t, "K2"),
            (std::vector<std::string>{"Unload(K2, R1, C1)", "Put(K2, C1, P21)",
                                      "Unload(K2, R1, C2)", "Put(K2, C2, P22)"}));
  // The reduced order of the DWR plan, by hand: the three streams, and nothing else is needed
  // (all synchronisation goes through the joint Load and Unload actions).
  EXPECT_EQ(t.order, (std::vector<Edge>{{0, 1},
                                        {1, 2},
                                        {1, 6},
                                        {2, 3},
                                        {3, 4},
                                        {3, 5},
                                        {4, 9},
                                        {5, 7},
                                        {6, 7},
                                        {7, 8},
                                        {8, 9},
                                        {9, 10}}));

  const int take1 = 0, load1 = 1, move1 = 2, unload1 = 3, put1 = 4, moveBack = 5, take2 = 6,
            load2 = 7, move2 = 8, unload2 = 9;
  ASSERT_EQ(find(*m, p, "Put(K2, C1, P21)"), put1);
  // Take(K1,C1,P11) -> Load(K1,R1,C1): K1's own stream, K1 must hold C1.
  auto l = linksBetween(t, take1, load1);
  ASSERT_EQ(l.size(), 1u);
  EXPECT_EQ(linkAttributeText(*m, *l[0]), "K1.holding");
  EXPECT_EQ(l[0]->kind, CausalLink::ProducerConsumer);
  EXPECT_FALSE(l[0]->crossStream);
  EXPECT_TRUE(l[0]->synchronises);  // R1 waits for it: Load is joint with R1
  // Put(K2,C1,P21) comes right after Unload(K2,R1,C1) in K2's stream.
  EXPECT_EQ(attrsBetween(*m, t, unload1, put1), (std::set<std::string>{"K2.holding"}));
  // Move(R1,L1,L2) -> Unload(K2,R1,C1): the robot must have arrived; this link enters K2's
  // stream (K2 waits for R1).
  EXPECT_EQ(attrsBetween(*m, t, move1, unload1), (std::set<std::string>{"R1.at"}));
  for (const CausalLink* x : linksBetween(t, move1, unload1)) {
    EXPECT_FALSE(x->crossStream);
    EXPECT_TRUE(x->synchronises);
  }
  // The second Load needs K1 holding C2 (K1's stream) and the robot back at L1 (enters K1).
  EXPECT_EQ(attrsBetween(*m, t, take2, load2), (std::set<std::string>{"K1.holding"}));
  EXPECT_EQ(attrsBetween(*m, t, moveBack, load2), (std::set<std::string>{"R1.at"}));
  EXPECT_TRUE(linksBetween(t, moveBack, load2)[0]->synchronises);
  // K1 can take C2 as soon as it has loaded C1 (in parallel with the robot's trip).
  EXPECT_EQ(attrsBetween(*m, t, load1, take2), (std::set<std::string>{"K1.holding"}));
  // The second Unload waits for the robot and for K2 to be free (stream order only: Put
  // leaves K2's hook empty, which Unload needs: K2.holding).
  EXPECT_EQ(attrsBetween(*m, t, move2, unload2), (std::set<std::string>{"R1.at"}));
  EXPECT_EQ(attrsBetween(*m, t, put1, unload2), (std::set<std::string>{"K2.holding"}));
  // Load -> Move: the robot may not leave before it is loaded (Move overwrites R1.at, which
  // Load read).
  auto lm = linksBetween(t, load1, move1);
  ASSERT_EQ(lm.size(), 1u);
  EXPECT_EQ(linkAttributeText(*m, *lm[0]), "R1.at");
  EXPECT_EQ(lm[0]->kind, CausalLink::Interference);
  // No two DWR actions of disjoint agents need an ordering of their own.
  for (const CausalLink& x : t.links) EXPECT_FALSE(x.crossStream);
}

TEST(Streams, DwrSchedule) {
  auto m = dwr();
  Plan p = dwrPlan(*m);
  State init(*m);
  TeamPlan t = analysePlan(*m, init, p);
  // By hand, durations Take 1, Load 2, Move 3, Unload 2, Put 1:
  //   0 Take K1 C1 [0,1]   1 Load [1,3]   2 Move [3,6]   3 Unload [6,8]   4 Put [8,9]
  //   5 Move back [8,11]   6 Take K1 C2 [3,4] (right after the first Load)
  //   7 Load [11,13]   8 Move [13,16]   9 Unload [16,18]   10 Put [18,19]
  std::vector<std::pair<double, double>> expected = {{0, 1},   {1, 3},   {3, 6},  {6, 8},
                                                     {8, 9},   {8, 11},  {3, 4},  {11, 13},
                                                     {13, 16}, {16, 18}, {18, 19}};
  ASSERT_EQ(t.schedule.size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(t.schedule[i].start, expected[i].first) << i;
    EXPECT_EQ(t.schedule[i].end, expected[i].second) << i;
  }
  EXPECT_EQ(t.makespan, 19);  // 21 in sequence
  // R1 [1,18] busy 17; K1 [0,13] busy 6, waits 7 (4 to 11) for the robot; K2 [6,19] busy 6,
  // waits 7 (9 to 16) for the robot.
  ASSERT_EQ(t.metrics.size(), 3u);
  const AgentMetrics &r1 = t.metrics[0], &k1 = t.metrics[1], &k2 = t.metrics[2];
  EXPECT_EQ(r1.busy, 17);
  EXPECT_EQ(r1.start, 1);
  EXPECT_EQ(r1.end, 18);
  EXPECT_EQ(r1.idleInSpan, 0);
  EXPECT_EQ(r1.waitingOnOthers, 0);
  EXPECT_EQ(r1.effort, 17);
  EXPECT_EQ(k1.busy, 6);
  EXPECT_EQ(k1.start, 0);
  EXPECT_EQ(k1.end, 13);
  EXPECT_EQ(k1.idleInSpan, 7);
  EXPECT_EQ(k1.waitingOnOthers, 7);
  EXPECT_EQ(k1.effort, 6);
  EXPECT_EQ(k2.busy, 6);
  EXPECT_EQ(k2.start, 6);
  EXPECT_EQ(k2.end, 19);
  EXPECT_EQ(k2.idleInSpan, 7);
  EXPECT_EQ(k2.waitingOnOthers, 7);
  EXPECT_EQ(k2.effort, 6);
}

TEST(Streams, DwrJson) {
  auto m = dwr();
  Plan p = dwrPlan(*m);
  State init(*m);
  TeamPlan t = analysePlan(*m, init, p);
  nlohmann::json j = teamPlanToJson(*m, p, t);
  EXPECT_EQ(j["streams"]["K1"], (std::vector<int>{0, 1, 6, 7}));
  EXPECT_EQ(j["streams"]["K2"], (std::vector<int>{3, 4, 9, 10}));
  EXPECT_EQ(j["streams"]["R1"], (std::vector<int>{1, 2, 3, 5, 7, 8, 9}));
  EXPECT_EQ(j["makespan"], 19);
  EXPECT_EQ(j["schedule"][6]["start"], 3);
  EXPECT_EQ(j["schedule"][6]["action"], "Take(K1, C2, P12)");
  EXPECT_EQ(j["metrics"]["K2"]["waiting_on_others"], 7);
  EXPECT_EQ(j["metrics"]["R1"]["effort"], 17);
  bool found = false;
  for (const auto& l : j["links"])
    if (l["from"] == 2 && l["to"] == 3) {
      EXPECT_EQ(l["attribute"], "R1.at");
      EXPECT_EQ(l["kind"], "producer-consumer");
      EXPECT_EQ(l["synchronises"], true);
      EXPECT_EQ(l["cross_stream"], false);
      found = true;
    }
  EXPECT_TRUE(found);
  EXPECT_EQ(j["order"].size(), t.order.size());
}

TEST(Streams, DwrProperties) {
  auto m = dwr();
  Plan p = dwrPlan(*m);
  State init(*m);
  TeamPlan t = analysePlan(*m, init, p);
  std::mt19937 rng(1);
  checkTeamPlan(*m, p, t, 200, rng);
  // Dropping a link (with the stream order gone too, so that only data orderings remain):
  // some linearisation that puts its target first breaks the plan or changes its outcome.
  std::vector<Edge> data = bruteReduction(p.actions.size(), naiveOrderings(accesses(*m, p), true));
  for (const CausalLink& l : t.links)
    EXPECT_TRUE(hasWitness(*m, p, data, {l.from, l.to}, 50, rng))
        << l.from << "->" << l.to << " " << linkAttributeText(*m, l);
}

TEST(Streams, DwrPictures) {
  auto m = dwr();
  Plan p = dwrPlan(*m);
  State init(*m);
  TeamPlan t = analysePlan(*m, init, p);
  std::string dot = teamPlanToDot(*m, p, t);
  for (const char* lane : {"label=\"R1\"", "label=\"K1\"", "label=\"K2\""})
    EXPECT_NE(dot.find(lane), std::string::npos) << lane;
  EXPECT_EQ(dot.rfind("digraph", 0), 0u);
  // The joint Unload(K2,R1,C1) has a node in R1's and in K2's cluster; the robot's arrival
  // enters K2's cluster as a red edge labelled R1.at.
  EXPECT_NE(dot.find("s2_a3 -> s0_a3 [style=dashed"), std::string::npos) << dot;
  EXPECT_NE(dot.find("s0_a2 -> s2_a3 [color=\"#c0392b\", fontcolor=\"#c0392b\", label=\"R1.at\"]"),
            std::string::npos)
      << dot;
  EXPECT_NE(dot.find("s1_a0 -> s1_a1 [label=\"K1.holding\"]"), std::string::npos) << dot;
  int clusters = 0;
  for (size_t k = dot.find("subgraph cluster_"); k != std::string::npos;
       k = dot.find("subgraph cluster_", k + 1))
    ++clusters;
  EXPECT_EQ(clusters, 3);

  std::string svg = teamPlanToSvg(*m, p, t);
  EXPECT_NE(svg.find("<svg"), std::string::npos);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  for (const char* lane : {"id=\"lane-R1\"", "id=\"lane-K1\"", "id=\"lane-K2\""})
    EXPECT_NE(svg.find(lane), std::string::npos) << lane;
  EXPECT_NE(svg.find("Take(K1, C1, P11)"), std::string::npos);
  EXPECT_NE(svg.find("class=\"link\""), std::string::npos);
  EXPECT_NE(svg.find("class=\"axis\""), std::string::npos);
  // Balanced groups; one box per (action, participant): 11 actions, 4 of them joint.
  size_t open = 0, close = 0, boxes = 0;
  for (size_t k = svg.find("<g"); k != std::string::npos; k = svg.find("<g", k + 1)) ++open;
  for (size_t k = svg.find("</g>"); k != std::string::npos; k = svg.find("</g>", k + 1)) ++close;
  for (size_t k = svg.find("class=\"action\""); k != std::string::npos;
       k = svg.find("class=\"action\"", k + 1))
    ++boxes;
  EXPECT_EQ(open, close);
  EXPECT_EQ(boxes, 15u);
}

// ---------------------------------------------------------------- clean table

TEST(Streams, CleanTable) {
  auto m = cleanTable();
  SearchResult r = plan(*m, "CleanTable(TABLE1)");
  ASSERT_TRUE(r.plan) << r.error;
  const Plan& p = *r.plan;
  State init(*m);
  TeamPlan t = analysePlan(*m, init, p);
  ASSERT_EQ(t.streams.size(), 2u);
  EXPECT_EQ(streamTexts(*m, p, t, "PR2"),
            (std::vector<std::string>{"Pick(PR2, CUP1, TABLE1)", "Throw(PR2, CUP1, BIN1)",
                                      "Pick(PR2, BOOK1, TABLE1)", "Place(PR2, BOOK1, TABLE1)"}));
  EXPECT_EQ(streamTexts(*m, p, t, "HUMAN1"),
            (std::vector<std::string>{"Pick(HUMAN1, CUP2, TABLE1)", "Throw(HUMAN1, CUP2, BIN1)",
                                      "Pick(HUMAN1, BOOK1, TABLE1)",
                                      "PutOnShelf(HUMAN1, BOOK1, SHELF1)"}));
  // The human picks the book up after the robot has put it down: a real cross-stream link.
  int place = find(*m, p, "Place(PR2, BOOK1, TABLE1)");
  int pick = find(*m, p, "Pick(HUMAN1, BOOK1, TABLE1)");
  auto attrs = attrsBetween(*m, t, place, pick);
  EXPECT_TRUE(attrs.count("BOOK1.isOn")) << place << " " << pick;
  for (const CausalLink* l : linksBetween(t, place, pick)) EXPECT_TRUE(l->crossStream);
  std::mt19937 rng(2);
  checkTeamPlan(*m, p, t, 200, rng);

  // Dropping a cross-stream link: the order without it has a linearisation putting the
  // target first (nothing else implies it). Whether that breaks the plan depends on the
  // values: here only the book's handover does; the other cross-stream links are two
  // removals from TABLE1.supports and HUMAN1/PR2.reachable or two additions to BIN1.supports,
  // which commute (sets are tracked per attribute and entity, not per element).
  std::map<Edge, std::set<std::string>> cross;
  for (const CausalLink& l : t.links)
    if (l.crossStream) cross[{l.from, l.to}].insert(linkAttributeText(*m, l));
  EXPECT_GE(cross.size(), 2u);
  for (const auto& [edge, names] : cross) {
    std::vector<Edge> rest = t.order;
    std::erase(rest, edge);
    auto c = closure(p.actions.size(), rest);
    EXPECT_FALSE(c[edge.first][edge.second]) << "implied by the others";
    bool witness = hasWitness(*m, p, t.order, edge, 50, rng);
    bool onlySets = true;
    for (const CausalLink* l :
         linksBetween(t, static_cast<int>(edge.first), static_cast<int>(edge.second)))
      onlySets = onlySets && m->attributes[l->attr].isSet;
    if (static_cast<int>(edge.first) == place && static_cast<int>(edge.second) == pick)
      EXPECT_TRUE(witness);
    else
      EXPECT_TRUE(onlySets && !witness) << edge.first << "->" << edge.second;
  }
}

TEST(Streams, CleanTableHandover) {
  // The first plan found hands the book over: a joint action of PR2 and HUMAN1.
  auto m = cleanTable();
  SearchResult r = plan(*m, "CleanTable(TABLE1)", firstMode());
  ASSERT_TRUE(r.plan) << r.error;
  const Plan& p = *r.plan;
  int give = find(*m, p, "GiveObject(PR2, BOOK1, HUMAN1)");
  ASSERT_GE(give, 0);
  State init(*m);
  TeamPlan t = analysePlan(*m, init, p);
  for (const AgentStream& s : t.streams)
    EXPECT_TRUE(std::count(s.actions.begin(), s.actions.end(), give)) << "in both streams";
  std::mt19937 rng(3);
  checkTeamPlan(*m, p, t, 200, rng);
  // The joint action starts when both are free: the human has thrown CUP2 away.
  int thr = find(*m, p, "Throw(HUMAN1, CUP2, BIN1)");
  int pickBook = find(*m, p, "Pick(PR2, BOOK1, TABLE1)");
  EXPECT_EQ(t.schedule[give].start, std::max(t.schedule[thr].end, t.schedule[pickBook].end));
}

// ---------------------------------------------------------------- random plans

const char* kRandomDomain = R"(
factdatabase {
  define entityType Loc, Obj, Counter;
  define entityAttributes Agent {
    dynamic atom Loc at;
    dynamic atom Obj hand;
    dynamic atom Loc seen;
    static atom int speed;
  }
  define entityAttributes Loc {
    dynamic set Obj items;
  }
  define entityAttributes Obj {
    dynamic atom Loc loc;
    dynamic atom Agent holder;
  }
  define entityAttributes Counter {
    dynamic atom int n;
  }
}
HTN {
  action Move(Agent A, Loc F, Loc T) {
    preconditions { A.at == F; F != T; };
    effects { A.at = T; };
    cost { 2 };
    duration { A.speed };
  }
  action Pick(Agent A, Obj O, Loc L) {
    preconditions { A.at == L; O.loc == L; A.hand == NULL; };
    effects { A.hand = O; O.loc = NULL; O.holder = A; L.items =>> O; };
    duration { 1 };
  }
  action Drop(Agent A, Obj O, Loc L) {
    preconditions { A.hand == O; A.at == L; };
    effects { A.hand = NULL; O.loc = L; O.holder = NULL; L.items <<= O; };
    cost { 3 };
    duration { 2 };
  }
  action Give(Agent A, Obj O, Agent B, Loc L) {
    preconditions { A != B; A.hand == O; B.hand == NULL; A.at == L; B.at == L; };
    effects { A.hand = NULL; B.hand = O; O.holder = B; };
    duration { 3 };
  }
  action Count(Agent A, Counter C) {
    preconditions { C.n < 1000000; };
    effects { C.n = C.n + 1; };
    duration { 0 };
  }
  // No agent: in no stream.
  action Tick(Counter C) {
    preconditions { C.n >= 0; };
    effects { C.n = C.n + 2; };
    duration { 1 };
  }
  action Inspect(Agent A, Loc L) {
    preconditions { A.at == L; size(L.items) > 0; };
    effects { A.seen = L; };
    duration { 1 };
  }
}
)";

std::string randomProblem(int agents, int locs, int objs) {
  return randomEntities(agents, locs, objs) + "C1 = new Counter;\nC1.n = 0;\n" +
         randomFacts(agents, locs, objs);
}

// Counting is always possible: kept rare so that objects move between agents.
Plan randomPlan(const Model& m, size_t length, std::mt19937& rng) {
  return test::randomPlan(m, length, rng, {"Count", "Tick"}, 10);
}

TEST(Streams, RandomPlans) {
  std::mt19937 rng(12345);
  int witnessed = 0, crossLinks = 0;
  for (int round = 0; round < 14; ++round) {
    int agents = 2 + round % 3, locs = 2 + round % 2, objs = 2 + round % 3;
    size_t length = 12 + round * 2;
    // The last two rounds: more acting agents (chains) than max(64, n / 16), so the
    // reduction runs on bitsets.
    if (round >= 12) agents = 150, locs = 3, objs = 40, length = 160;
    auto m = compile(kRandomDomain, randomProblem(agents, locs, objs));
    Plan p = randomPlan(*m, length, rng);
    ASSERT_GE(p.actions.size(), 10u);
    State init(*m);
    TeamPlan t = analysePlan(*m, init, p);
    SCOPED_TRACE("round " + std::to_string(round));
    if (round >= 12) {
      EXPECT_GT(t.streams.size(), 64u);
      continue;  // the order is checked against brute force above; witnesses on small plans
    }
    checkTeamPlan(*m, p, t, 200, rng);
    // Every cross-stream link is needed by the order (nothing else implies it). Dropping it
    // breaks the plan or changes its outcome, except when its causes happen to commute: set
    // updates of different elements (and set reads they do not affect), or two increments of
    // the counter C1.n (each reads and writes it, but their order does not matter).
    std::set<Edge> seen;
    for (const CausalLink& l : t.links) {
      if (!l.crossStream || !seen.insert({l.from, l.to}).second) continue;
      ++crossLinks;
      std::vector<Edge> rest = t.order;
      std::erase(rest, Edge{l.from, l.to});
      EXPECT_FALSE(closure(p.actions.size(), rest)[l.from][l.to]);
      if (hasWitness(*m, p, t.order, {l.from, l.to}, 30, rng)) {
        ++witnessed;
        continue;
      }
      // No witness: then the ordering comes only from updates that may commute.
      for (const CausalLink* x : linksBetween(t, l.from, l.to))
        EXPECT_TRUE(m->attributes[x->attr].isSet || linkAttributeText(*m, *x) == "C1.n")
            << actionText(*m, p.actions[l.from]) << " -> " << actionText(*m, p.actions[l.to])
            << ": " << linkAttributeText(*m, *x);
    }
  }
  EXPECT_GT(crossLinks, 10);
  EXPECT_GT(witnessed, 0);
  std::cout << "random plans: " << crossLinks << " cross-stream orderings, " << witnessed
            << " with a witness linearisation\n";
}

// ---------------------------------------------------------------- edge cases, scale

TEST(Streams, EmptyPlanAndInvalidPlan) {
  auto m = dwr();
  State init(*m);
  TeamPlan t = analysePlan(*m, init, Plan{});
  EXPECT_TRUE(t.streams.empty());
  EXPECT_TRUE(t.links.empty());
  EXPECT_EQ(t.makespan, 0);
  EXPECT_NO_THROW(teamPlanToSvg(*m, Plan{}, t));
  EXPECT_NO_THROW(teamPlanToDot(*m, Plan{}, t));

  Plan p = dwrPlan(*m);
  std::swap(p.actions[0], p.actions[1]);
  EXPECT_THROW(analysePlan(*m, init, p), std::runtime_error);
  EXPECT_TRUE(init == State(*m));
}

TEST(Streams, TransitiveReduction) {
  // 0 -> 1 -> 3, 0 -> 2 -> 3, 0 -> 3 (implied), 1 -> 4, 3 -> 4 (so 1 -> 4 is implied).
  std::vector<Edge> edges = {{0, 1}, {1, 3}, {0, 2}, {2, 3}, {0, 3}, {1, 4}, {3, 4}, {3, 4}};
  EXPECT_EQ(transitiveReduction(5, edges),
            (std::vector<Edge>{{0, 1}, {0, 2}, {1, 3}, {2, 3}, {3, 4}}));
  // Across column blocks (4096 columns each): a long chain with every shortcut.
  std::vector<Edge> chain;
  for (uint32_t i = 0; i + 1 < 9000; ++i) chain.push_back({i, i + 1});
  for (uint32_t i = 0; i + 4100 < 9000; i += 7) chain.push_back({i, i + 4100});
  std::vector<Edge> reduced = transitiveReduction(9000, chain);
  ASSERT_EQ(reduced.size(), 8999u);
  for (uint32_t i = 0; i < reduced.size(); ++i) EXPECT_EQ(reduced[i], Edge(i, i + 1));
}

TEST(Streams, LargePlanIsFast) {
  std::mt19937 rng(7);
  auto m = compile(kRandomDomain, randomProblem(8, 6, 10));
  Plan p = randomPlan(*m, 10000, rng);
  ASSERT_EQ(p.actions.size(), 10000u);
  State init(*m);
  auto t0 = std::chrono::steady_clock::now();
  TeamPlan t = analysePlan(*m, init, p);
  double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::cout << "analysePlan, 10000 actions, 8 agents: " << ms << " ms, " << t.order.size()
            << " orderings, " << t.links.size() << " links, makespan " << t.makespan << "\n";
  EXPECT_LT(ms, 5000);  // well under a second in an optimised build
  EXPECT_EQ(t.schedule.size(), 10000u);
  // The reduction over chains agrees with the bitset one (three column blocks here).
  EXPECT_EQ(transitiveReduction(10000, generators(t)), t.order);
  // A few random linearisations of the big one still replay to the same final state.
  std::optional<State> original = replay(*m, p, identity(p.actions.size()));
  ASSERT_TRUE(original);
  for (int k = 0; k < 3; ++k) {
    std::optional<State> s = replay(*m, p, randomOrder(p.actions.size(), generators(t), rng));
    ASSERT_TRUE(s);
    EXPECT_TRUE(*s == *original);
  }
}

}  // namespace
}  // namespace hatp::test
