#pragma once
// Pictures of the team view of a plan (see streams.hpp): Graphviz DOT and a Gantt chart in
// SVG. Pure string generation.
#include <string>

#include "hatp/streams.hpp"

namespace hatp {

// A digraph with one cluster per agent stream (its actions in order, the edges labelled with
// the attributes of the links between them). A joint action has a node in each participant's
// cluster; its copies are joined by dashed lines. A link that makes another agent wait (cross
// stream, or entering a joint partner's stream) is a red edge into that agent's cluster,
// labelled with the attributes causing it. Actions without an agent are outside the clusters.
std::string teamPlanToDot(const Model& model, const Plan& plan, const TeamPlan& team);

// A Gantt chart: one lane per agent (its name on the left), each action a box at its scheduled
// start with its width the duration, labelled with the action text (the full text, times and
// id in a tooltip); joint actions have a box in every participant's lane, joined by a dashed
// line; red arrows for the links that make another agent wait; a time axis at the bottom.
std::string teamPlanToSvg(const Model& model, const Plan& plan, const TeamPlan& team);

}  // namespace hatp
