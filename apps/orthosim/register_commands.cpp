// `orthosim register simulate|study|pattern`: the registration point-pattern simulator of
// chapter 4 (§4.2): region-labelled patterns on the proximal femur, the Monte-Carlo ICP
// simulation with Table 4-1's perturbations, and the study grid behind Figs. 4-7 to 4-18.
#include <algorithm>
#include <cmath>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <string>

#include <fmt/format.h>

#include "command.hpp"
#include "orthosim/anatomy/femur_frame.hpp"
#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/anatomy/pelvic_frame.hpp"
#include "orthosim/anatomy/side.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/core/parse_number.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/core/units.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/weld.hpp"
#include "orthosim/registration/femur_regions.hpp"
#include "orthosim/registration/pattern.hpp"
#include "orthosim/registration/simulation.hpp"
#include "orthosim/registration/study.hpp"
#include "orthosim/report/svg.hpp"
#include "orthosim/spatial/point_mesh_query.hpp"
#include "orthosim/phantom/hip_phantom.hpp"

namespace orthosim::cli {
namespace {

namespace fs = std::filesystem;
using registration::ProximalFemur;
using registration::Region;

nlohmann::json registration_vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// How a model file's anatomy is read (the options of `anatomy alpha`, and a study's keys).
struct FemurArgs {
  std::string landmarks, side, left_axis, femoral_frame, units = "mm";
};

void add_femur_options(CLI::App* cmd, FemurArgs& a) {
  cmd->add_option("--landmarks", a.landmarks,
                  "landmarks with FHC (default: landmarks.mrk.json or landmarks.csv beside the model); FE_MED and "
                  "FE_LAT give the epicondylar femoral frame, else it comes from the proximal shaft and neck axes");
  cmd->add_option("--side", a.side,
                  "left | right (default: from the pelvic landmarks, else from the femoral neck along the file's "
                  "left-right axis)");
  cmd->add_option("--left-axis", a.left_axis, "the patient's left in the file's coordinates (+x, -y, lps, ras, a,b,c)");
  cmd->add_option("--femoral-frame", a.femoral_frame, "epicondyles | shaft (default: epicondyles when given)");
  cmd->add_option("--units", a.units, "length unit of the model and its landmarks: mm or m")->capture_default_str();
}

// The femur as the simulator sees it: the mesh and landmarks in the simulation frame (§4.2: x
// lateral, y posterior, z superior at the femoral head centre; femur_regions.hpp), and what the
// outputs say about how that frame was made.
struct RegisterModel {
  std::string name;
  mesh::TriangleMesh model_mesh;  ///< the model's own coordinates (mm): for the deprecated roi_z
  registration::RegistrationFemur reg;
  ProximalFemur model_femur;      ///< model coordinates
  std::string side_reason, frame_method, frame_description;
  std::optional<double> version_deg, neck_shaft_angle_deg;
  std::optional<anatomy::HeadSphere> head_fit;  ///< measured (a model file), not the phantom's truth
  std::vector<std::string> notes;
  nlohmann::json inputs = nlohmann::json::array();
};

// "builtin:femur" (optionally "builtin:femur:FACETS") is the phantom femur of `orthosim phantom
// hip` with its true head centre, radius and neck axis, and its epicondylar femoral frame from
// its FE_MED/FE_LAT landmarks (the kind of frame a real femur with epicondyles gets). A path is
// read as a mesh (in --units) and its landmarks come from --landmarks or landmarks.mrk.json /
// landmarks.csv beside it; anatomy::analyse_femur gives the head, neck, side and femoral frame.
RegisterModel load_register_model(const std::string& spec, const FemurArgs& args,
                                  const std::string& options_source = "--landmarks/--side/--left-axis/--femoral-frame/--units") {
  RegisterModel m;
  m.name = spec;
  Eigen::Isometry3d model_from_femoral = Eigen::Isometry3d::Identity();
  anatomy::Side side = anatomy::Side::left;
  if (spec.rfind("builtin:", 0) == 0) {
    const std::string rest = spec.substr(8);
    if (rest.rfind("femur", 0) != 0) throw InputError(spec, "unknown built-in model (expected builtin:femur)");
    if (!args.landmarks.empty() || !args.side.empty() || !args.left_axis.empty() || !args.femoral_frame.empty() ||
        args.units != "mm") {
      throw InputError(options_source, "builtin:femur is a left phantom femur in mm with its own landmarks; these "
                                       "options are for a model file");
    }
    phantom::HipPhantomParameters p;
    if (rest.size() > 5) {
      if (rest[5] != ':') throw InputError(spec, "expected builtin:femur or builtin:femur:FACETS");
      const auto facets = parse_integer(rest.substr(6));
      if (!facets || *facets < 0) throw InputError(spec, "facet count is not a number");
      p = phantom::low_resolution(p, static_cast<std::size_t>(*facets));
    }
    const phantom::HipPhantom ph = phantom::make_hip_phantom(p, phantom::PhantomBones::kFemurOnly);
    side = p.side;
    anatomy::FemoralFrameInput fi;
    fi.method = anatomy::FemoralFrameMethod::epicondyles;
    anatomy::Landmarks lm = ph.landmarks;
    lm.set_source(spec);
    const Eigen::Vector3d fhc = lm.at("FHC");
    const anatomy::FemoralAxes axes = anatomy::femoral_axes(lm, fhc, side, nullptr, nullptr, fi);
    model_from_femoral.linear() = axes.axes;
    model_from_femoral.translation() = fhc;
    m.model_femur.head_centre = ph.truth.head_centre_mm;
    m.model_femur.head_radius = ph.truth.head_radius_mm;
    m.model_femur.neck_axis = ph.truth.neck_axis.normalized();
    m.model_femur.superior = axes.superior();
    m.model_femur.lateral = axes.lateral();
    m.model_femur.anterior = axes.anterior(side);
    m.side_reason = "the phantom is a " + anatomy::to_string(side) + " hip";
    m.frame_method = anatomy::to_string(axes.method);
    m.frame_description = axes.description;
    m.model_mesh = ph.femur;
    m.inputs.push_back({{"model", spec}, {"phantom", phantom::describe_parameters(p)}});
  } else {
    const LengthUnit unit = parse_length_unit(args.units, "--units");
    m.model_mesh = mesh::read_mesh(spec, unit);
    // An STL is a triangle soup: shared vertices give the region rules area-weighted normals
    // and the pattern one candidate per surface point.
    (void)mesh::weld(m.model_mesh, 0.0);
    const mesh::ScaleFinding scale = mesh::bone_scale_finding(m.model_mesh, unit);
    if (scale.implausible) throw InputError(spec, scale.message);
    if (!scale.message.empty()) m.notes.push_back(spec + ": " + scale.message);
    m.inputs.push_back(describe_input(spec));
    fs::path lp = args.landmarks;
    if (lp.empty()) {
      for (const char* name : {"landmarks.mrk.json", "landmarks.csv"}) {
        const fs::path candidate = fs::path(spec).parent_path() / name;
        if (fs::exists(candidate)) {
          lp = candidate;
          break;
        }
      }
    }
    if (lp.empty()) {
      throw InputError(spec, "no landmarks (pass --landmarks with FHC): the access regions and the frame the "
                             "registration errors are expressed in (the femoral frame at the femoral head centre) "
                             "come from the femur's anatomy");
    }
    anatomy::LandmarkReadNotes read_notes;
    anatomy::Landmarks lm = anatomy::read_landmarks(lp, &read_notes);
    lm.set_source(lp.string());
    if (unit != LengthUnit::millimetre) lm.scale(to_mm_factor(unit));
    for (const auto& n : read_notes.notes) m.notes.push_back(n);
    m.inputs.push_back(describe_input(lp));
    anatomy::FemurAnatomyInput fin;
    if (!args.side.empty()) fin.side = anatomy::parse_side(args.side, "--side");
    if (!args.left_axis.empty()) {
      fin.left_axis = anatomy::parse_left_axis(args.left_axis, "--left-axis");
      fin.left_axis_source = "--left-axis " + args.left_axis;
    }
    if (!args.femoral_frame.empty()) {
      fin.method = anatomy::parse_femoral_frame_method(args.femoral_frame, "--femoral-frame");
    }
    fin.source = spec;
    const anatomy::FemurAnatomy fa = anatomy::analyse_femur(m.model_mesh, lm, fin);
    for (const auto& w : fa.head_neck.warnings) m.notes.push_back(spec + ": " + w);
    // The frame's own notes speak of range of motion; what a frame without epicondyles means
    // for registration is said here instead.
    for (const auto& n : fa.notes) {
      if (std::find(fa.axes.notes.begin(), fa.axes.notes.end(), n) == fa.axes.notes.end()) m.notes.push_back(n);
    }
    if (fa.axes.method == anatomy::FemoralFrameMethod::shaft) {
      m.notes.push_back("no epicondyles: the femoral frame comes from the proximal shaft and neck axes (the neck lies "
                        "in its x-z plane), so the clock face around the neck and the regions follow the neck; the "
                        "error components along x and y are turned by the femoral version (typically 10-15 deg) "
                        "about z against an epicondylar frame's (the 2SD over all axes and the TRE are not)");
    }
    m.model_femur = registration::proximal_femur(fa);
    side = fa.side;
    model_from_femoral = fa.femur_from_femoral_frame();
    m.side_reason = fa.side_reason;
    m.frame_method = anatomy::to_string(fa.axes.method);
    m.frame_description = fa.axes.description;
    m.version_deg = fa.axes.version_deg;
    m.neck_shaft_angle_deg = fa.axes.neck_shaft_angle_deg;
    m.head_fit = fa.head_neck.head;
    const double r = m.model_femur.head_radius;
    if (r < 15.0 || r > 35.0) {
      m.notes.push_back(fmt::format("{}: a femoral head of radius {:.3g} mm is outside 15-35 mm (an adult's): check "
                                    "--units and the FHC landmark",
                                    spec, r));
    }
  }
  m.reg = registration::make_registration_femur(m.model_mesh, m.model_femur, model_from_femoral, side);
  return m;
}

std::vector<Region> parse_region_list(const std::string& text) {
  std::vector<Region> out;
  std::stringstream s(text);
  std::string item;
  while (std::getline(s, item, ',')) out.push_back(registration::parse_region(item, "--regions"));
  if (out.empty()) throw InputError("--regions", "no region given");
  return out;
}

std::string clock_of_degrees(double psi_deg) {
  return phantom::format_clock(std::fmod(psi_deg / 30.0 + 24.0, 12.0));
}

nlohmann::json femoral_axes_json(const RegisterModel& m) {
  const registration::SimulationFrame& fr = m.reg.frame;
  const Eigen::Matrix3d a = fr.model_from_femoral.linear();
  nlohmann::json rows = nlohmann::json::array();
  const Eigen::Matrix4d t = fr.model_from_femoral.matrix();
  for (int i = 0; i < 4; ++i) rows.push_back({t(i, 0), t(i, 1), t(i, 2), t(i, 3)});
  return {{"method", m.frame_method},
          {"description", m.frame_description},
          {"origin_mm", registration_vec(fr.model_from_femoral.translation())},
          {"x_lateral", registration_vec(a.col(0))},
          {"y", registration_vec(a.col(1))},
          {"y_is", fr.femoral_y_name()},
          {"z_superior", registration_vec(a.col(2))},
          {"model_from_femoral_frame", rows},
          {"version_deg", m.version_deg ? nlohmann::json(*m.version_deg) : nlohmann::json(nullptr)},
          {"neck_shaft_angle_deg",
           m.neck_shaft_angle_deg ? nlohmann::json(*m.neck_shaft_angle_deg) : nlohmann::json(nullptr)}};
}

nlohmann::json femur_json(const RegisterModel& m) {
  const ProximalFemur& f = m.model_femur;
  nlohmann::json j = {{"side", anatomy::to_string(m.reg.frame.side)},
                      {"side_source", m.side_reason},
                      {"head_centre_mm", registration_vec(f.head_centre)},
                      {"head_radius_mm", f.head_radius},
                      {"neck_axis", registration_vec(f.neck_axis)},
                      {"superior", registration_vec(f.superior)},
                      {"lateral", registration_vec(f.lateral)},
                      {"anterior", registration_vec(f.anterior)},
                      {"femoral_frame", femoral_axes_json(m)},
                      {"clock_convention", "12 superior, 3 anterior (both sides), around the neck axis"}};
  if (m.head_fit) {
    j["head_fit"] = {{"rms_mm", m.head_fit->rms_mm},
                     {"max_outward_mm", m.head_fit->max_outward_mm},
                     {"max_inward_mm", m.head_fit->max_inward_mm},
                     {"inliers", m.head_fit->inliers}};
  } else {
    j["head_source"] = "phantom truth";
  }
  return j;
}

// Where and in which frame the outputs' errors are expressed.
nlohmann::json error_frame_json(const RegisterModel& m) {
  const registration::SimulationFrame& fr = m.reg.frame;
  const std::string y = fr.femoral_y_name();
  return {{"origin", "femoral head centre (FHC, the femoral frame's origin)"},
          {"origin_mm", registration_vec(fr.model_from_femoral.translation())},
          {"axes", "femoral frame (" + m.frame_method + "): x lateral, y " + y + ", z superior (" +
                       anatomy::to_string(fr.side) + " femur)"},
          {"translation", "displacement of the femoral head centre by the registration error, along the femoral "
                          "frame's x, y, z (mm)"},
          {"rotation", "Euler XYZ angles of the error rotation in the femoral frame, R = Rx·Ry·Rz (appendix A), "
                       "degrees"},
          {"tre", "distance each named target moves under the registration error (mm)"},
          {"simulation_frame",
           "§4.2's frame: x lateral, y posterior, z superior, origin at the FHC (a right femur is simulated as its "
           "mirror image); Table 4-1 perturbs along its x and y and about its z through the points' centroid"}};
}

// The triangles of the region of interest: `roi` along the femoral long axis from the head
// centre (the simulation frame's z), or the deprecated `roi_z` along the model file's z.
// `roi_name` and `roi_z_name` are the option or key names ("--roi"), `where` what errors name.
std::vector<std::int32_t> select_roi(const RegisterModel& m, const std::optional<std::pair<double, double>>& roi,
                                     const std::optional<std::pair<double, double>>& roi_z, const std::string& roi_name,
                                     const std::string& roi_z_name, const std::string& where, nlohmann::json& info,
                                     std::vector<std::string>& notes) {
  if (roi && roi_z) throw InputError(where, "give " + roi_name + " or the deprecated " + roi_z_name + ", not both");
  if (!roi && !roi_z) {
    info = {{"triangles", m.reg.mesh.triangle_count()}, {"along", "the whole model"}};
    return {};
  }
  std::vector<std::int32_t> tris;
  if (roi) {
    tris = registration::roi_triangles(m.reg.mesh, roi->first, roi->second);
    info = {{"roi_mm", {roi->first, roi->second}},
            {"along", "femoral long axis (the femoral frame's z) from the femoral head centre"}};
  } else {
    tris = registration::roi_triangles(m.model_mesh, roi_z->first, roi_z->second);
    info = {{"roi_z_mm", {roi_z->first, roi_z->second}}, {"along", "the model file's z axis (deprecated)"}};
    const Eigen::Vector3d z = m.reg.frame.model_from_femoral.linear().col(2);
    const double angle = rad_to_deg(std::acos(std::clamp(z.z(), -1.0, 1.0)));
    const double h = m.reg.frame.model_from_femoral.translation().z();
    std::string hint = angle < 10.0 ? fmt::format("; with the femoral long axis {:.1f} deg from the file's z, about "
                                                  "the same region is {} [{:.4g}, {:.4g}]",
                                                  angle, roi_name, roi_z->first - h, roi_z->second - h)
                                    : fmt::format("; the femoral long axis is {:.0f} deg from the file's z", angle);
    notes.push_back(roi_z_name + " is along the model file's z axis and deprecated: use " + roi_name +
                    " (mm along the femoral long axis from the femoral head centre)" + hint);
  }
  if (tris.empty()) {
    throw InputError(where, (roi ? roi_name : roi_z_name) + ": the region of interest holds no triangle of " + m.name);
  }
  info["triangles"] = tris.size();
  return tris;
}

std::unique_ptr<spatial::PointMeshQuery> make_surface(const RegisterModel& m, const std::vector<std::int32_t>& tris) {
  return std::make_unique<spatial::PointMeshQuery>(m.reg.mesh, tris, spatial::PointMeshQueryOptions{}, m.name);
}

// Points of a pattern or landmark file (mm, model coordinates) in the simulation frame.
std::vector<Eigen::Vector3d> points_to_simulation(const RegisterModel& m, const std::vector<Eigen::Vector3d>& points) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(points.size());
  for (const auto& p : points) out.push_back(m.reg.frame.to_simulation(p));
  return out;
}

registration::Pattern pattern_to_simulation(const RegisterModel& m, registration::Pattern p) {
  for (auto& q : p.points) q.position = m.reg.frame.to_simulation(q.position);
  return p;
}

registration::Pattern pattern_to_model(const RegisterModel& m, registration::Pattern p) {
  for (auto& q : p.points) q.position = m.reg.frame.to_model(q.position);
  return p;
}

// The pattern's points per region and where each region lies: its centroid in the femoral
// frame (mm from the head centre), its clock position around the neck and its distance along it.
nlohmann::json pattern_json(const RegisterModel& m, const registration::Pattern& sim_pattern) {
  nlohmann::json regions = nlohmann::json::object();
  for (Region r : {Region::direct, Region::intermediate, Region::lateral, Region::unspecified}) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    std::size_t n = 0;
    for (const auto& p : sim_pattern.points) {
      if (p.region == r) {
        c += p.position;
        ++n;
      }
    }
    if (n == 0) continue;
    c /= static_cast<double>(n);
    regions[registration::to_string(r)] = {{"points", n},
                                           {"centroid_femoral_mm", registration_vec(m.reg.frame.to_femoral(c))},
                                           {"centroid_clock", clock_of_degrees(m.reg.femur.clock_deg(c))},
                                           {"centroid_clock_deg", m.reg.femur.clock_deg(c)},
                                           {"centroid_neck_distance_mm", m.reg.femur.neck_distance(c)}};
  }
  return {{"points", sim_pattern.points.size()},
          {"direct", sim_pattern.count(Region::direct)},
          {"intermediate", sim_pattern.count(Region::intermediate)},
          {"lateral", sim_pattern.count(Region::lateral)},
          {"regions", regions}};
}

