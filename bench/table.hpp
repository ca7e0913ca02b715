#pragma once
// Markdown tables and number formats shared by the benchmark programs (bench/*), so every
// benchmark prints the same kind of table the READMEs quote.
#include <algorithm>
#include <iomanip>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

namespace hatp::bench {

struct Column {
  std::string title;
  bool right;  // right-aligned (numbers)
};

inline void printTable(std::ostream& os, const std::vector<Column>& cols,
                       const std::vector<std::vector<std::string>>& rows) {
  std::vector<size_t> w(cols.size());
  for (size_t i = 0; i < cols.size(); ++i) w[i] = cols[i].title.size();
  for (const auto& r : rows)
    for (size_t i = 0; i < r.size() && i < w.size(); ++i) w[i] = std::max(w[i], r[i].size());
  auto line = [&](const std::vector<std::string>& cells) {
    os << "|";
    for (size_t i = 0; i < cols.size(); ++i) {
      const std::string& s = i < cells.size() ? cells[i] : "";
      os << " " << (cols[i].right ? std::right : std::left) << std::setw(int(w[i])) << s << " |";
    }
    os << "\n";
  };
  std::vector<std::string> titles;
  for (const auto& c : cols) titles.push_back(c.title);
  line(titles);
  os << "|";
  for (size_t i = 0; i < cols.size(); ++i)
    os << (cols[i].right ? std::string(w[i] + 1, '-') + ":|"
                         : ":" + std::string(w[i] + 1, '-') + "|");
  os << "\n";
  for (const auto& r : rows) line(r);
}

inline std::string fmt(double v, int prec = 1) {
  std::ostringstream o;
  o << std::fixed << std::setprecision(prec) << v;
  return o.str();
}

inline std::string fmtCount(double v) {
  if (v >= 1e9) return fmt(v / 1e9, 2) + "G";
  if (v >= 1e6) return fmt(v / 1e6, 2) + "M";
  if (v >= 1e4) return fmt(v / 1e3, 1) + "k";
  return fmt(v, 0);
}

inline std::string fmtMs(double ms) {
  if (ms < 1) return fmt(ms, 3);
  if (ms < 100) return fmt(ms, 2);
  return fmt(ms, 0);
}

inline double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

// The value below which a share p (0..1) of the samples fall (nearest rank).
inline double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t i = static_cast<size_t>(p * (v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

}  // namespace hatp::bench
