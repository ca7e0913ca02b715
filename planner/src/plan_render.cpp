// DOT and SVG pictures of a team plan.
#include "hatp/plan_render.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "hatp/plan_io.hpp"

namespace hatp {

namespace {

// What both pictures need: each action's agents and streams, links grouped by ordering.
struct View {
  std::vector<std::vector<EntityId>> agents;   // per action
  std::vector<std::vector<uint32_t>> streams;  // per action: stream indices, actor's first
  struct Group {
    uint32_t from, to;
    std::string label;  // the causing attributes, one per line
    bool waits;         // some agent of `to` is not an agent of `from` (or `to` has none)
  };
  std::vector<Group> groups;
  bool agentless = false;

  View(const Model& model, const Plan& plan, const TeamPlan& team) {
    std::vector<uint32_t> streamOf(model.entities.size(), kNone);
    for (size_t s = 0; s < team.streams.size(); ++s)
      streamOf[team.streams[s].agent] = static_cast<uint32_t>(s);
    for (const PlanAction& a : plan.actions) {
      agents.push_back(stepAgents(model, a));
      streams.emplace_back();
      for (EntityId e : agents.back())
        if (streamOf[e] != kNone) streams.back().push_back(streamOf[e]);
      if (streams.back().empty()) agentless = true;
    }
    for (const CausalLink& l : team.links) {
      std::string attr = linkAttributeText(model, l);
      if (!groups.empty() && groups.back().from == l.from && groups.back().to == l.to) {
        groups.back().label += "\n" + attr;
        continue;
      }
      groups.push_back({l.from, l.to, attr, l.synchronises || l.crossStream});
    }
  }
  bool inStream(uint32_t action, uint32_t stream) const {
    const auto& s = streams[action];
    return std::find(s.begin(), s.end(), stream) != s.end();
  }
  // The link's attributes when `from` -> `to` is a link, else "".
  const Group* group(uint32_t from, uint32_t to) const {
    auto it = std::lower_bound(groups.begin(), groups.end(), std::pair{from, to},
                               [](const Group& g, const std::pair<uint32_t, uint32_t>& p) {
                                 return std::pair{g.from, g.to} < p;
                               });
    return it != groups.end() && it->from == from && it->to == to ? &*it : nullptr;
  }
};

std::string dotEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out += c;
  }
  return out;
}

std::string xmlEscape(const std::string& s) {
  std::string out;
  for (char c : s) switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&apos;";
        break;
      default:
        out += c;
    }
  return out;
}

std::string fmt(double d) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", d);
  return buf;
}

std::string px(double d) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.1f", d);
  return buf;
}

const char* const kPalette[] = {"#8dd3c7", "#ffffb3", "#bebada", "#fb8072", "#80b1d3",
                                "#fdb462", "#b3de69", "#fccde5", "#d9d9d9", "#ccebc5"};
constexpr size_t kPaletteSize = sizeof kPalette / sizeof kPalette[0];

std::string nodeId(uint32_t action, uint32_t stream) {
  return stream == kNone ? "a" + std::to_string(action)
                         : "s" + std::to_string(stream) + "_a" + std::to_string(action);
}

}  // namespace

std::string teamPlanToDot(const Model& model, const Plan& plan, const TeamPlan& team) {
  View view(model, plan, team);
  auto home = [&](uint32_t a) { return view.streams[a].empty() ? kNone : view.streams[a][0]; };
  auto nodeLabel = [&](uint32_t a) {
    std::string l = std::to_string(a) + ": " + actionText(model, plan.actions[a]);
    if (a < team.schedule.size())
      l += "\n[" + fmt(team.schedule[a].start) + ", " + fmt(team.schedule[a].end) + "]";
    return dotEscape(l);
  };
  std::string out = "digraph team_plan {\n  rankdir=LR;\n  newrank=true;\n";
  out += "  node [shape=box, style=\"rounded,filled\", fontname=\"Helvetica\", fontsize=10];\n";
  out += "  edge [fontname=\"Helvetica\", fontsize=9];\n";
  for (size_t s = 0; s < team.streams.size(); ++s) {
    const AgentStream& st = team.streams[s];
    const auto si = static_cast<uint32_t>(s);
    out += "  subgraph cluster_" + std::to_string(s) + " {\n";
    out += "    label=\"" + dotEscape(model.entities[st.agent].name) + "\";\n";
    out += "    style=\"rounded\"; color=\"#555555\";\n";
    out += std::string("    node [fillcolor=\"") + kPalette[s % kPaletteSize] + "\"];\n";
    for (uint32_t a : st.actions)
      out += "    " + nodeId(a, si) + " [label=\"" + nodeLabel(a) + "\"" +
             (view.streams[a].size() > 1 ? ", peripheries=2" : "") + "];\n";
    for (size_t k = 1; k < st.actions.size(); ++k) {
      uint32_t a = st.actions[k - 1], b = st.actions[k];
      out += "    " + nodeId(a, si) + " -> " + nodeId(b, si);
      if (const View::Group* g = view.group(a, b))
        out += " [label=\"" + dotEscape(g->label) + "\"]";
      out += ";\n";
    }
    out += "  }\n";
  }
  for (uint32_t a = 0; a < plan.actions.size(); ++a) {
    const auto& ss = view.streams[a];
    if (ss.empty())
      out += "  " + nodeId(a, kNone) + " [label=\"" + nodeLabel(a) + "\", fillcolor=white];\n";
    for (size_t k = 1; k < ss.size(); ++k)
      out += "  " + nodeId(a, ss[0]) + " -> " + nodeId(a, ss[k]) +
             " [style=dashed, dir=none, constraint=false, color=\"#888888\"];\n";
  }
  for (const View::Group& g : view.groups) {
    if (!g.waits) continue;
    std::string from = nodeId(g.from, home(g.from));
    std::string attrs =
        " [color=\"#c0392b\", fontcolor=\"#c0392b\", label=\"" + dotEscape(g.label) + "\"];\n";
    if (view.streams[g.to].empty()) {
      out += "  " + from + " -> " + nodeId(g.to, kNone) + attrs;
      continue;
    }
    for (uint32_t s : view.streams[g.to])
      if (!view.inStream(g.from, s)) out += "  " + from + " -> " + nodeId(g.to, s) + attrs;
  }
  out += "}\n";
  return out;
}