struct RegistrationTargets {
  std::vector<Eigen::Vector3d> points;  ///< simulation frame
  std::vector<std::string> names;
  nlohmann::json info;
};

RegistrationTargets load_targets(const std::optional<fs::path>& path, const RegisterModel& m,
                                 const spatial::PointMeshQuery& surface) {
  RegistrationTargets t;
  if (path) {
    const registration::Pattern p = registration::read_pattern(*path);
    for (std::size_t k = 0; k < p.points.size(); ++k) {
      t.points.push_back(m.reg.frame.to_simulation(p.points[k].position));
      t.names.push_back(p.points[k].name.empty() ? "target " + std::to_string(k + 1) : p.points[k].name);
    }
    t.info = {{"source", path->string()}};
  } else {
    t.points = registration::default_targets(surface, m.reg.femur);
    t.names = registration::default_target_names();
    t.info = {{"source", "default: the head-neck junction (40 deg from the neck axis) at 12:00, 1:30 and 3:00"}};
  }
  nlohmann::json pts = nlohmann::json::array();
  for (std::size_t k = 0; k < t.points.size(); ++k) {
    pts.push_back({{"name", t.names[k]},
                   {"position_mm", registration_vec(m.reg.frame.to_model(t.points[k]))},
                   {"femoral_mm", registration_vec(m.reg.frame.to_femoral(t.points[k]))},
                   {"clock", clock_of_degrees(m.reg.femur.clock_deg(t.points[k]))}});
  }
  t.info["points"] = pts;
  return t;
}

