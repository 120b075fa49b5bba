// `orthosim register simulate|study|pattern`: the registration point-pattern simulator of
// chapter 4 (§4.2): region-labelled patterns on the proximal femur, the Monte-Carlo ICP
// simulation with Table 4-1's perturbations, and the study grid behind Figs. 4-7 to 4-18.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <string>

#include <fmt/format.h>

#include "command.hpp"
#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/json_input.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/mesh/io.hpp"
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

struct Model {
  mesh::TriangleMesh mesh;
  std::optional<ProximalFemur> femur;
  nlohmann::json inputs = nlohmann::json::array();
  std::string name;
};

// "builtin:femur" (optionally "builtin:femur:FACETS") is the phantom femur of `orthosim phantom
// hip` with its true head centre, radius and neck axis; a path is read as a mesh and its
// landmarks (FHC) come from --landmarks or landmarks.mrk.json / landmarks.csv beside it.
Model load_model(const std::string& spec, const std::optional<fs::path>& landmarks_path) {
  Model m;
  m.name = spec;
  if (spec.rfind("builtin:", 0) == 0) {
    const std::string rest = spec.substr(8);
    if (rest.rfind("femur", 0) != 0) throw InputError(spec, "unknown built-in model (expected builtin:femur)");
    phantom::HipPhantomParameters p;
    if (rest.size() > 5) {
      if (rest[5] != ':') throw InputError(spec, "expected builtin:femur or builtin:femur:FACETS");
      try {
        p = phantom::low_resolution(p, static_cast<std::size_t>(std::stoul(rest.substr(6))));
      } catch (const std::logic_error&) {
        throw InputError(spec, "facet count is not a number");
      }
    }
    const phantom::HipPhantom ph = phantom::make_hip_phantom(p, phantom::PhantomBones::kFemurOnly);
    m.mesh = ph.femur;
    ProximalFemur f;
    f.head_centre = ph.truth.head_centre_mm;
    f.head_radius = ph.truth.head_radius_mm;
    f.neck_axis = ph.truth.neck_axis.normalized();
    f.lateral = (p.side == phantom::HipSide::kLeft ? 1.0 : -1.0) * Eigen::Vector3d::UnitX();
    m.femur = f;
    m.inputs.push_back({{"model", spec}, {"phantom", phantom::describe_parameters(p)}});
    return m;
  }
  m.mesh = mesh::read_mesh(spec);
  m.inputs.push_back(describe_input(spec));
  std::optional<fs::path> lp = landmarks_path;
  if (!lp) {
    for (const char* name : {"landmarks.mrk.json", "landmarks.csv"}) {
      const fs::path candidate = fs::path(spec).parent_path() / name;
      if (fs::exists(candidate)) {
        lp = candidate;
        break;
      }
    }
  }
  if (lp) {
    const anatomy::Landmarks l = anatomy::read_landmarks(*lp);
    m.inputs.push_back(describe_input(*lp));
    if (const auto fhc = l.find("FHC")) m.femur = registration::estimate_proximal_femur(m.mesh, *fhc, spec);
  }
  return m;
}

const ProximalFemur& need_femur(const Model& m, const std::string& why) {
  if (!m.femur) {
    throw InputError(m.name, "no FHC landmark for " + why + " (pass --landmarks with FHC, or --targets)");
  }
  return *m.femur;
}

std::vector<Region> parse_region_list(const std::string& text) {
  std::vector<Region> out;
  std::stringstream s(text);
  std::string item;
  while (std::getline(s, item, ',')) out.push_back(registration::parse_region(item, "--regions"));
  if (out.empty()) throw InputError("--regions", "no region given");
  return out;
}

nlohmann::json femur_json(const ProximalFemur& f) {
  return {{"head_centre_mm", {f.head_centre.x(), f.head_centre.y(), f.head_centre.z()}},
          {"head_radius_mm", f.head_radius},
          {"neck_axis", {f.neck_axis.x(), f.neck_axis.y(), f.neck_axis.z()}},
          {"lateral", {f.lateral.x(), f.lateral.y(), f.lateral.z()}}};
}

