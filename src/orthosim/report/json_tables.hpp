#pragma once
// Generic rendering of command outputs: any JSON document becomes readable tables, so that
// `orthosim report DIR` shows every output even where no dedicated section exists.
#include <string>

#include <nlohmann/json.hpp>

namespace orthosim::report {

/// A number as the report shows it: up to 4 significant decimals, integers as integers.
std::string format_number(double value);

/// Scalars (and arrays of up to 4 numbers) of `doc`, flattened to dotted keys up to `depth`
/// levels, as a two-column key/value table; arrays of objects become their own tables.
std::string json_to_html(const nlohmann::json& doc, int depth = 3);

/// Table of an array of objects: one row per element, one column per scalar key (union of keys
/// in first-seen order). Empty string when `array` is not an array of objects.
std::string json_array_table(const nlohmann::json& array, const std::string& id = "");

}  // namespace orthosim::report
