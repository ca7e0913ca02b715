// The `--transform` list of the CLI and the benchmark as HddlOptions (the library reads no
// environment variable: callers set the options).
#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "hatp/hddl.hpp"

namespace hatp {

namespace {

struct TransformSwitch {
  std::string_view name;
  bool HddlOptions::*flag;
};

constexpr std::array<TransformSwitch, 3> kTransforms = {{
    {"pullup", &HddlOptions::pullup},
    {"order-bindings", &HddlOptions::orderBindings},
    {"reverse-index", &HddlOptions::reverseIndex},
}};

void setAll(HddlOptions& o, bool on) {
  for (const auto& t : kTransforms) o.*t.flag = on;
}

const TransformSwitch* findTransform(std::string_view name) {
  for (const auto& t : kTransforms)
    if (t.name == name) return &t;
  return nullptr;
}

}  // namespace

std::string setHddlTransforms(HddlOptions& options, std::string_view list) {
  std::vector<std::string_view> items;
  for (size_t start = 0; start <= list.size();) {
    size_t end = list.find(',', start);
    if (end == std::string_view::npos) end = list.size();
    std::string_view item = list.substr(start, end - start);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    while (!item.empty() && item.back() == ' ') item.remove_suffix(1);
    if (!item.empty()) items.push_back(item);
    start = end + 1;
  }
  // A list that names transformations turns on only those; `no-NAME` items alone turn
  // transformations off from all.
  bool names = false;
  for (std::string_view item : items) names = names || findTransform(item);
  HddlOptions out = options;
  setAll(out, !names);
  for (std::string_view item : items) {
    if (item == "all") {
      setAll(out, true);
    } else if (item == "none" || item == "off") {
      setAll(out, false);
    } else if (const TransformSwitch* t = findTransform(item)) {
      out.*t->flag = true;
    } else if (const TransformSwitch* n =
                   item.starts_with("no-") ? findTransform(item.substr(3)) : nullptr) {
      out.*n->flag = false;
    } else {
      return "unknown HDDL transformation '" + std::string(item) +
             "' (expected all, none, pullup, order-bindings, reverse-index or no-NAME)";
    }
  }
  options = out;
  return {};
}

std::string hddlTransformsText(const HddlOptions& options) {
  std::string on;
  size_t count = 0;
  for (const auto& t : kTransforms)
    if (options.*t.flag) {
      if (!on.empty()) on += ',';
      on += t.name;
      ++count;
    }
  if (count == kTransforms.size()) return "all";
  return on.empty() ? "none" : on;
}

}  // namespace hatp
