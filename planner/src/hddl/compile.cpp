// The HDDL front end's entry points (hatp/hddl.hpp): lexing, translation (translator.cpp)
// and compilation with the built-in `__pack`, and the search settings for HDDL problems.
#include <memory>

#include "hatp/hddl.hpp"
#include "hddl/ir.hpp"
#include "hddl/sexpr.hpp"
#include "hddl/translator.hpp"

namespace hatp {

using hddl::kPack;
using hddl::lexSexprs;
using hddl::quoted;
using hddl::SExprs;

namespace {

// `__pack(x2, ..., xk)`: the arguments' entity ids as one integer, mixed radix over the entity
// count (the translator packs `:init` facts the same way).
class PackFunction : public ExternalFunction {
 public:
  BaseKind resultKind() const override { return BaseKind::Int; }
  FunctionResult call(const FunctionCall& c) const override {
    const auto radix = static_cast<int64_t>(c.model.entities.size());
    int64_t v = 0;
    FunctionResult r;
    for (Value a : c.args) {
      if (a == kNull) {
        r.number = -1;
        return r;
      }
      v = v * radix + a;
    }
    r.number = static_cast<double>(v);
    return r;
  }
};

}  // namespace

HddlTranslation translateHddl(const HddlInput& input, const HddlOptions& options) {
  HddlTranslation out;
  uint32_t domainFile = out.sources.add(input.domainName, input.domainText);
  uint32_t problemFile = out.sources.add(input.problemName, input.problemText);
  DiagnosticSink sink(&out.sources);
  SExprs dom, prob;
  bool okDomain = lexSexprs(out.sources.texts[domainFile], domainFile, dom, sink);
  bool okProblem = lexSexprs(out.sources.texts[problemFile], problemFile, prob, sink);
  sink.throwIfErrors();
  (void)okDomain;
  (void)okProblem;
  hddl::translate(dom, prob, options, out, sink);
  sink.throwIfErrors();
  for (const auto& d : sink.all())
    if (d.severity == Severity::Warning) out.warnings.push_back(d);
  return out;
}

HddlProblem compileHddl(const HddlInput& input, const FunctionRegistry& registry,
                        const HddlOptions& options) {
  HddlTranslation t = translateHddl(input, options);
  FunctionRegistry withPack = registry;
  withPack.add(kPack, std::make_shared<PackFunction>());
  HddlProblem out;
  out.stats = t.stats;
  out.domainName = t.domainName;
  out.problemName = t.problemName;
  out.warnings = t.warnings;
  out.model = compileProgram(std::move(t.program), std::move(t.sources), withPack);
  const Model& m = *out.model;
  for (const auto& w : m.warnings) out.warnings.push_back(w);
  DiagnosticSink sink(&m.sources);
  for (const auto& g : t.goal) {
    GoalTask task;
    uint32_t action = m.findAction(g.name);
    uint32_t compound = m.findCompound(g.name, static_cast<uint32_t>(g.args.size()));
    if (action != kNone) {
      task.primitive = true;
      task.id = action;
    } else if (compound != kNone) {
      task.id = compound;
    } else {
      sink.error(g.loc, "unknown task " + quoted(g.name));
      continue;
    }
    task.text = g.name + "(";
    for (size_t i = 0; i < g.args.size(); ++i) {
      EntityId e = m.findEntity(g.args[i]);
      if (e == kNone) sink.error(g.loc, "unknown object " + quoted(g.args[i]));
      task.args.push_back(e == kNone ? kNull : static_cast<Value>(e));
      task.text += (i ? ", " : "") + g.args[i];
    }
    task.text += ")";
    out.goal.push_back(std::move(task));
  }
  sink.throwIfErrors();
  return out;
}

void applyHddlSearchDefaults(SearchOptions& options) {
  options.mode = SearchMode::First;
  options.loopCheck = true;
  options.pruneRepeatedAncestors = true;
  options.failureCacheEntries = 1u << 22;
  options.indexedBindings = true;
  // Restarts stay off (restartNodes 0): measured on the IPC set, they cost more than they gain.
  options.deferBindings = true;
  options.pruneUnreachableGoal = true;
  options.pruneFailedTasks = true;
  // Towers' plans nest one tail call per move (pfile_18: 262143 moves).
  options.tailCallsNest = false;
}

}  // namespace hatp