std::unique_ptr<spatial::PointMeshQuery> make_surface(const Model& m, const std::optional<std::pair<double, double>>& roi) {
  if (!roi) return std::make_unique<spatial::PointMeshQuery>(m.mesh, std::span<const std::int32_t>{},
                                                             spatial::PointMeshQueryOptions{}, m.name);
  const auto tris = registration::roi_triangles(m.mesh, roi->first, roi->second);
  if (tris.empty()) throw InputError("--roi-z", "the region of interest holds no triangle of " + m.name);
  return std::make_unique<spatial::PointMeshQuery>(m.mesh, tris, spatial::PointMeshQueryOptions{}, m.name);
}

std::vector<Eigen::Vector3d> load_targets(const std::optional<fs::path>& path, const Model& m,
                                          const spatial::PointMeshQuery& surface, nlohmann::json& info) {
  if (path) {
    info = {{"source", path->string()}};
    return registration::read_pattern(*path).positions();
  }
  const auto targets = registration::default_targets(surface, need_femur(m, "the default TRE targets"));
  info = {{"source", "default: head–neck junction at 12:00, 1:30, 3:00"}};
  nlohmann::json pts = nlohmann::json::array();
  for (const auto& t : targets) pts.push_back({t.x(), t.y(), t.z()});
  info["points_mm"] = pts;
  return targets;
}

// ---------------------------------------------------------------- register pattern
void add_pattern(CLI::App& group) {
  auto* cmd = group.add_subcommand("pattern", "Generate a region-labelled registration point-pattern on a femur");
  auto model = std::make_shared<std::string>("builtin:femur");
  auto landmarks = std::make_shared<std::string>();
  auto regions = std::make_shared<std::string>("direct,intermediate,lateral");
  auto points = std::make_shared<int>(40);
  auto seed = std::make_shared<std::uint64_t>(1);
  auto out = std::make_shared<std::string>();
  cmd->add_option("--model", *model, "femur mesh or builtin:femur")->capture_default_str();
  cmd->add_option("--landmarks", *landmarks, "landmarks with FHC (default: beside the model)");
  cmd->add_option("--regions", *regions, "comma-separated: direct, intermediate, lateral")->capture_default_str();
  cmd->add_option("--points", *points, "number of points")->capture_default_str();
  cmd->add_option("--seed", *seed, "seed of the farthest-point start")->capture_default_str();
  cmd->add_option("--out", *out, "pattern file (.csv or .mrk.json)")->required();
  cmd->callback([=]() {
    const auto list = parse_region_list(*regions);
    const Model m = load_model(*model, landmarks->empty() ? std::nullopt : std::optional<fs::path>(*landmarks));
    const ProximalFemur& f = need_femur(m, "the access-region rules");
    const auto pattern = registration::generate_pattern(m.mesh, f, list, *points, *seed, {}, m.name);
    registration::write_pattern(*out, pattern);
    std::cout << fmt::format("pattern {}: {} points (direct {}, intermediate {}, lateral {}) on {}\n", *out,
                             pattern.points.size(), pattern.count(Region::direct), pattern.count(Region::intermediate),
                             pattern.count(Region::lateral), m.name);
  });
}

