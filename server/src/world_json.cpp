#include "world_json.hpp"

#include <limits>

#include "hatp/beliefs/analysis.hpp"
#include "hatp/plan_io.hpp"

namespace hatp::server {

using nlohmann::json;

// Parses a JSON value for an attribute of the model. Returns false with a message.
bool parseAttrValue(const Model& m, ValueType type, const json& j, Value& out, std::string& why) {
  if (j.is_null()) {
    out = kNull;
    return true;
  }
  switch (type.kind) {
    case BaseKind::Int: {
      // 64-bit signed, without its least value (the language's NULL); 18446744073709551615
      // would otherwise wrap to -1.
      const char* range =
          "an integer from -9223372036854775807 to 9223372036854775807 (out of range)";
      if (!j.is_number_integer()) return why = "an integer", false;
      if (j.is_number_unsigned() &&
          j.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
        return why = range, false;
      out = j.get<int64_t>();
      if (out == kNull) return why = range, false;
      return true;
    }
    case BaseKind::Bool:
      if (!j.is_boolean()) return why = "true or false", false;
      out = j.get<bool>();
      return true;
    case BaseKind::String: {
      if (!j.is_string()) return why = "a string", false;
      SymbolId s = m.findSymbol(j.get<std::string>());
      if (s == kNone)
        return why = "a string the domain or state uses (new strings need a new session)", false;
      out = s;
      return true;
    }
    case BaseKind::Entity: {
      if (!j.is_string()) return why = "an entity name", false;
      EntityId e = m.findEntity(j.get<std::string>());
      if (e == kNone || (type.entityType != kNone && !m.isInstance(e, type.entityType)))
        return why = "an entity of type " + m.types[type.entityType].name, false;
      out = e;
      return true;
    }
    default:
      return why = "a value", false;
  }
}

json stateJson(const Model& m, const State& s) {
  json entities = json::object();
  for (EntityId e = 0; e < m.entities.size(); ++e) {
    json attrs = json::object();
    // "@type" cannot clash with an attribute name (DWR's agents have an attribute "type").
    attrs["@type"] = m.types[m.entities[e].type].name;
    for (AttrId a = 0; a < m.attributes.size(); ++a) {
      const AttributeInfo& info = m.attributes[a];
      if (!m.isInstance(e, info.owner)) continue;
      if (info.isSet) {
        json items = json::array();
        for (Value v : s.set(a, e)) items.push_back(valueToJson(m, info.valueType, v));
        attrs[info.name] = items;
      } else {
        attrs[info.name] = valueToJson(m, info.valueType, s.atom(a, e));
      }
    }
    entities[m.entities[e].name] = attrs;
  }
  return entities;
}

// Where `belief` differs from `world`; unknown beliefs have "known": false.
json divergences(const Model& m, const State& world, const State& belief) {
  json out = json::array();
  for (const beliefs::Divergence& d : beliefs::divergences(world, belief))
    out.push_back(beliefs::divergenceJson(m, d, false));
  return out;
}

// Applies {"entity", "attribute", "value"|"add"|"remove"} to `state`; "" or why not.
std::string applyChange(const Model& m, State& state, const json& c) {
  std::string entity = c["entity"].get<std::string>(), attr = c["attribute"].get<std::string>();
  EntityId e = m.findEntity(entity);
  if (e == kNone) return "unknown entity '" + entity + "'";
  AttrId a = m.findAttribute(m.entities[e].type, attr);
  if (a == kNone)
    return "type '" + m.types[m.entities[e].type].name + "' has no attribute '" + attr + "'";
  const AttributeInfo& info = m.attributes[a];
  int forms = c.contains("value") + c.contains("add") + c.contains("remove");
  if (forms != 1) return "give exactly one of value, add, remove";
  std::string why;
  Value v;
  if (c.contains("value")) {
    if (info.isSet) {
      if (!c["value"].is_array())
        return "'" + attr + "' is a set: give an array, or use add/remove";
      std::vector<Value> items;
      for (const auto& item : c["value"]) {
        if (!parseAttrValue(m, info.valueType, item, v, why) || v == kNull)
          return "set elements must be " + (why.empty() ? std::string("non-null") : why);
        items.push_back(v);
      }
      for (Value old : std::vector<Value>(state.set(a, e).begin(), state.set(a, e).end()))
        state.erase(a, e, old);
      for (Value item : items) state.insert(a, e, item);
      return "";
    }
    if (!parseAttrValue(m, info.valueType, c["value"], v, why)) return "value must be " + why;
    state.assign(a, e, v);
    return "";
  }
  if (!info.isSet) return "'" + attr + "' is an atom: use value";
  const json& item = c.contains("add") ? c["add"] : c["remove"];
  if (!parseAttrValue(m, info.valueType, item, v, why) || v == kNull)
    return "element must be " + (why.empty() ? std::string("non-null") : why);
  if (c.contains("add"))
    state.insert(a, e, v);
  else
    state.erase(a, e, v);
  return "";
}

// The action of a plan result (`{"name", "args"}`): its schema and frame. False when the
// model has no such action.
bool planActionFrame(const Model& m, const json& a, uint32_t& id, std::vector<Value>& frame) {
  id = a.contains("name") && a["name"].is_string() ? m.findAction(a["name"].get<std::string>())
                                                   : kNone;
  if (id == kNone) return false;
  const ActionSchema& schema = m.actions[id];
  frame.assign(std::max<size_t>(schema.frameSize, schema.params.size()), kNull);
  if (!a.contains("args") || !a["args"].is_array()) return true;
  const json& args = a["args"];
  for (size_t k = 0; k < schema.params.size() && k < args.size(); ++k) {
    std::string ignored;
    parseAttrValue(m, schema.params[k].type, args[k], frame[k], ignored);
  }
  return true;
}

// The session's plan from its first action not done yet on (nullopt without a current plan);
// `firstIndex` gets the plan index of its first action.
std::optional<Plan> remainingPlan(const Model& m, const json& actions,
                                  const std::vector<bool>& done, size_t& firstIndex) {
  Plan plan;
  firstIndex = 0;
  while (firstIndex < actions.size() && firstIndex < done.size() && done[firstIndex]) ++firstIndex;
  std::vector<Value> frame;
  for (size_t i = firstIndex; i < actions.size(); ++i) {
    PlanAction pa;
    if (!planActionFrame(m, actions[i], pa.action, frame)) return std::nullopt;
    pa.args.assign(frame.begin(), frame.begin() + m.actions[pa.action].params.size());
    plan.actions.push_back(std::move(pa));
  }
  return plan;
}

}  // namespace hatp::server
