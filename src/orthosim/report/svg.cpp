#include "orthosim/report/svg.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <limits>

namespace orthosim::report {
namespace {

// Colour-blind-safe palette (Okabe–Ito).
const char* kPalette[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000"};

const char* colour(std::size_t i) { return kPalette[i % (sizeof kPalette / sizeof kPalette[0])]; }

struct Frame {
  double left = 60, right = 20, top = 36, bottom = 60;
  double width, height;
  double plot_w() const { return width - left - right; }
  double plot_h() const { return height - top - bottom; }
};

// A "nice" step of about range/target ticks (1, 2 or 5 × 10^k).
double nice_step(double range, int target) {
  if (!(range > 0)) return 1;
  const double raw = range / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * mag;
}

std::string open_svg(const Frame& f, const std::string& title) {
  return fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"chart\" width=\"{0}\" height=\"{1}\" "
      "viewBox=\"0 0 {0} {1}\" role=\"img\" aria-label=\"{2}\">"
      "<rect width=\"{0}\" height=\"{1}\" fill=\"#fff\"/>"
      "<text x=\"{3}\" y=\"20\" text-anchor=\"middle\" font-size=\"14\" font-weight=\"bold\">{2}</text>",
      f.width, f.height, escape_xml(title), f.width / 2);
}

// Y axis with gridlines from lo to hi; returns the svg and maps values through `y`.
std::string y_axis(const Frame& f, double lo, double hi, const std::string& label) {
  std::string s;
  const double step = nice_step(hi - lo, 5);
  for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step) {
    const double y = f.top + f.plot_h() * (1 - (v - lo) / (hi - lo));
    s += fmt::format("<line x1=\"{}\" x2=\"{}\" y1=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"#ddd\"/>", f.left,
                     f.left + f.plot_w(), y, y);
    s += fmt::format("<text x=\"{}\" y=\"{:.1f}\" text-anchor=\"end\" font-size=\"11\">{:g}</text>",
                     f.left - 4, y + 4, std::abs(v) < 1e-12 * step ? 0.0 : v);
  }
  s += fmt::format(
      "<text transform=\"translate(14,{:.1f}) rotate(-90)\" text-anchor=\"middle\" font-size=\"12\">{}</text>",
      f.top + f.plot_h() / 2, escape_xml(label));
  return s;
}

std::string legend(const Frame& f, const std::vector<Series>& series) {
  std::string s;
  double x = f.left;
  for (std::size_t i = 0; i < series.size(); ++i) {
    s += fmt::format("<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"10\" height=\"10\" fill=\"{}\"/>", x,
                     f.height - 16, colour(i));
    s += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"11\">{}</text>", x + 14, f.height - 7,
                     escape_xml(series[i].name));
    x += 24 + 7.0 * static_cast<double>(series[i].name.size());
  }
  return s;
}

std::pair<double, double> value_range(const std::vector<Series>& series, bool include_zero) {
  double lo = include_zero ? 0 : std::numeric_limits<double>::infinity();
  double hi = include_zero ? 0 : -std::numeric_limits<double>::infinity();
  for (const auto& s : series) {
    for (double v : s.values) {
      if (std::isfinite(v)) {
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
    }
  }
  if (!std::isfinite(lo) || !std::isfinite(hi)) return {0, 1};
  if (hi - lo < 1e-12) hi = lo + 1;
  const double pad = 0.05 * (hi - lo);
  return {lo < 0 ? lo - pad : lo, hi + pad};
}

}  // namespace

std::string escape_xml(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string svg_bar_chart(const std::vector<std::string>& categories, const std::vector<Series>& series,
                          const ChartOptions& options) {
  Frame f{.width = static_cast<double>(options.width), .height = static_cast<double>(options.height)};
  // Plain variables, not a structured binding: clang 14 (the fuzz build) cannot capture those.
  const auto range = value_range(series, true);
  const double lo = range.first, hi = range.second;
  auto y = [&](double v) { return f.top + f.plot_h() * (1 - (v - lo) / (hi - lo)); };
  std::string s = open_svg(f, options.title) + y_axis(f, lo, hi, options.y_label);
  const double group_w = f.plot_w() / std::max<std::size_t>(1, categories.size());
  const double bar_w = group_w * 0.8 / std::max<std::size_t>(1, series.size());
  for (std::size_t c = 0; c < categories.size(); ++c) {
    const double gx = f.left + group_w * static_cast<double>(c);
    for (std::size_t k = 0; k < series.size(); ++k) {
      if (c >= series[k].values.size() || !std::isfinite(series[k].values[c])) continue;
      const double v = series[k].values[c];
      const double x = gx + group_w * 0.1 + bar_w * static_cast<double>(k);
      const double y0 = y(std::max(0.0, v)), y1 = y(std::min(0.0, v));
      s += fmt::format(
          "<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"{}\"><title>{} {}: "
          "{:.4g}</title></rect>",
          x, y0, bar_w * 0.95, std::max(0.5, y1 - y0), colour(k), escape_xml(series[k].name),
          escape_xml(categories[c]), v);
    }
    s += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" text-anchor=\"middle\" font-size=\"11\">{}</text>",
                     gx + group_w / 2, f.top + f.plot_h() + 14, escape_xml(categories[c]));
  }
  s += fmt::format("<line x1=\"{}\" x2=\"{}\" y1=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"#333\"/>", f.left,
                   f.left + f.plot_w(), y(0), y(0));
  return s + legend(f, series) + "</svg>";
}