// ---------------------------------------------------------------- register simulate
struct SimulateOptions {
  std::string model = "builtin:femur", pattern, landmarks, roi, targets, init_landmarks, out;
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
  cmd->add_option("--pattern", o->pattern, "point-pattern (.csv name,x,y,z[,region] or .mrk.json)")->required();
  cmd->add_option("--landmarks", o->landmarks, "landmarks with FHC (default: beside the model)");
  cmd->add_option("--roi-z", o->roi, "region of interest lo:hi along z (mm)");
  cmd->add_option("--point-variation", o->point_variation, "radius of point variation σ (mm)")->capture_default_str();
  cmd->add_option("--human", o->human, "human error σ (mm)")->capture_default_str();
  cmd->add_option("--segmentation", o->segmentation, "segmentation error σ (mm)")->capture_default_str();
  cmd->add_option("--tracking", o->tracking, "tracking system error σ (mm)")->capture_default_str();
  cmd->add_option("--init-trans", o->init_trans, "initial registration translation σ (mm)")->capture_default_str();
  cmd->add_option("--init-rot", o->init_rot, "initial registration rotation σ (degrees)")->capture_default_str();
  cmd->add_option("--init-landmarks", o->init_landmarks, "paired-point initial registration from these landmarks");
  cmd->add_option("--landmark-noise", o->landmark_noise, "σ of the digitised initial landmarks (mm)")->capture_default_str();
  cmd->add_option("--delta", o->delta, "translational perturbation δ (mm, Table 4-1)")->capture_default_str();
  cmd->add_option("--theta", o->theta, "rotational perturbation θ (degrees, Table 4-1)")->capture_default_str();
  cmd->add_option("--mc", o->mc, "Monte-Carlo iterations")->capture_default_str();
  cmd->add_option("--icp-max-iterations", o->icp_max, "ICP iteration limit per start")->capture_default_str();
  auto* step = cmd->add_option("--icp-step", o->icp_step,
                               "ICP step: gauss-newton, anderson (accelerated point-to-point) or point-to-point (Fig. 4-1)")
                   ->capture_default_str();
  cmd->add_flag("--plain-icp", o->plain, "Fig. 4-1 exactly: the same as --icp-step point-to-point")->excludes(step);
  cmd->add_option("--targets", o->targets, "TRE target points (default: anterosuperior head–neck junction)");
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
    std::optional<std::pair<double, double>> roi;
    if (!o->roi.empty()) roi = registration::parse_range(o->roi, "--roi-z");
    // Check the output location before the work.
    const fs::path out = o->out;
    if (!out.parent_path().empty() && !fs::is_directory(out.parent_path())) {
      throw InputError(o->out, "directory does not exist");
    }
    const registration::Pattern pattern = registration::read_pattern(o->pattern);
    const Model m = load_model(o->model, o->landmarks.empty() ? std::nullopt : std::optional<fs::path>(o->landmarks));
    if (!o->init_landmarks.empty()) p.initial.landmarks = registration::read_pattern(o->init_landmarks).positions();
    const auto surface = make_surface(m, roi);
    nlohmann::json target_info;
    const auto targets = load_targets(o->targets.empty() ? std::nullopt : std::optional<fs::path>(o->targets), m,
                                      *surface, target_info);
    const auto t0 = std::chrono::steady_clock::now();
    const auto summary = registration::run_simulation(*surface, pattern.positions(), targets, p, pattern.source);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    nlohmann::json doc = make_output_document("orthosim.register_simulate/1");
    nlohmann::json inputs = m.inputs;
    inputs.push_back(describe_input(o->pattern));
    if (!o->targets.empty()) inputs.push_back(describe_input(o->targets));
    doc["inputs"] = inputs;
    doc["seed"] = p.seed;
    doc["parameters"] = registration::parameters_to_json(p);
    if (roi) doc["parameters"]["roi_z_mm"] = {roi->first, roi->second};
    doc["pattern"] = {{"points", pattern.points.size()},
                      {"direct", pattern.count(Region::direct)},
                      {"intermediate", pattern.count(Region::intermediate)},
                      {"lateral", pattern.count(Region::lateral)}};
    doc["targets"] = target_info;
    if (m.femur) doc["femur"] = femur_json(*m.femur);
    const nlohmann::json results = registration::summary_to_json(summary, o->trials);
    for (const auto& [k, v] : results.items()) doc[k] = v;
    doc["iterations"] = p.monte_carlo;
    doc["seconds"] = seconds;
    write_json_atomically(out, doc);
    std::cout << fmt::format(
        "accuracy (mean RMS) {:.3f} mm; 2SD translation {:.3f} mm, rotation {:.3f} deg; TRE mean {:.3f} p95 {:.3f} "
        "max {:.3f} mm ({} iterations, {:.2f} s)\n",
        summary.accuracy_rms_mm, summary.translation_mm.all_2sd, summary.rotation_deg.all_2sd, summary.tre_mm.mean,
        summary.tre_mm.p95, summary.tre_mm.max, p.monte_carlo, seconds);
  });
}