void print_notes(const std::vector<std::string>& notes) {
  for (const auto& n : notes) std::cerr << "orthosim: note: " << n << "\n";
}

std::string frame_line(const RegisterModel& m) {
  return fmt::format("femur: {} ({}); femoral frame: {}\nerrors at the femoral head centre in the femoral frame (x "
                     "lateral, y {}, z superior), Euler XYZ R = Rx·Ry·Rz\n",
                     anatomy::to_string(m.reg.frame.side), m.side_reason, m.frame_description,
                     m.reg.frame.femoral_y_name());
}

// ---------------------------------------------------------------- register pattern
void add_pattern(CLI::App& group) {
  auto* cmd = group.add_subcommand("pattern", "Generate a region-labelled registration point-pattern on a femur");
  auto model = std::make_shared<std::string>("builtin:femur");
  auto femur = std::make_shared<FemurArgs>();
  auto regions = std::make_shared<std::string>("direct,intermediate,lateral");
  auto points = std::make_shared<int>(40);
  auto seed = std::make_shared<std::uint64_t>(1);
  auto out = std::make_shared<std::string>();
  auto json_out = std::make_shared<std::string>();
  cmd->add_option("--model", *model, "femur mesh or builtin:femur")->capture_default_str();
  add_femur_options(cmd, *femur);
  cmd->add_option("--regions", *regions, "comma-separated: direct, intermediate, lateral")->capture_default_str();
  cmd->add_option("--points", *points, "number of points")->capture_default_str();
  cmd->add_option("--seed", *seed, "seed of the farthest-point start")->capture_default_str();
  cmd->add_option("--out", *out, "pattern file (.csv or .mrk.json; mm, model coordinates)")->required();
  cmd->add_option("--json", *json_out, "also write where each region lies (femoral frame) and the frame to this JSON");
  cmd->callback([=]() {
    const auto list = parse_region_list(*regions);
    const RegisterModel m = load_register_model(*model, *femur);
    print_notes(m.notes);
    const auto sim = registration::generate_pattern(m.reg.mesh, m.reg.femur, list, *points, *seed, {}, m.name);
    registration::Pattern pattern = pattern_to_model(m, sim);
    pattern.source = *out;
    registration::write_pattern(*out, pattern);
    const nlohmann::json where = pattern_json(m, sim);
    if (!json_out->empty()) {
      nlohmann::json doc = make_output_document("orthosim.register_pattern/1");
      doc["inputs"] = m.inputs;
      doc["seed"] = *seed;
      doc["parameters"] = {{"regions", *regions}, {"points", *points}};
      doc["femur"] = femur_json(m);
      doc["pattern"] = where;
      doc["pattern_file"] = *out;
      doc["notes"] = m.notes;
      write_json_atomically(*json_out, doc);
    }
    std::cout << fmt::format("pattern {}: {} points (direct {}, intermediate {}, lateral {}) on {} ({} femur, {} "
                             "femoral frame)\n",
                             *out, pattern.points.size(), pattern.count(Region::direct),
                             pattern.count(Region::intermediate), pattern.count(Region::lateral), m.name,
                             anatomy::to_string(m.reg.frame.side), m.frame_method);
    for (const auto& [name, r] : where["regions"].items()) {
      const auto& c = r["centroid_femoral_mm"];
      std::cout << fmt::format("  {:<12} {:>3} points, centroid ({:+.1f}, {:+.1f}, {:+.1f}) mm from the FHC in the "
                               "femoral frame, {} around the neck\n",
                               name, r["points"].get<std::size_t>(), c[0].get<double>(), c[1].get<double>(),
                               c[2].get<double>(), r["centroid_clock"].get<std::string>());
    }
  });
}

