#include "orthosim/core/json_input.hpp"

#include <set>
#include <vector>

#include "orthosim/core/error.hpp"

namespace orthosim {

nlohmann::json parse_json_input(std::string_view text, const std::string& source) {
  using nlohmann::json;
  // The parser callback sees every object and array open and close and every key, in document
  // order: a stack of the keys seen in each open object finds duplicates in one pass.
  struct Level {
    bool object = false;
    std::set<std::string> keys;
    std::string last_key;
  };
  std::vector<Level> open;
  auto where = [&open]() {
    std::string path;
    for (std::size_t i = 0; i + 1 < open.size(); ++i) {
      if (open[i].object) path += (path.empty() ? "" : ".") + open[i].last_key;
      else path += "[]";
    }
    return path.empty() ? std::string("the top-level object") : "\"" + path + "\"";
  };
  const json::parser_callback_t check = [&](int, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start: open.push_back({true, {}, {}}); break;
      case json::parse_event_t::array_start: open.push_back({false, {}, {}}); break;
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        if (!open.empty()) open.pop_back();
        break;
      case json::parse_event_t::key: {
        Level& top = open.back();
        std::string key = parsed.get<std::string>();
        if (!top.keys.insert(key).second) {
          throw InputError(source, "duplicate key \"" + key + "\" in " + where());
        }
        top.last_key = std::move(key);
        break;
      }
      case json::parse_event_t::value: break;
    }
    return true;
  };
  try {
    return json::parse(text.begin(), text.end(), check);
  } catch (const json::exception& e) {
    // parse_error, and out_of_range (406) for a number beyond double.
    throw InputError(source, std::string("not valid JSON: ") + e.what());
  }
}

}  // namespace orthosim
