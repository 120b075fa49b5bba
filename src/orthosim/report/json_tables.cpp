#include "orthosim/report/json_tables.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "orthosim/report/html.hpp"
#include "orthosim/report/svg.hpp"

namespace orthosim::report {
namespace {

bool is_small_number_array(const nlohmann::json& v) {
  return v.is_array() && !v.empty() && v.size() <= 4 &&
         std::all_of(v.begin(), v.end(), [](const auto& x) { return x.is_number(); });
}

std::string scalar_text(const nlohmann::json& v) {
  if (v.is_boolean()) return v.get<bool>() ? "yes" : "no";
  if (v.is_number_integer()) return std::to_string(v.get<long long>());
  if (v.is_number()) return format_number(v.get<double>());
  if (v.is_string()) return v.get<std::string>();
  if (v.is_null()) return "—";
  if (is_small_number_array(v)) {
    std::string s = "(";
    for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + format_number(v[i].get<double>());
    return s + ")";
  }
  return "";
}

bool is_scalar_like(const nlohmann::json& v) { return v.is_primitive() || is_small_number_array(v); }

void flatten(const nlohmann::json& v, const std::string& prefix, int depth,
             std::vector<std::vector<std::string>>& rows, std::vector<std::pair<std::string, const nlohmann::json*>>& arrays) {
  for (auto it = v.begin(); it != v.end(); ++it) {
    const std::string key = prefix.empty() ? it.key() : prefix + "." + it.key();
    const auto& value = it.value();
    if (is_scalar_like(value)) {
      rows.push_back({key, scalar_text(value)});
    } else if (value.is_object() && depth > 1) {
      flatten(value, key, depth - 1, rows, arrays);
    } else if (value.is_array() && !value.empty() && value.front().is_object()) {
      arrays.emplace_back(key, &value);
    }
  }
}

}  // namespace

std::string format_number(double value) {
  if (!std::isfinite(value)) return std::isnan(value) ? "—" : (value > 0 ? "∞" : "−∞");
  if (value == std::floor(value) && std::abs(value) < 1e15) return fmt::format("{:.0f}", value);
  const double a = std::abs(value);
  if (a >= 100) return fmt::format("{:.1f}", value);
  if (a >= 1) return fmt::format("{:.2f}", value);
  if (a >= 0.01) return fmt::format("{:.3f}", value);
  return fmt::format("{:.3g}", value);
}

std::string json_array_table(const nlohmann::json& array, const std::string& id) {
  if (!array.is_array() || array.empty()) return "";
  std::vector<std::string> keys;
  for (const auto& item : array) {
    if (!item.is_object()) return "";
    for (auto it = item.begin(); it != item.end(); ++it) {
      if (is_scalar_like(it.value()) && std::find(keys.begin(), keys.end(), it.key()) == keys.end()) {
        keys.push_back(it.key());
      }
    }
  }
  std::vector<std::vector<std::string>> rows;
  for (const auto& item : array) {
    std::vector<std::string> row;
    for (const auto& k : keys) row.push_back(item.contains(k) ? scalar_text(item[k]) : "");
    rows.push_back(std::move(row));
  }
  return html_table(keys, rows, id);
}

std::string json_to_html(const nlohmann::json& doc, int depth) {
  if (!doc.is_object()) return html_paragraph(doc.dump());
  std::vector<std::vector<std::string>> rows;
  std::vector<std::pair<std::string, const nlohmann::json*>> arrays;
  flatten(doc, "", depth, rows, arrays);
  std::string html = rows.empty() ? "" : html_table({"key", "value"}, rows);
  for (const auto& [key, array] : arrays) {
    html += "<h3>" + escape_xml(key) + "</h3>" + json_array_table(*array);
  }
  return html;
}

}  // namespace orthosim::report