// ---------------------------------------------------------------- register simulate
struct SimulateOptions {
  std::string model = "builtin:femur", pattern, roi, roi_z, targets, init_landmarks, out;
  FemurArgs femur;
  std::string icp_step = "gauss-newton";
  double point_variation = 3.0, human = 0.5, segmentation = 0.3, tracking = 0.25;
  double init_trans = 0, init_rot = 0, landmark_noise = 1.0, delta = 5, theta = 5;
  int mc = 100, icp_max = 100;
  std::uint64_t seed = 1;
  bool plain = false, trials = false;
  // Speed switches (registration::IcpCriteria): the numbers are the same whichever is set.
  registration::IcpCriteria speed;
  bool no_neighbourhood_cache = false, no_candidate_grid = false;
};

void add_simulate(CLI::App& group) {
  auto* cmd = group.add_subcommand("simulate", "Monte-Carlo ICP registration of a point-pattern (§4.2)");
  auto o = std::make_shared<SimulateOptions>();
  cmd->add_option("--model", o->model, "femur mesh or builtin:femur")->capture_default_str();
  cmd->add_option("--pattern", o->pattern, "point-pattern (.csv name,x,y,z[,region] or .mrk.json; mm, model coordinates)")
      ->required();
  add_femur_options(cmd, o->femur);
  cmd->add_option("--roi", o->roi, "region of interest lo:hi, mm along the femoral long axis from the head centre");
  cmd->add_option("--roi-z", o->roi_z, "deprecated: region of interest lo:hi along the file's z axis (mm)");
  cmd->add_option("--point-variation", o->point_variation, "radius of point variation σ (mm)")->capture_default_str();
  cmd->add_option("--human", o->human, "human error σ (mm)")->capture_default_str();
  cmd->add_option("--segmentation", o->segmentation, "segmentation error σ (mm)")->capture_default_str();
  cmd->add_option("--tracking", o->tracking, "tracking system error σ (mm)")->capture_default_str();
  cmd->add_option("--init-trans", o->init_trans, "initial registration translation σ (mm)")->capture_default_str();
  cmd->add_option("--init-rot", o->init_rot, "initial registration rotation σ (degrees)")->capture_default_str();
  cmd->add_option("--init-landmarks", o->init_landmarks, "paired-point initial registration from these landmarks (mm, model coordinates)");
  cmd->add_option("--landmark-noise", o->landmark_noise, "σ of the digitised initial landmarks (mm)")->capture_default_str();
  cmd->add_option("--delta", o->delta, "translational perturbation δ (mm, Table 4-1)")->capture_default_str();
  cmd->add_option("--theta", o->theta, "rotational perturbation θ (degrees, Table 4-1)")->capture_default_str();
  cmd->add_option("--mc", o->mc, "Monte-Carlo iterations")->capture_default_str();
  cmd->add_option("--icp-max-iterations", o->icp_max, "ICP iteration limit per start")->capture_default_str();
  auto* step = cmd->add_option("--icp-step", o->icp_step,
                               "ICP step: gauss-newton, anderson (accelerated point-to-point) or point-to-point (Fig. 4-1)")
                   ->capture_default_str();
  cmd->add_flag("--plain-icp", o->plain, "Fig. 4-1 exactly: the same as --icp-step point-to-point")->excludes(step);
  cmd->add_option("--targets", o->targets,
                  "TRE targets, named (mm, model coordinates; default: the head-neck junction at 12:00, 1:30, 3:00)");
  cmd->add_flag("--no-neighbourhood-cache", o->no_neighbourhood_cache,
                "speed switch: no per-point neighbourhood lists (the same numbers, slower)");
  cmd->add_option("--neighbourhood-margin", o->speed.neighbourhood_margin_mm,
                  "speed switch: reach of a neighbourhood list beyond its point's distance (mm)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--neighbourhood-rebuilds", o->speed.neighbourhood_rebuilds,
                  "speed switch: lists a point may build per trial before it uses the candidate grid")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--no-candidate-grid", o->no_candidate_grid,
                "speed switch: the hierarchy instead of the candidate grid where no list answers");
  cmd->add_option("--seed", o->seed, "seed")->capture_default_str();
  cmd->add_flag("--trials", o->trials, "include every Monte-Carlo iteration in the output");
  cmd->add_option("--out", o->out, "result JSON")->required();
  cmd->callback([o]() {
    registration::SimulationParameters p;
    p.noise = {o->point_variation, o->human, o->segmentation, o->tracking};
    p.initial.translation_mm = o->init_trans;
    p.initial.rotation_deg = o->init_rot;
    p.initial.landmark_noise_mm = o->landmark_noise;
    p.perturbation = {o->delta, o->theta};
    p.monte_carlo = o->mc;
    p.seed = o->seed;
    p.criteria.max_iterations = o->icp_max;
    p.criteria.neighbourhood_cache = !o->no_neighbourhood_cache;
    p.criteria.neighbourhood_margin_mm = o->speed.neighbourhood_margin_mm;
    p.criteria.neighbourhood_rebuilds = o->speed.neighbourhood_rebuilds;
    p.criteria.candidate_grid = !o->no_candidate_grid;
    p.criteria.step = o->plain ? registration::IcpStep::point_to_point
                               : registration::parse_icp_step(o->icp_step, "--icp-step");
    std::optional<std::pair<double, double>> roi, roi_z;
    if (!o->roi.empty()) roi = registration::parse_range(o->roi, "--roi");
    if (!o->roi_z.empty()) roi_z = registration::parse_range(o->roi_z, "--roi-z");
    // Check the output location before the work.
    const fs::path out = o->out;
    if (!out.parent_path().empty() && !fs::is_directory(out.parent_path())) {
      throw InputError(o->out, "directory does not exist");
    }
    const registration::Pattern model_pattern = registration::read_pattern(o->pattern);
    RegisterModel m = load_register_model(o->model, o->femur);
    const registration::Pattern pattern = pattern_to_simulation(m, model_pattern);
    if (!o->init_landmarks.empty()) {
      p.initial.landmarks = points_to_simulation(m, registration::read_pattern(o->init_landmarks).positions());
    }
    nlohmann::json roi_info;
    const auto tris = select_roi(m, roi, roi_z, "--roi", "--roi-z", roi ? "--roi" : "--roi-z", roi_info, m.notes);
    print_notes(m.notes);
    const auto surface = make_surface(m, tris);
    const RegistrationTargets targets =
        load_targets(o->targets.empty() ? std::nullopt : std::optional<fs::path>(o->targets), m, *surface);
    const auto t0 = std::chrono::steady_clock::now();
    const auto summary = registration::in_femoral_frame(
        registration::run_simulation(*surface, pattern.positions(), targets.points, p, pattern.source), m.reg.frame);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    nlohmann::json doc = make_output_document("orthosim.register_simulate/2");
    nlohmann::json inputs = m.inputs;
    inputs.push_back(describe_input(o->pattern));
    if (!o->targets.empty()) inputs.push_back(describe_input(o->targets));
    if (!o->init_landmarks.empty()) inputs.push_back(describe_input(o->init_landmarks));
    doc["inputs"] = inputs;
    doc["seed"] = p.seed;
    doc["parameters"] = registration::parameters_to_json(p);
    doc["roi"] = roi_info;
    doc["femur"] = femur_json(m);
    doc["error_frame"] = error_frame_json(m);
    doc["pattern"] = pattern_json(m, pattern);
    doc["targets"] = targets.info;
    const nlohmann::json results = registration::summary_to_json(summary, o->trials, targets.names);
    for (const auto& [k, v] : results.items()) doc[k] = v;
    doc["iterations"] = p.monte_carlo;
    doc["notes"] = m.notes;
    doc["seconds"] = seconds;
    write_json_atomically(out, doc);
    std::cout << frame_line(m);
    std::cout << fmt::format(
        "accuracy (mean RMS) {:.3f} mm; 2SD translation {:.3f} mm, rotation {:.3f} deg; TRE mean {:.3f} p95 {:.3f} "
        "max {:.3f} mm ({} iterations, {:.2f} s)\n",
        summary.accuracy_rms_mm, summary.translation_mm.all_2sd, summary.rotation_deg.all_2sd, summary.tre_mm.mean,
        summary.tre_mm.p95, summary.tre_mm.max, p.monte_carlo, seconds);
    for (std::size_t k = 0; k < summary.tre_by_target_mm.size(); ++k) {
      const auto& d = summary.tre_by_target_mm[k];
      std::cout << fmt::format("  TRE at {}: mean {:.3f}, p95 {:.3f}, max {:.3f} mm\n", targets.names[k], d.mean, d.p95,
                               d.max);
    }
  });
}

