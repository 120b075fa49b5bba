// End to end: `orthosim mesh info` and `mesh prepare` on every format (including an
// OpenSim-style VTP in metres), and every bad input of issue 2: exit 2, one line
// `orthosim: error: <file>: …`, nothing written.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>

#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "support/cli.hpp"

namespace orthosim::mesh {
namespace {

namespace fs = std::filesystem;
const fs::path kData = fs::path(ORTHOSIM_SOURCE_DIR) / "tests" / "mesh" / "data";

void write_bytes(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

std::size_t count_entries(const fs::path& dir) {
  return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator{}));
}

/// Runs a command that must be refused: exit 2, exactly one stderr line naming `file`, nothing
/// on stdout and no new file in `dir`.
void expect_refused(const test::TempDir& dir, const std::string& args, const std::string& file,
                    const std::string& defect) {
  const std::size_t before = count_entries(dir.path());
  const auto r = test::run_cli(args);
  EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.err;
  EXPECT_EQ(r.err.rfind("orthosim: error: " + file + ": ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find(defect), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_EQ(count_entries(dir.path()), before) << "something was written for: " << args;
}

TEST(MeshCli, InfoJsonReportsCountsChecksAndMeasuresForEveryFormat) {
  test::TempDir dir;
  const TriangleMesh box = make_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(10, 20, 30));
  for (const char* name : {"box.stl", "box.obj", "box.ply", "box.vtp"}) {
    write_mesh(dir / name, box);
    const auto r = test::run_cli("mesh info " + (dir / name).string() + " --json");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["schema"], "orthosim.mesh_info/1");
    EXPECT_EQ(j["facets"], 12);
    EXPECT_EQ(j["vertices"], std::string(name) == "box.stl" ? 36 : 8);
    EXPECT_EQ(j["welded_vertices"], 8);
    EXPECT_EQ(j["watertight"], true);
    EXPECT_EQ(j["manifold"], true);
    EXPECT_EQ(j["outward_oriented"], true);
    EXPECT_DOUBLE_EQ(j["volume_mm3"].get<double>(), 6000.0);
    EXPECT_DOUBLE_EQ(j["area_mm2"].get<double>(), 2200.0);
    EXPECT_EQ(j["bbox_mm"]["max"], nlohmann::json::array({10.0, 20.0, 30.0}));
    EXPECT_DOUBLE_EQ(j["edge_mm"]["min"].get<double>(), 10.0);
    EXPECT_DOUBLE_EQ(j["edge_mm"]["max"].get<double>(), std::sqrt(20.0 * 20 + 30 * 30));
    EXPECT_EQ(j["edge_mm"]["count"], 18);
    EXPECT_EQ(j["inputs"][0]["path"], (dir / name).string());
  }
}

TEST(MeshCli, InfoTextIsReadable) {
  test::TempDir dir;
  write_mesh(dir / "s.stl", make_icosphere(Eigen::Vector3d::Zero(), 10, 2));
  const auto r = test::run_cli((dir / "s.stl").string().insert(0, "mesh info "));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("facets             320"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("vertices           960 (162 after exact welding)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("watertight         yes"), std::string::npos) << r.out;
}

TEST(MeshCli, OpenSimVtpInMetresIsReadWithUnitsM) {
  const fs::path vtp = kData / "octahedron_opensim_m.vtp";
  const auto r = test::run_cli("mesh info " + vtp.string() + " --units m --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["facets"], 8);
  EXPECT_EQ(j["vertices"], 6);
  EXPECT_EQ(j["watertight"], true);
  EXPECT_EQ(j["outward_oriented"], true);
  EXPECT_NEAR(j["volume_mm3"].get<double>(), 4.0 / 3.0 * 1000.0, 1e-6);
  EXPECT_NEAR(j["area_mm2"].get<double>(), 4.0 * std::sqrt(3.0) * 100.0, 1e-6);
  EXPECT_NEAR(j["bbox_mm"]["min"][0].get<double>(), 90.0, 1e-9);
  EXPECT_NEAR(j["edge_mm"]["max"].get<double>(), 10.0 * std::sqrt(2.0), 1e-9);
  // Read in mm by mistake, it is 1000× smaller.
  const auto mm = nlohmann::json::parse(test::run_cli("mesh info " + vtp.string() + " --json").out);
  EXPECT_NEAR(mm["volume_mm3"].get<double>(), 4.0 / 3.0 * 1e-6, 1e-12);
}

TEST(MeshCli, PrepareWeldsOrientsRemeshesAndWritesAValidSolid) {
  test::TempDir dir;
  // An inward-wound cup as a triangle soup (STL), 4 mm limit.
  TriangleMesh cup = make_spherical_shell(Eigen::Vector3d::Zero(), 24, 30, 24, 90);
  for (auto& t : cup.triangles) std::swap(t[1], t[2]);
  write_mesh(dir / "cup.stl", cup);
  const auto r = test::run_cli("mesh prepare " + (dir / "cup.stl").string() + " --max-edge 4 --out " +
                               (dir / "cup_ready.ply").string() + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("orthosim: warning: " + (dir / "cup.stl").string() + ": faces were oriented inward"),
            std::string::npos)
      << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["weld"]["vertices_before"], 3 * cup.triangle_count());
  EXPECT_EQ(j["weld"]["vertices_after"], cup.vertex_count());
  EXPECT_EQ(j["flipped"], true);
  EXPECT_LE(j["edge_mm"]["max"].get<double>(), 4.0);
  EXPECT_EQ(j["outward_oriented"], true);
  EXPECT_EQ(j["watertight"], true);
  const TriangleMesh out = read_mesh(dir / "cup_ready.ply");
  EXPECT_TRUE(check_mesh(out).valid_solid());
  EXPECT_NEAR(signed_volume(out) / -signed_volume(cup), 1.0, 1e-6);  // float32 STL corners
  EXPECT_EQ(j["facets"], out.triangle_count());
  // Text mode, the VTP fixture in metres to STL.
  const auto t = test::run_cli("mesh prepare " + (kData / "octahedron_opensim_m.vtp").string() +
                               " --units m --max-edge 4 --out " + (dir / "octa.stl").string());
  ASSERT_EQ(t.exit_code, 0) << t.err;
  EXPECT_NE(t.out.find("outward oriented   yes"), std::string::npos) << t.out;
  EXPECT_LE(edge_length_stats(read_mesh(dir / "octa.stl")).max, 4.0);
}

// remesh_max_edge names its parameter; the user gave --max-edge and reads that.
TEST(MeshCli, PrepareNamesTheMaxEdgeFlagForEveryBadLimit) {
  test::TempDir dir;
  write_mesh(dir / "box.stl", make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d(100, 100, 100)));
  const std::string prepare = "mesh prepare " + (dir / "box.stl").string() + " --out " + (dir / "out.stl").string();
  expect_refused(dir, prepare + " --max-edge -1", "--max-edge", "must be a positive length in mm");
  expect_refused(dir, prepare + " --max-edge inf", "--max-edge", "must be a positive length in mm, got inf");
  expect_refused(dir, prepare + " --max-edge 0.0001", "--max-edge",
                 "0.0001 mm would make about 4.8e+13 triangles (limit 5e+07); choose a larger limit");
}

TEST(MeshCli, PrepareRefusesAnInconsistentMeshAndWritesNothing) {
  test::TempDir dir;
  TriangleMesh m = make_icosphere(Eigen::Vector3d::Zero(), 10, 2);
  std::swap(m.triangles[5][0], m.triangles[5][1]);
  write_mesh(dir / "bad.obj", m);
  expect_refused(dir, "mesh prepare " + (dir / "bad.obj").string() + " --out " + (dir / "out.stl").string(),
                 (dir / "bad.obj").string(), "inconsistent face orientation");
  TriangleMesh open = make_icosphere(Eigen::Vector3d::Zero(), 10, 2);
  open.triangles.pop_back();
  write_mesh(dir / "open.ply", open);
  expect_refused(dir, "mesh prepare " + (dir / "open.ply").string() + " --out " + (dir / "out.stl").string(),
                 (dir / "open.ply").string(), "not watertight");
}

// ---- issue 2, "Bad input": each a test.

TEST(MeshCliBadInput, MissingFile) {
  test::TempDir dir;
  const std::string f = (dir / "nope.stl").string();
  expect_refused(dir, "mesh info " + f, f, "does not exist");
  expect_refused(dir, "mesh prepare " + f + " --out " + (dir / "o.stl").string(), f, "does not exist");
}

TEST(MeshCliBadInput, EmptyFile) {
  test::TempDir dir;
  const std::string f = (dir / "empty.stl").string();
  write_bytes(f, "");
  expect_refused(dir, "mesh info " + f, f, "file is empty");
  expect_refused(dir, "mesh prepare " + f + " --out " + (dir / "o.stl").string(), f, "file is empty");
}

TEST(MeshCliBadInput, BinaryStlWhoseHeaderCountDisagreesWithTheSize) {
  test::TempDir dir;
  std::string bytes = encode_mesh(make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones()), MeshEncoding::stl_binary);
  const std::uint32_t wrong = 13;
  std::memcpy(bytes.data() + 80, &wrong, 4);
  const std::string f = (dir / "count.stl").string();
  write_bytes(f, bytes);
  expect_refused(dir, "mesh info " + f, f, "binary STL header claims 13 facets (734 bytes) but the file has 684 bytes");
  expect_refused(dir, "mesh prepare " + f + " --out " + (dir / "o.stl").string(), f, "header claims 13 facets");
}

TEST(MeshCliBadInput, AsciiStlWithAMalformedVertexLine) {
  test::TempDir dir;
  const std::string f = (dir / "ascii.stl").string();
  write_bytes(f, "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 zero\n"
                 "   vertex 0 1 0\n  endloop\n endfacet\nendsolid t\n");
  expect_refused(dir, "mesh info " + f, f, "line 5: malformed vertex line");
}

TEST(MeshCliBadInput, NaNCoordinate) {
  test::TempDir dir;
  const std::string stl = (dir / "nan.stl").string();
  write_bytes(stl, "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 nan\n"
                   "   vertex 0 1 0\n  endloop\n endfacet\nendsolid t\n");
  expect_refused(dir, "mesh info " + stl, stl, "facet 1 has a NaN vertex");
  const std::string obj = (dir / "nan.obj").string();
  write_bytes(obj, "v 0 0 0\nv NaN 0 0\nv 0 1 0\nf 1 2 3\n");
  expect_refused(dir, "mesh prepare " + obj + " --out " + (dir / "o.stl").string(), obj,
                 "line 2: vertex 2 has a NaN coordinate");
}

TEST(MeshCliBadInput, ObjFaceIndexOutOfRange) {
  test::TempDir dir;
  const std::string f = (dir / "range.obj").string();
  write_bytes(f, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 7\n");
  expect_refused(dir, "mesh info " + f, f, "line 5: face index 7 out of range (3 vertices defined so far)");
  write_bytes(f, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n");
  expect_refused(dir, "mesh info " + f, f, "line 4: face index -4 out of range");
}

TEST(MeshCliBadInput, PlyWithAnUnsupportedPropertyType) {
  test::TempDir dir;
  const std::string f = (dir / "type.ply").string();
  write_bytes(f, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                 "property quad z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                 "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  expect_refused(dir, "mesh info " + f, f, "line 6: unsupported PLY property type 'quad'");
}

TEST(MeshCliBadInput, VtpWithNoPolys) {
  test::TempDir dir;
  const std::string f = (dir / "lines.vtp").string();
  write_bytes(f, "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\">\n<PolyData>\n"
                 "<Piece NumberOfPoints=\"3\" NumberOfPolys=\"0\">\n<Points>\n"
                 "<DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\">0 0 0 1 0 0 0 1 0"
                 "</DataArray>\n</Points>\n<Lines>\n<DataArray type=\"Int32\" Name=\"connectivity\" "
                 "format=\"ascii\">0 1</DataArray>\n<DataArray type=\"Int32\" Name=\"offsets\" "
                 "format=\"ascii\">2</DataArray>\n</Lines>\n</Piece>\n</PolyData>\n</VTKFile>\n");
  expect_refused(dir, "mesh info " + f + " --units m", f, "VTP has no Polys");
}

TEST(MeshCliBadInput, OutputPathInADirectoryThatDoesNotExist) {
  test::TempDir dir;
  write_mesh(dir / "ok.stl", make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d(10, 10, 10)));
  const std::string out = (dir / "no" / "such" / "dir" / "out.stl").string();
  expect_refused(dir, "mesh prepare " + (dir / "ok.stl").string() + " --out " + out, out, "does not exist");
  EXPECT_FALSE(fs::exists(dir / "no"));
}

}  // namespace
}  // namespace orthosim::mesh