std::string svg_line_chart(const std::vector<double>& xs, const std::vector<Series>& series,
                           const std::string& x_label, const ChartOptions& options) {
  Frame f{.width = static_cast<double>(options.width), .height = static_cast<double>(options.height)};
  const auto range = value_range(series, false);
  const double lo = range.first, hi = range.second;
  double xlo = xs.empty() ? 0 : *std::min_element(xs.begin(), xs.end());
  double xhi = xs.empty() ? 1 : *std::max_element(xs.begin(), xs.end());
  if (xhi - xlo < 1e-12) xhi = xlo + 1;
  auto px = [&](double v) { return f.left + f.plot_w() * (v - xlo) / (xhi - xlo); };
  auto py = [&](double v) { return f.top + f.plot_h() * (1 - (v - lo) / (hi - lo)); };
  std::string s = open_svg(f, options.title) + y_axis(f, lo, hi, options.y_label);
  const double step = nice_step(xhi - xlo, 6);
  for (double v = std::ceil(xlo / step) * step; v <= xhi + 1e-9 * step; v += step) {
    s += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" text-anchor=\"middle\" font-size=\"11\">{:g}</text>",
                     px(v), f.top + f.plot_h() + 14, v);
  }
  s += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" text-anchor=\"middle\" font-size=\"12\">{}</text>",
                   f.left + f.plot_w() / 2, f.top + f.plot_h() + 30, escape_xml(x_label));
  for (std::size_t k = 0; k < series.size(); ++k) {
    std::string points;
    for (std::size_t i = 0; i < xs.size() && i < series[k].values.size(); ++i) {
      if (!std::isfinite(series[k].values[i])) continue;
      points += fmt::format("{:.1f},{:.1f} ", px(xs[i]), py(series[k].values[i]));
    }
    s += fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"2\" points=\"{}\"/>", colour(k), points);
  }
  return s + legend(f, series) + "</svg>";
}

std::string svg_free_map(const std::vector<double>& xs, const std::vector<double>& ys,
                         const std::vector<bool>& free, const std::string& x_label,
                         const std::string& y_label, const ChartOptions& options) {
  Frame f{.width = static_cast<double>(options.width), .height = static_cast<double>(options.height)};
  f.bottom = 50;
  std::string s = open_svg(f, options.title);
  if (xs.empty() || ys.empty() || free.size() != xs.size() * ys.size()) return s + "</svg>";
  const double cw = f.plot_w() / static_cast<double>(xs.size());
  const double ch = f.plot_h() / static_cast<double>(ys.size());
  for (std::size_t j = 0; j < ys.size(); ++j) {
    for (std::size_t i = 0; i < xs.size(); ++i) {
      s += fmt::format("<rect x=\"{:.2f}\" y=\"{:.2f}\" width=\"{:.2f}\" height=\"{:.2f}\" fill=\"{}\"/>",
                       f.left + cw * static_cast<double>(i),
                       f.top + f.plot_h() - ch * static_cast<double>(j + 1), cw + 0.05, ch + 0.05,
                       free[j * xs.size() + i] ? "#7fc97f" : "#e7664c");
    }
  }
  const auto ticks = [&](const std::vector<double>& v, bool horizontal) {
    std::string t;
    const std::size_t every = std::max<std::size_t>(1, v.size() / 6);
    for (std::size_t i = 0; i < v.size(); i += every) {
      if (horizontal) {
        t += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" text-anchor=\"middle\" font-size=\"11\">{:g}</text>",
                         f.left + cw * (static_cast<double>(i) + 0.5), f.top + f.plot_h() + 14, v[i]);
      } else {
        t += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" text-anchor=\"end\" font-size=\"11\">{:g}</text>",
                         f.left - 4, f.top + f.plot_h() - ch * (static_cast<double>(i) + 0.5) + 4, v[i]);
      }
    }
    return t;
  };
  s += ticks(xs, true) + ticks(ys, false);
  s += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" text-anchor=\"middle\" font-size=\"12\">{}</text>",
                   f.left + f.plot_w() / 2, f.top + f.plot_h() + 32, escape_xml(x_label));
  s += fmt::format(
      "<text transform=\"translate(14,{:.1f}) rotate(-90)\" text-anchor=\"middle\" font-size=\"12\">{}</text>",
      f.top + f.plot_h() / 2, escape_xml(y_label));
  s += fmt::format("<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"10\" height=\"10\" fill=\"#7fc97f\"/><text x=\"{:.1f}\" "
                   "y=\"{:.1f}\" font-size=\"11\">free</text><rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"10\" "
                   "height=\"10\" fill=\"#e7664c\"/><text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"11\">impinging</text>",
                   f.width - 150, 8.0, f.width - 136, 17.0, f.width - 90, 8.0, f.width - 76, 17.0);
  return s + "</svg>";
}

}  // namespace orthosim::report