// ---------------------------------------------------------------- register study
void write_group_charts(const fs::path& dir, const std::string& group, const RegisterModel& m, bool default_targets,
                        const std::vector<std::pair<std::string, registration::SimulationSummary>>& rows) {
  std::vector<std::string> names;
  const std::string y = std::string("y ") + m.reg.frame.femoral_y_name();
  report::Series rms{"mean RMS", {}}, tx{"x lateral", {}}, ty{y, {}}, tz{"z superior", {}}, ta{"all axes", {}};
  report::Series rx{"x lateral", {}}, ry{y, {}}, rz{"z superior", {}}, ra{"all axes", {}}, tre_mean{"mean", {}},
      tre_p95{"95th percentile", {}};
  for (const auto& [name, s] : rows) {
    names.push_back(name);
    rms.values.push_back(s.accuracy_rms_mm);
    tx.values.push_back(s.translation_mm.axis_2sd.x());
    ty.values.push_back(s.translation_mm.axis_2sd.y());
    tz.values.push_back(s.translation_mm.axis_2sd.z());
    ta.values.push_back(s.translation_mm.all_2sd);
    rx.values.push_back(s.rotation_deg.axis_2sd.x());
    ry.values.push_back(s.rotation_deg.axis_2sd.y());
    rz.values.push_back(s.rotation_deg.axis_2sd.z());
    ra.values.push_back(s.rotation_deg.all_2sd);
    tre_mean.values.push_back(s.tre_mm.mean);
    tre_p95.values.push_back(s.tre_mm.p95);
  }
  auto chart = [&](const std::string& file, const std::string& title, const std::string& y_label,
                   const std::vector<report::Series>& series) {
    report::ChartOptions opt;
    opt.title = title;
    opt.y_label = y_label;
    write_text_atomically(dir / (group + "_" + file + ".svg"), report::svg_bar_chart(names, series, opt));
  };
  chart("accuracy", "Registration accuracy (mean RMS), " + group, "mm", {rms});
  chart("translation_2sd",
        "Consistency in translation of the femoral head centre (2 SD, femoral frame), " + group, "mm",
        {tx, ty, tz, ta});
  chart("rotation_2sd", "Consistency in rotation (2 SD, Euler XYZ in the femoral frame), " + group, "degrees",
        {rx, ry, rz, ra});
  chart("tre",
        std::string("Target registration error ") + (default_targets ? "at the head–neck junction" : "at the targets") +
            ", " + group,
        "mm", {tre_mean, tre_p95});
}