std::string teamPlanToSvg(const Model& model, const Plan& plan, const TeamPlan& team) {
  View view(model, plan, team);
  const double laneH = 44, boxH = 28, left = 110, top = 36, right = 30;
  const size_t lanes = team.streams.size() + (view.agentless ? 1 : 0);
  const double span = team.makespan > 0 ? team.makespan : 1;
  const double scale = std::clamp(1000.0 / span, 0.05, 80.0);
  const double width = left + span * scale + right;
  const double axisY = top + lanes * laneH + 8;
  const double height = axisY + 40;
  auto laneOf = [&](uint32_t a, size_t k) -> size_t {
    return view.streams[a].empty() ? team.streams.size() : view.streams[a][k];
  };
  auto laneMid = [&](size_t lane) { return top + lane * laneH + laneH / 2; };
  auto x = [&](double t) { return left + t * scale; };

  std::string out = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  out += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + px(width) + "\" height=\"" +
         px(height) + "\" viewBox=\"0 0 " + px(width) + " " + px(height) +
         "\" font-family=\"Helvetica, Arial, sans-serif\">\n";
  out +=
      "<defs><marker id=\"arrow\" viewBox=\"0 0 10 10\" refX=\"10\" refY=\"5\" markerWidth=\"7\" "
      "markerHeight=\"7\" orient=\"auto-start-reverse\"><path d=\"M 0 0 L 10 5 L 0 10 z\" "
      "fill=\"#c0392b\"/></marker></defs>\n";
  out += "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  out += "<text x=\"10\" y=\"22\" font-size=\"14\" font-weight=\"bold\">Team plan: makespan " +
         fmt(team.makespan) + "</text>\n";

  // Lanes.
  for (size_t lane = 0; lane < lanes; ++lane) {
    double y = top + lane * laneH;
    std::string name = lane < team.streams.size() ? model.entities[team.streams[lane].agent].name
                                                  : std::string("(no agent)");
    out += "<g class=\"lane\" id=\"lane-" + xmlEscape(name) + "\">";
    out += "<rect x=\"0\" y=\"" + px(y) + "\" width=\"" + px(width) + "\" height=\"" + px(laneH) +
           "\" fill=\"" + (lane % 2 ? "#f4f4f4" : "#fafafa") + "\"/>";
    out += "<text x=\"10\" y=\"" + px(y + laneH / 2 + 5) +
           "\" font-size=\"13\" font-weight=\"bold\">" + xmlEscape(name) + "</text></g>\n";
  }

  // Joint actions: dashed lines between their boxes.
  for (uint32_t a = 0; a < plan.actions.size(); ++a) {
    if (view.streams[a].size() < 2) continue;
    double cx = x((team.schedule[a].start + team.schedule[a].end) / 2);
    size_t lo = *std::min_element(view.streams[a].begin(), view.streams[a].end());
    size_t hi = *std::max_element(view.streams[a].begin(), view.streams[a].end());
    out += "<line x1=\"" + px(cx) + "\" y1=\"" + px(laneMid(lo)) + "\" x2=\"" + px(cx) +
           "\" y2=\"" + px(laneMid(hi)) +
           "\" stroke=\"#666666\" stroke-dasharray=\"4 3\" stroke-width=\"1.5\"/>\n";
  }

  // Action boxes.
  for (uint32_t a = 0; a < plan.actions.size(); ++a) {
    const ScheduledAction& s = team.schedule[a];
    std::string text = actionText(model, plan.actions[a]);
    std::string tip = std::to_string(a) + ": " + text + " [" + fmt(s.start) + ", " + fmt(s.end) +
                      "] cost " + fmt(plan.actions[a].cost);
    double bx = x(s.start), bw = std::max(2.0, (s.end - s.start) * scale);
    size_t copies = std::max<size_t>(1, view.streams[a].size());
    for (size_t k = 0; k < copies; ++k) {
      double by = laneMid(laneOf(a, k)) - boxH / 2;
      out += "<g class=\"action\" data-id=\"" + std::to_string(a) + "\"><title>" + xmlEscape(tip) +
             "</title>";
      out += "<rect x=\"" + px(bx) + "\" y=\"" + px(by) + "\" width=\"" + px(bw) + "\" height=\"" +
             px(boxH) + "\" rx=\"4\" fill=\"" + kPalette[plan.actions[a].action % kPaletteSize] +
             "\" stroke=\"#333333\"" + (copies > 1 ? " stroke-width=\"2\"" : "") + "/>";
      // The label, shortened to what fits (about 6 px per character at this size).
      auto fits = static_cast<size_t>(std::max(0.0, (bw - 6) / 6));
      std::string label = text;
      if (label.size() > fits) label = fits >= 4 ? label.substr(0, fits - 1) + "\xE2\x80\xA6" : "";
      if (!label.empty())
        out += "<text x=\"" + px(bx + 3) + "\" y=\"" + px(by + boxH / 2 + 4) +
               "\" font-size=\"10\">" + xmlEscape(label) + "</text>";
      out += "</g>\n";
    }
  }

  // Links that make another agent wait.
  for (const View::Group& g : view.groups) {
    if (!g.waits) continue;
    size_t fromLane = laneOf(g.from, 0);
    std::vector<size_t> targets;
    if (view.streams[g.to].empty()) targets.push_back(laneOf(g.to, 0));
    for (uint32_t s : view.streams[g.to])
      if (!view.inStream(g.from, s)) targets.push_back(s);
    double x1 = x(team.schedule[g.from].end), x2 = x(team.schedule[g.to].start);
    std::string tip = std::to_string(g.from) + " -> " + std::to_string(g.to) + ": " + g.label;
    for (char& c : tip)
      if (c == '\n') c = ' ';
    for (size_t lane : targets) {
      double y1 = laneMid(fromLane), y2 = laneMid(lane) + (lane > fromLane ? -1 : 1) * boxH / 2;
      out += "<g class=\"link\"><title>" + xmlEscape(tip) + "</title><line x1=\"" + px(x1) +
             "\" y1=\"" + px(y1) + "\" x2=\"" + px(x2) + "\" y2=\"" + px(y2) +
             "\" stroke=\"#c0392b\" stroke-width=\"1.5\" marker-end=\"url(#arrow)\"/>";
      std::string first = g.label.substr(0, g.label.find('\n'));
      if (g.label.find('\n') != std::string::npos) first += ", ...";
      out += "<text x=\"" + px((x1 + x2) / 2 + 3) + "\" y=\"" + px((y1 + y2) / 2) +
             "\" font-size=\"9\" fill=\"#c0392b\">" + xmlEscape(first) + "</text></g>\n";
    }
  }

  // Time axis: ticks at 1, 2 or 5 times a power of ten, about ten of them.
  double raw = span / 10, mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = raw / mag < 1.5   ? mag
                : raw / mag < 3.5 ? 2 * mag
                : raw / mag < 7.5 ? 5 * mag
                                  : 10 * mag;
  out += "<g class=\"axis\"><line x1=\"" + px(x(0)) + "\" y1=\"" + px(axisY) + "\" x2=\"" +
         px(x(span)) + "\" y2=\"" + px(axisY) + "\" stroke=\"#333333\"/>";
  for (int k = 0; k * step <= span * (1 + 1e-9); ++k) {
    double t = k * step;
    out += "<line x1=\"" + px(x(t)) + "\" y1=\"" + px(axisY) + "\" x2=\"" + px(x(t)) + "\" y2=\"" +
           px(axisY + 5) + "\" stroke=\"#333333\"/><text x=\"" + px(x(t)) + "\" y=\"" +
           px(axisY + 17) + "\" font-size=\"10\" text-anchor=\"middle\">" + fmt(t) + "</text>";
  }
  out += "<text x=\"" + px(x(span)) + "\" y=\"" + px(axisY + 32) +
         "\" font-size=\"10\" text-anchor=\"end\">time</text></g>\n";
  out += "</svg>\n";
  return out;
}

}  // namespace hatp
