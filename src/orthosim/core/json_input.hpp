#pragma once
// Strict reading of JSON input files (issue 10). nlohmann::json::parse alone has two traps for
// a reader of user files: a number beyond double ("1e400") throws json::out_of_range, not
// json::parse_error, so a reader that catches only parse_error lets it escape as an internal
// error; and a duplicate key ("frames" twice) is silently resolved to the last one, so a typo'd
// or pasted-together file is read as something its author did not write.
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace orthosim {

/// Parses `text` as one JSON document. Throws InputError(source, ...) on a syntax error, a
/// number out of double range, or a key that occurs twice in one object (the message names the
/// key and the object that holds it).
nlohmann::json parse_json_input(std::string_view text, const std::string& source);

}  // namespace orthosim
