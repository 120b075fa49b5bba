#pragma once
// Small, dependency-free SVG charts for the HTML report (inline, so the page needs no network).
#include <string>
#include <vector>

namespace orthosim::report {

struct Series {
  std::string name;
  std::vector<double> values;  ///< one per category (NaN: no bar)
};

struct ChartOptions {
  std::string title;
  std::string y_label;
  int width = 640;
  int height = 320;
};

/// Grouped bar chart: one group per category, one bar per series.
std::string svg_bar_chart(const std::vector<std::string>& categories, const std::vector<Series>& series,
                          const ChartOptions& options);

/// Line chart of series over shared x values.
std::string svg_line_chart(const std::vector<double>& xs, const std::vector<Series>& series,
                           const std::string& x_label, const ChartOptions& options);

/// Two-angle map: cell (i, j) at (xs[i], ys[j]) coloured free (green) or impinging (red);
/// `free[j * xs.size() + i]`.
std::string svg_free_map(const std::vector<double>& xs, const std::vector<double>& ys,
                         const std::vector<bool>& free, const std::string& x_label,
                         const std::string& y_label, const ChartOptions& options);

/// Escapes &, <, >, " and ' for HTML/SVG text and attributes.
std::string escape_xml(const std::string& text);

}  // namespace orthosim::report
