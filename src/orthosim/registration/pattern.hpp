#pragma once
// Registration point-patterns (§4.2): the points the surgeon is told to digitise, each with an
// optional access-region label (direct, intermediate, lateral; Fig. 4-4). Read from 3D Slicer
// markups JSON (label prefix gives the region: "direct_07") or CSV `name,x,y,z[,region]`.
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace orthosim::registration {

enum class Region { unspecified, direct, intermediate, lateral };

const char* to_string(Region region);
/// "direct" / "intermediate" / "lateral" (also "unspecified"); InputError naming `source`.
Region parse_region(const std::string& text, const std::string& source);
/// The region whose name begins `label` ("direct_07" → direct), or unspecified.
Region region_from_label(const std::string& label);

struct PatternPoint {
  std::string name;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< mm, model coordinates
  Region region = Region::unspecified;
};

struct Pattern {
  std::vector<PatternPoint> points;
  std::string source = "pattern";  ///< file name for messages

  std::vector<Eigen::Vector3d> positions() const;
  /// Number of points per region, in enum order.
  std::size_t count(Region region) const;
};

/// Throws InputError(source, …) when fewer than 3 points are given, or the points are
/// coincident or collinear: a rigid registration from them would be undetermined.
void check_registrable(std::span<const Eigen::Vector3d> points, const std::string& source);

/// Reads .mrk.json or .csv (by extension). InputError naming the file and the defect.
Pattern read_pattern(const std::filesystem::path& path);
/// Parses `name,x,y,z[,region]` CSV (a header line is allowed).
Pattern parse_pattern_csv(const std::string& text, const std::string& source);

/// Writes .mrk.json (labels "<region>_<nn>") or .csv by extension, atomically.
void write_pattern(const std::filesystem::path& path, const Pattern& pattern);

}  // namespace orthosim::registration
