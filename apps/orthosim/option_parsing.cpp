#include "option_parsing.hpp"

#include <sstream>

#include "orthosim/core/error.hpp"

namespace orthosim::cli {

Eigen::Vector3d parse_xyz(const std::string& text, const std::string& option) {
  std::string t = text;
  for (char& c : t) {
    if (c == ',') c = ' ';
  }
  std::istringstream in(t);
  Eigen::Vector3d v;
  std::string extra;
  if (!(in >> v.x() >> v.y() >> v.z()) || (in >> extra) || !v.allFinite()) {
    throw InputError(option, "expected three numbers x,y,z, got '" + text + "'");
  }
  return v;
}

}  // namespace orthosim::cli
