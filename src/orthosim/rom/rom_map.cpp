#include "orthosim/rom/rom_map.hpp"

#include <cmath>
#include <fmt/format.h>
#include <sstream>
#include <tbb/parallel_for.h>

#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"

namespace orthosim::rom {

std::vector<double> MapAxis::values() const {
  std::vector<double> v;
  const long n = static_cast<long>(std::floor((hi_deg - lo_deg) / step_deg + 1e-9));
  for (long k = 0; k <= n; ++k) v.push_back(lo_deg + static_cast<double>(k) * step_deg);
  return v;
}

namespace {

bool known_angle(const std::string& n) {
  return n == "flexion" || n == "extension" || n == "abduction" || n == "adduction" ||
         n == "rotation" || n == "ir" || n == "er";
}

// The joint angle a map-axis name moves, and its sign: extension, adduction and er are the
// negatives of flexion, abduction and (internal) rotation.
double& angle_slot(JointAngles& angles, const std::string& name) {
  if (name == "flexion" || name == "extension") return angles.flexion_deg;
  if (name == "abduction" || name == "adduction") return angles.abduction_deg;
  if (name == "rotation" || name == "ir" || name == "er") return angles.rotation_deg;
  throw InputError("--map", "unknown angle '" + name + "'");
}
double angle_sign(const std::string& name) {
  return name == "extension" || name == "adduction" || name == "er" ? -1.0 : 1.0;
}

MapAxis parse_axis(const std::string& text, const std::string& source) {
  std::vector<std::string> parts;
  std::stringstream ss(text);
  std::string part;
  while (std::getline(ss, part, ':')) parts.push_back(part);
  if (parts.size() != 4) {
    throw InputError(source, "'" + text + "' is not ANGLE:lo:hi:step");
  }
  MapAxis axis;
  axis.angle = parts[0];
  if (!known_angle(axis.angle)) {
    throw InputError(source, "unknown angle '" + axis.angle +
                                 "' (expected flexion, extension, abduction, adduction, rotation, er)");
  }
  double* fields[3] = {&axis.lo_deg, &axis.hi_deg, &axis.step_deg};
  for (int i = 0; i < 3; ++i) {
    const std::string& part = parts[static_cast<std::size_t>(i + 1)];
    const auto value = parse_double(skip_leading_space(part), NonFinite::accept_words);
    if (!value) throw InputError(source, "'" + part + "' is not a number");
    *fields[i] = *value;
    if (!std::isfinite(*fields[i])) throw InputError(source, "non-finite value in '" + text + "'");
  }
  if (!(axis.step_deg > 0) || axis.hi_deg < axis.lo_deg) {
    throw InputError(source, "'" + text + "' needs lo <= hi and step > 0");
  }
  if ((axis.hi_deg - axis.lo_deg) / axis.step_deg > 100000) {
    throw InputError(source, "'" + text + "' has too many cells");
  }
  return axis;
}

}  // namespace

std::pair<MapAxis, MapAxis> parse_map_spec(const std::string& spec, const std::string& source) {
  const auto comma = spec.find(',');
  if (comma == std::string::npos) throw InputError(source, "expected A:lo:hi:step,B:lo:hi:step");
  MapAxis a = parse_axis(spec.substr(0, comma), source);
  MapAxis b = parse_axis(spec.substr(comma + 1), source);
  // Each cell sets both angles; two names of one joint angle would leave the first unused.
  JointAngles probe;
  if (&angle_slot(probe, a.angle) == &angle_slot(probe, b.angle)) {
    throw InputError(source, "'" + a.angle + "' and '" + b.angle + "' move the same joint angle; map two different ones");
  }
  return {a, b};
}

void set_angle(JointAngles& angles, const std::string& name, double v) {
  angle_slot(angles, name) = angle_sign(name) * v;
}

std::size_t RomMap::free_count() const {
  std::size_t n = 0;
  for (auto f : free) n += f;
  return n;
}

RomMap compute_rom_map(const JointModel& model, const MapAxis& a, const MapAxis& b,
                       const RomOptions& options, const JointAngles& base) {
  RomMap map;
  map.a = a;
  map.b = b;
  map.a_values = a.values();
  map.b_values = b.values();
  const std::size_t nb = map.b_values.size();
  map.free.assign(map.a_values.size() * nb, 0);
  collision::CollisionRequest req;
  req.mode = options.mode;
  req.touching_threshold_mm = options.search.threshold_mm;
  req.exclude_articular_pairs = !options.include_articular;
  req.stop_at_first = true;
  // Each cell writes only its own slot: the same map for any thread count.
  tbb::parallel_for(std::size_t{0}, map.free.size(), [&](std::size_t k) {
    JointAngles angles = base;
    set_angle(angles, a.angle, map.a_values[k / nb]);
    set_angle(angles, b.angle, map.b_values[k % nb]);
    map.free[k] = model.evaluator->evaluate(model.frames.pelvis_from_femur(angles), req).impinging ? 0 : 1;
  });
  return map;
}

std::string rom_map_csv(const RomMap& map) {
  std::string out = fmt::format("{}_deg,{}_deg,free\n", map.a.angle, map.b.angle);
  const std::size_t nb = map.b_values.size();
  for (std::size_t k = 0; k < map.free.size(); ++k) {
    out += fmt::format("{:g},{:g},{}\n", map.a_values[k / nb], map.b_values[k % nb], int(map.free[k]));
  }
  return out;
}

std::string rom_map_svg(const RomMap& map, const std::string& title) {
  const std::size_t na = map.a_values.size(), nb = map.b_values.size();
  // a along x, b along y (upwards); fixed plot size whatever the grid.
  const double left = 70, top = 40, width = 480, height = 480;
  const double cw = width / static_cast<double>(std::max<std::size_t>(na, 1));
  const double ch = height / static_cast<double>(std::max<std::size_t>(nb, 1));
  std::string s = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" font-family=\"sans-serif\" "
      "font-size=\"12\">\n<title>{}</title>\n<text x=\"{}\" y=\"20\" font-size=\"14\">{}</text>\n",
      left + width + 150, top + height + 60, title, left, title);
  for (std::size_t i = 0; i < na; ++i) {
    for (std::size_t j = 0; j < nb; ++j) {
      const bool f = map.free[i * nb + j] != 0;
      s += fmt::format("<rect x=\"{:.2f}\" y=\"{:.2f}\" width=\"{:.2f}\" height=\"{:.2f}\" fill=\"{}\"/>\n",
                       left + static_cast<double>(i) * cw,
                       top + height - static_cast<double>(j + 1) * ch, cw + 0.05, ch + 0.05,
                       f ? "#6cbf6c" : "#d9534f");
    }
  }
  s += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"black\"/>\n",
                   left, top, width, height);
  auto label = [](double v) { return fmt::format("{:g}", v); };
  if (na > 0) {
    s += fmt::format("<text x=\"{}\" y=\"{}\">{}</text>\n", left, top + height + 16, label(map.a_values.front()));
    s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\n", left + width,
                     top + height + 16, label(map.a_values.back()));
  }
  if (nb > 0) {
    s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\n", left - 6, top + height,
                     label(map.b_values.front()));
    s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\n", left - 6, top + 12,
                     label(map.b_values.back()));
  }
  s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{} (deg)</text>\n", left + width / 2,
                   top + height + 36, map.a.angle);
  s += fmt::format("<text x=\"20\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 20 {})\">{} (deg)</text>\n",
                   top + height / 2, top + height / 2, map.b.angle);
  s += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"14\" height=\"14\" fill=\"#6cbf6c\"/><text x=\"{}\" y=\"{}\">free</text>\n",
                   left + width + 20, top, left + width + 40, top + 12);
  s += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"14\" height=\"14\" fill=\"#d9534f\"/><text x=\"{}\" y=\"{}\">impinging</text>\n",
                   left + width + 20, top + 22, left + width + 40, top + 34);
  s += fmt::format("<text x=\"{}\" y=\"{}\">{} of {} free</text>\n</svg>\n", left + width + 20, top + 56,
                   map.free_count(), map.free.size());
  return s;
}

}  // namespace orthosim::rom
