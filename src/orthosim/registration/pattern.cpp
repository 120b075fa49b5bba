#include "orthosim/registration/pattern.hpp"

#include <sstream>

#include <fmt/format.h>

#include <Eigen/Eigenvalues>

#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"

namespace orthosim::registration {

const char* to_string(Region region) {
  switch (region) {
    case Region::direct: return "direct";
    case Region::intermediate: return "intermediate";
    case Region::lateral: return "lateral";
    case Region::unspecified: return "unspecified";
  }
  return "unspecified";
}

Region parse_region(const std::string& text, const std::string& source) {
  for (Region r : {Region::direct, Region::intermediate, Region::lateral, Region::unspecified}) {
    if (text == to_string(r)) return r;
  }
  throw InputError(source, "unknown region '" + text + "' (expected direct, intermediate or lateral)");
}

Region region_from_label(const std::string& label) {
  for (Region r : {Region::direct, Region::intermediate, Region::lateral}) {
    const std::string name = to_string(r);
    if (label.rfind(name, 0) == 0) return r;
  }
  return Region::unspecified;
}

std::vector<Eigen::Vector3d> Pattern::positions() const {
  std::vector<Eigen::Vector3d> out;
  out.reserve(points.size());
  for (const auto& p : points) out.push_back(p.position);
  return out;
}

std::size_t Pattern::count(Region region) const {
  std::size_t n = 0;
  for (const auto& p : points) n += p.region == region ? 1 : 0;
  return n;
}

void check_registrable(std::span<const Eigen::Vector3d> points, const std::string& source) {
  if (points.size() < 3) {
    throw InputError(source, "a registration pattern needs at least 3 points, got " +
                                 std::to_string(points.size()));
  }
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : points) c += p;
  c /= static_cast<double>(points.size());
  Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
  for (const auto& p : points) s += (p - c) * (p - c).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(s);
  const Eigen::Vector3d ev = eig.eigenvalues();  // ascending
  const double scale2 = 1.0 + c.squaredNorm();
  if (!(ev(2) > 1e-18 * scale2 * static_cast<double>(points.size()))) {
    throw InputError(source, "the pattern's points are all coincident");
  }
  // Spread across the line below 1 µm: the rotation about that line is undetermined.
  if (!(ev(1) > 1e-12 * static_cast<double>(points.size()) && ev(1) > 1e-14 * ev(2))) {
    throw InputError(source, "the pattern's points are collinear (rotation about their line is undetermined)");
  }
}

Pattern parse_pattern_csv(const std::string& text, const std::string& source) {
  Pattern pattern;
  pattern.source = source;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t,") == std::string::npos || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) {
      const auto b = cell.find_first_not_of(" \t");
      const auto e = cell.find_last_not_of(" \t");
      cells.push_back(b == std::string::npos ? "" : cell.substr(b, e - b + 1));
    }
    auto is_number = [](const std::string& s, double& v) {
      const auto parsed = parse_double(s, NonFinite::accept_words);  // non-finite: refused below, by name
      if (parsed) v = *parsed;
      return parsed.has_value();
    };
    double x = 0, y = 0, z = 0;
    if (cells.size() < 4 || !is_number(cells[1], x) || !is_number(cells[2], y) || !is_number(cells[3], z)) {
      if (number == 1 && pattern.points.empty()) continue;  // header
      throw InputError(source, "line " + std::to_string(number) + ": expected name,x,y,z[,region]");
    }
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) {
      throw InputError(source, "line " + std::to_string(number) + ": non-finite coordinate");
    }
    PatternPoint p;
    p.name = cells[0];
    p.position = {x, y, z};
    p.region = cells.size() >= 5 && !cells[4].empty()
                   ? parse_region(cells[4], source + ": line " + std::to_string(number))
                   : region_from_label(p.name);
    pattern.points.push_back(p);
  }
  if (pattern.points.empty()) throw InputError(source, "no pattern points");
  return pattern;
}

Pattern read_pattern(const std::filesystem::path& path) {
  const std::string name = path.string();
  const std::string text = read_file(path);
  if (text.empty()) throw InputError(name, "file is empty");
  if (name.size() >= 5 && name.substr(name.size() - 5) == ".json") {
    const anatomy::Landmarks l = anatomy::parse_markups_json(text, name);
    Pattern pattern;
    pattern.source = name;
    for (const auto& lm : l.all()) pattern.points.push_back({lm.name, lm.position_mm, region_from_label(lm.name)});
    if (pattern.points.empty()) throw InputError(name, "no pattern points");
    return pattern;
  }
  return parse_pattern_csv(text, name);
}

void write_pattern(const std::filesystem::path& path, const Pattern& pattern) {
  const std::string name = path.string();
  if (name.size() >= 5 && name.substr(name.size() - 5) == ".json") {
    anatomy::Landmarks l;
    for (const auto& p : pattern.points) l.add(p.name, p.position, name);
    anatomy::write_markups_json(path, l);
    return;
  }
  // Shortest round-trip decimals: a pattern read back is the pattern written, to the bit.
  std::string out = "name,x,y,z,region\n";
  for (const auto& p : pattern.points) {
    out += fmt::format("{},{},{},{},{}\n", p.name, p.position.x(), p.position.y(), p.position.z(), to_string(p.region));
  }
  write_text_atomically(path, out);
}

}  // namespace orthosim::registration
