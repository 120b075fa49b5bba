// `orthosim mesh info` and `orthosim mesh prepare`: inspect a surface model, and turn a
// segmentation export into the model the simulation needs (§5.2: welded — the "data
// compression" of Table 5-1 —, checked, outward, no edge longer than 4 mm).
#include <iostream>
#include <string>

#include <fmt/format.h>

#include "command.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/provenance.hpp"
#include "orthosim/core/units.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/info.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/remesh.hpp"
#include "orthosim/mesh/weld.hpp"

namespace orthosim::cli {
namespace {

const char* yes_no(bool b) { return b ? "yes" : "no"; }

void print_info_text(std::ostream& out, const std::string& file, const mesh::MeshInfo& info) {
  const mesh::MeshCheck& c = info.check;
  const auto& lo = info.bbox_mm.min();
  const auto& hi = info.bbox_mm.max();
  out << fmt::format("file               {}\n", file);
  out << fmt::format("facets             {}\n", info.facets);
  out << fmt::format("vertices           {} ({} after exact welding)\n", info.vertices, info.welded_vertices);
  out << fmt::format("watertight         {}", yes_no(c.watertight()));
  if (c.boundary_edges > 0) out << fmt::format(" ({} boundary edges)", c.boundary_edges);
  out << "\n";
  out << fmt::format("manifold           {}", yes_no(c.manifold()));
  if (!c.manifold()) {
    out << fmt::format(" ({} non-manifold edges, {} bow-tie vertices)", c.non_manifold_edges, c.non_manifold_vertices);
  }
  out << "\n";
  out << fmt::format("consistent faces   {}", yes_no(c.consistently_oriented()));
  if (c.inconsistent_edges > 0) out << fmt::format(" ({} edges disagree)", c.inconsistent_edges);
  out << "\n";
  out << fmt::format("outward oriented   {}\n", yes_no(c.outward_oriented()));
  out << fmt::format("degenerate faces   {}\n", c.degenerate_faces);
  out << fmt::format("volume             {:.6g} mm^3\n", c.signed_volume_mm3);
  out << fmt::format("area               {:.6g} mm^2\n", info.area_mm2);
  out << fmt::format("bbox               [{:.6g}, {:.6g}, {:.6g}] .. [{:.6g}, {:.6g}, {:.6g}] mm\n", lo.x(), lo.y(),
                     lo.z(), hi.x(), hi.y(), hi.z());
  out << fmt::format("edge length        min {:.6g}  mean {:.6g}  max {:.6g} mm ({} edges)\n", info.edge_mm.min,
                     info.edge_mm.mean, info.edge_mm.max, info.edge_mm.count);
}

nlohmann::json info_document(const std::string& file, const mesh::MeshInfo& info, const std::string& units) {
  nlohmann::json doc = make_output_document("orthosim.mesh_info/1");
  doc["inputs"] = nlohmann::json::array({describe_input(file)});
  doc["parameters"] = {{"units", units}};
  doc["mesh"] = to_json(info);
  // The keys at the top level too, so `jq .facets` works.
  for (const auto& [key, value] : doc["mesh"].items()) doc[key] = value;
  doc.erase("mesh");
  return doc;
}

struct InfoOptions {
  std::string file;
  std::string units = "mm";
  bool json = false;
};

struct PrepareOptions {
  std::string in;
  std::string out;
  std::string units = "mm";
  double max_edge = 4.0;
  double weld_tolerance = 0.0;
  bool json = false;
};

void run_info(const InfoOptions& o) {
  const LengthUnit unit = parse_length_unit(o.units);
  const mesh::TriangleMesh m = mesh::read_mesh(o.file, unit);
  const mesh::MeshInfo info = mesh::describe_mesh(m);
  // A mesh is not necessarily a bone here, so an odd size is said, never refused.
  const mesh::ScaleFinding scale = mesh::bone_scale_finding(m, unit);
  if (o.json) {
    nlohmann::json doc = info_document(o.file, info, o.units);
    doc["size_note"] = scale.message.empty() ? nlohmann::json(nullptr) : nlohmann::json(scale.message);
    std::cout << doc.dump(2) << "\n";
  } else {
    print_info_text(std::cout, o.file, info);
    if (!scale.message.empty()) std::cout << fmt::format("size note          {}\n", scale.message);
  }
}

void run_prepare(const PrepareOptions& o) {
  const LengthUnit unit = parse_length_unit(o.units);
  if (!(o.max_edge > 0)) throw InputError("--max-edge", "must be a positive length in mm");
  if (!(o.weld_tolerance >= 0)) throw InputError("--weld-tolerance", "must be ≥ 0 mm");
  // Fail on an unusable output path before the work, not after it.
  mesh::mesh_format_from_path(o.out);
  mesh::TriangleMesh m = mesh::read_mesh(o.in, unit);
  const mesh::WeldReport weld = mesh::weld(m, o.weld_tolerance);
  if (m.triangles.empty()) throw InputError(o.in, "no valid triangles left after welding");
  const mesh::OrientResult oriented = mesh::orient(m, o.in);  // refuses open or inconsistent meshes
  const mesh::MeshCheck check = mesh::check_mesh(m);
  std::vector<std::string> warnings;
  if (oriented.flipped) warnings.push_back(oriented.warning);
  if (check.non_manifold_vertices > 0) {
    warnings.push_back(fmt::format("{}: {} bow-tie (non-manifold) vertices", o.in, check.non_manifold_vertices));
  }
  if (check.degenerate_faces > 0) {
    warnings.push_back(fmt::format("{}: {} zero-area faces kept (their edges are shared)", o.in, check.degenerate_faces));
  }
  mesh::RemeshReport remesh;
  try {
    remesh = mesh::remesh_max_edge(m, o.max_edge);
  } catch (const InputError& e) {
    // The library names its parameter; the user gave --max-edge.
    const std::string what = e.what(), prefix = std::string(mesh::kRemeshMaxEdgeParameter) + ": ";
    if (what.rfind(prefix, 0) == 0) throw InputError("--max-edge", what.substr(prefix.size()));
    throw;
  }
  mesh::write_mesh(o.out, m);
  for (const auto& w : warnings) std::cerr << "orthosim: warning: " << w << "\n";

  const mesh::MeshInfo info = mesh::describe_mesh(mesh::read_mesh(o.out));
  if (o.json) {
    nlohmann::json doc = info_document(o.out, info, "mm");
    doc["schema"] = "orthosim.mesh_prepare/1";
    doc["inputs"] = nlohmann::json::array({describe_input(o.in)});
    doc["parameters"] = {{"units", o.units}, {"max_edge_mm", o.max_edge}, {"weld_tolerance_mm", o.weld_tolerance}};
    doc["output"] = o.out;
    doc["weld"] = {{"vertices_before", weld.vertices_before},
                   {"vertices_after", weld.vertices_after},
                   {"triangles_before", weld.triangles_before},
                   {"triangles_after", weld.triangles_after},
                   {"merged_vertices", weld.merged_vertices},
                   {"degenerate_faces_removed", weld.degenerate_faces_removed},
                   {"duplicate_faces_removed", weld.duplicate_faces_removed},
                   {"unused_vertices_removed", weld.unused_vertices_removed}};
    doc["flipped"] = oriented.flipped;
    doc["remesh"] = {{"passes", remesh.passes},
                     {"triangles_before", remesh.triangles_before},
                     {"triangles_after", remesh.triangles_after}};
    doc["warnings"] = warnings;
    std::cout << doc.dump(2) << "\n";
    return;
  }
  std::cout << fmt::format("weld               {} -> {} vertices, {} -> {} facets ({} degenerate, {} duplicate "
                           "faces removed)\n",
                           weld.vertices_before, weld.vertices_after, weld.triangles_before, weld.triangles_after,
                           weld.degenerate_faces_removed, weld.duplicate_faces_removed);
  std::cout << fmt::format("orientation        {}\n", oriented.flipped ? "flipped to outward" : "outward");
  std::cout << fmt::format("remesh             {} -> {} facets in {} passes (max edge {} mm)\n", remesh.triangles_before,
                           remesh.triangles_after, remesh.passes, o.max_edge);
  print_info_text(std::cout, o.out, info);
}

void register_mesh_commands(CLI::App& root) {
  CLI::App& mesh = group(root, "mesh", "Inspect and prepare surface meshes (STL, OBJ, PLY, VTP)");

  auto info_options = std::make_shared<InfoOptions>();
  CLI::App* info = mesh.add_subcommand("info", "Counts, checks (watertight, manifold, orientation) and measures");
  info->add_option("FILE", info_options->file, "Mesh file (.stl, .obj, .ply, .vtp)")->required();
  info->add_option("--units", info_options->units, "Length unit of the file: mm or m (OpenSim VTP files are in m)")
      ->default_val("mm");
  info->add_flag("--json", info_options->json, "Print JSON instead of text");
  info->callback([info_options] { run_info(*info_options); });

  auto prep = std::make_shared<PrepareOptions>();
  CLI::App* prepare = mesh.add_subcommand(
      "prepare", "Weld, check, orient outward and remesh so that no edge exceeds --max-edge (§5.2); writes OUT");
  prepare->add_option("IN", prep->in, "Input mesh file")->required();
  prepare->add_option("--out", prep->out, "Output mesh (.stl binary, .ply binary, .obj, .vtp), written atomically")
      ->required();
  prepare->add_option("--max-edge", prep->max_edge, "Longest edge allowed, mm (§5.2: 4)")->default_val(4.0);
  prepare->add_option("--units", prep->units, "Length unit of IN: mm or m")->default_val("mm");
  prepare->add_option("--weld-tolerance", prep->weld_tolerance,
                      "Merge vertices closer than this, mm (0: only identical positions)")
      ->default_val(0.0);
  prepare->add_flag("--json", prep->json, "Print JSON instead of text");
  prepare->callback([prep] { run_prepare(*prep); });
}

ORTHOSIM_REGISTER_COMMAND(register_mesh_commands);

}  // namespace
}  // namespace orthosim::cli