void add_study(CLI::App& group) {
  auto* cmd = group.add_subcommand("study", "Run a grid of registration experiments (chapter 4) to CSV, JSON and SVG");
  auto config = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  cmd->add_option("--config", *config, "study JSON (see examples/chapter4.json)")->required();
  cmd->add_option("--out", *out, "output directory")->required();
  cmd->callback([=]() {
    // The two steps of registration::parse_study_config_text, which the fuzz target `study`
    // calls (issue 10); the document itself is kept for the provenance head below.
    const nlohmann::json j = parse_json_input(read_file(*config), *config);
    const auto study = registration::parse_study_config(j, fs::path(*config).parent_path(), *config);
    FemurArgs fa;
    if (study.landmarks) fa.landmarks = study.landmarks->string();
    fa.side = study.side;
    fa.left_axis = study.left_axis;
    fa.femoral_frame = study.femoral_frame;
    fa.units = study.units;
    RegisterModel m = load_register_model(study.model, fa, *config + ": landmarks/side/left_axis/femoral_frame/units");
    nlohmann::json roi_info;
    const auto tris = select_roi(m, study.roi, study.roi_z, "\"roi\"", "\"roi_z\"", *config, roi_info, m.notes);
    print_notes(m.notes);
    const auto surface = make_surface(m, tris);
    const RegistrationTargets targets = load_targets(study.targets, m, *surface);
    ensure_output_directory(*out);

    const auto start = std::chrono::steady_clock::now();
    std::string csv = registration::study_csv_header();
    nlohmann::json experiments = nlohmann::json::array();
    std::vector<std::string> group_order;
    std::map<std::string, std::vector<std::pair<std::string, registration::SimulationSummary>>> groups;
    // Identical patterns are made once; each is written to patterns/ (mm, model coordinates).
    struct Generated {
      registration::Pattern pattern;  // simulation frame
      std::string file;
    };
    std::map<std::string, Generated> generated;
    std::optional<registration::PatternCandidates> candidates;  // made once, when a pattern is first needed
    // Experiments already run: an experiment with the same pattern and parameters as one of
    // them (chapter4.json's 40-point, δ = 5 mm and θ = 5° rows repeat "all three") gives the
    // same numbers, so its result is reused and marked "same_as" in study.json.
    struct Done {
      std::string pattern_key;
      registration::SimulationParameters parameters;
      std::string label;
      registration::SimulationSummary summary;  // without its trials
    };
    std::vector<Done> done;
    std::cout << frame_line(m);
    std::cout << fmt::format("{:<10} {:<28} {:>6} {:>9} {:>9} {:>9} {:>9} {:>7}\n", "group", "experiment", "points",
                             "RMS mm", "2SD t mm", "2SD r deg", "TRE mm", "s");
    for (const auto& e : study.experiments) {
      registration::Pattern pattern;
      std::string key, pattern_file;
      if (e.pattern_file) {
        pattern = pattern_to_simulation(m, registration::read_pattern(*e.pattern_file));
        key = "file:" + fs::absolute(*e.pattern_file).lexically_normal().string();
      } else {
        key = std::to_string(e.points) + "/" + std::to_string(e.pattern_seed);
        for (Region r : e.regions) key += std::string("/") + registration::to_string(r);
        auto it = generated.find(key);
        if (it == generated.end()) {
          Generated g;
          if (!candidates) candidates = registration::pattern_candidates(m.reg.mesh, m.reg.femur);
          g.pattern = registration::generate_pattern(*candidates, e.regions, e.points, e.pattern_seed, m.name);
          g.file = fmt::format("patterns/pattern_{}.csv", generated.size() + 1);
          ensure_output_directory(fs::path(*out) / "patterns");
          registration::write_pattern(fs::path(*out) / g.file, pattern_to_model(m, g.pattern));
          it = generated.emplace(key, std::move(g)).first;
        }
        pattern = it->second.pattern;
        pattern_file = it->second.file;
      }
      const auto same = std::find_if(done.begin(), done.end(), [&](const Done& d) {
        return d.pattern_key == key && d.parameters == e.parameters;
      });
      const auto t0 = std::chrono::steady_clock::now();
      auto summary = same != done.end()
                         ? same->summary
                         : registration::in_femoral_frame(
                               registration::run_simulation(*surface, pattern.positions(), targets.points,
                                                            e.parameters, config->c_str() + (": " + e.name)),
                               m.reg.frame);
      const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      csv += registration::study_csv_row(e, pattern.points.size(), summary, seconds);
      std::cout << fmt::format("{:<10} {:<28} {:>6} {:>9.3f} {:>9.3f} {:>9.3f} {:>9.3f} {:>7.2f}{}\n", e.group, e.name,
                               pattern.points.size(), summary.accuracy_rms_mm, summary.translation_mm.all_2sd,
                               summary.rotation_deg.all_2sd, summary.tre_mm.mean, seconds,
                               same != done.end() ? "  (same as " + same->label + ")" : std::string());
      nlohmann::json ej = {{"group", e.group}, {"name", e.name}, {"points", pattern.points.size()},
                           {"parameters", registration::parameters_to_json(e.parameters)}, {"seconds", seconds}};
      nlohmann::json regions = nlohmann::json::array();
      for (Region r : e.regions) regions.push_back(registration::to_string(r));
      ej["regions"] = regions;
      if (e.pattern_file) ej["pattern"] = describe_input(*e.pattern_file);
      if (!pattern_file.empty()) ej["pattern_file"] = pattern_file;
      ej["pattern_regions"] = pattern_json(m, pattern)["regions"];
      if (same != done.end()) ej["same_as"] = same->label;
      const nlohmann::json results = registration::summary_to_json(summary, false, targets.names);
      for (const auto& [k, v] : results.items()) ej[k] = v;
      experiments.push_back(ej);
      if (!groups.count(e.group)) group_order.push_back(e.group);
      summary.trials.clear();
      if (same == done.end()) done.push_back({key, e.parameters, e.group + "/" + e.name, summary});
      groups[e.group].emplace_back(e.name, std::move(summary));
    }
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    nlohmann::json doc = make_output_document("orthosim.register_study/2");
    nlohmann::json inputs = m.inputs;
    inputs.push_back(describe_input(*config));
    doc["inputs"] = inputs;
    doc["seed"] = study.experiments.front().parameters.seed;
    doc["parameters"] = {{"config", j}};
    doc["roi"] = roi_info;
    doc["femur"] = femur_json(m);
    doc["error_frame"] = error_frame_json(m);
    doc["targets"] = targets.info;
    doc["experiments"] = experiments;
    doc["notes"] = m.notes;
    doc["seconds"] = total;
    write_text_atomically(fs::path(*out) / "study.csv", csv);
    write_json_atomically(fs::path(*out) / "study.json", doc);
    for (const auto& g : group_order) write_group_charts(*out, g, m, !study.targets, groups[g]);
    std::cout << fmt::format("{} experiments in {:.2f} s; wrote {}/study.csv, study.json, {} SVG charts and {} "
                             "patterns\n",
                             study.experiments.size(), total, *out, 4 * group_order.size(), generated.size());
  });
}

void register_register_commands(CLI::App& root) {
  CLI::App& g = group(root, "register", "Registration point-pattern simulator (chapter 4)");
  add_pattern(g);
  add_simulate(g);
  add_study(g);
}

}  // namespace

ORTHOSIM_REGISTER_COMMAND(register_register_commands);

}  // namespace orthosim::cli