// ---------------------------------------------------------------- register study
void write_group_charts(const fs::path& dir, const std::string& group,
                        const std::vector<std::pair<std::string, registration::SimulationSummary>>& rows) {
  std::vector<std::string> names;
  report::Series rms{"mean RMS", {}}, tx{"x", {}}, ty{"y", {}}, tz{"z", {}}, ta{"all axes", {}};
  report::Series rx{"x", {}}, ry{"y", {}}, rz{"z", {}}, ra{"all axes", {}}, tre_mean{"mean", {}},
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
  auto chart = [&](const std::string& file, const std::string& title, const std::string& y,
                   const std::vector<report::Series>& series) {
    report::ChartOptions opt;
    opt.title = title;
    opt.y_label = y;
    write_text_atomically(dir / (group + "_" + file + ".svg"), report::svg_bar_chart(names, series, opt));
  };
  chart("accuracy", "Registration accuracy (mean RMS), " + group, "mm", {rms});
  chart("translation_2sd", "Consistency in translation (2 SD), " + group, "mm", {tx, ty, tz, ta});
  chart("rotation_2sd", "Consistency in rotation (2 SD, Euler XYZ), " + group, "degrees", {rx, ry, rz, ra});
  chart("tre", "Target registration error at the head–neck junction, " + group, "mm", {tre_mean, tre_p95});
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
    const Model m = load_model(study.model, study.landmarks);
    const auto surface = make_surface(m, study.roi_z);
    nlohmann::json target_info;
    const auto targets = load_targets(study.targets, m, *surface, target_info);
    ensure_output_directory(*out);

    const auto start = std::chrono::steady_clock::now();
    std::string csv = registration::study_csv_header();
    nlohmann::json experiments = nlohmann::json::array();
    std::vector<std::string> group_order;
    std::map<std::string, std::vector<std::pair<std::string, registration::SimulationSummary>>> groups;
    std::map<std::string, registration::Pattern> generated;  // identical patterns are made once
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
    std::cout << fmt::format("{:<10} {:<28} {:>6} {:>9} {:>9} {:>9} {:>9} {:>7}\n", "group", "experiment", "points",
                             "RMS mm", "2SD t mm", "2SD r deg", "TRE mm", "s");
    for (const auto& e : study.experiments) {
      registration::Pattern pattern;
      std::string key;
      if (e.pattern_file) {
        pattern = registration::read_pattern(*e.pattern_file);
        key = "file:" + fs::absolute(*e.pattern_file).lexically_normal().string();
      } else {
        key = std::to_string(e.points) + "/" + std::to_string(e.pattern_seed);
        for (Region r : e.regions) key += std::string("/") + registration::to_string(r);
        auto it = generated.find(key);
        if (it == generated.end()) {
          it = generated.emplace(key, registration::generate_pattern(m.mesh, need_femur(m, "the access-region rules"),
                                                                     e.regions, e.points, e.pattern_seed, {}, m.name))
                   .first;
        }
        pattern = it->second;
      }
      const auto same = std::find_if(done.begin(), done.end(), [&](const Done& d) {
        return d.pattern_key == key && d.parameters == e.parameters;
      });
      const auto t0 = std::chrono::steady_clock::now();
      auto summary = same != done.end() ? same->summary
                                        : registration::run_simulation(*surface, pattern.positions(), targets,
                                                                       e.parameters, config->c_str() + (": " + e.name));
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
      if (same != done.end()) ej["same_as"] = same->label;
      const nlohmann::json results = registration::summary_to_json(summary, false);
      for (const auto& [k, v] : results.items()) ej[k] = v;
      experiments.push_back(ej);
      if (!groups.count(e.group)) group_order.push_back(e.group);
      summary.trials.clear();
      if (same == done.end()) done.push_back({key, e.parameters, e.group + "/" + e.name, summary});
      groups[e.group].emplace_back(e.name, std::move(summary));
    }
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    nlohmann::json doc = make_output_document("orthosim.register_study/1");
    nlohmann::json inputs = m.inputs;
    inputs.push_back(describe_input(*config));
    doc["inputs"] = inputs;
    doc["seed"] = study.experiments.front().parameters.seed;
    doc["parameters"] = {{"config", j}};
    if (m.femur) doc["femur"] = femur_json(*m.femur);
    doc["targets"] = target_info;
    doc["experiments"] = experiments;
    doc["seconds"] = total;
    write_text_atomically(fs::path(*out) / "study.csv", csv);
    write_json_atomically(fs::path(*out) / "study.json", doc);
    for (const auto& g : group_order) write_group_charts(*out, g, groups[g]);
    std::cout << fmt::format("{} experiments in {:.2f} s; wrote {}/study.csv, study.json and {} SVG charts\n",
                             study.experiments.size(), total, *out, 4 * group_order.size());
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
