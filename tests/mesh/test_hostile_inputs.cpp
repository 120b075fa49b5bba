// Issue 10, hostile-input corpus for meshes and landmarks: each hand-made input with the
// expected one-line error (or the expected sane result), bounded time and memory.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "orthosim/anatomy/landmarks.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/measures.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/mesh/remesh.hpp"
#include "orthosim/mesh/weld.hpp"
#include "support/cli.hpp"

namespace orthosim::mesh {
namespace {

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(HostileMesh, BinaryStlClaimingTwoToThe32MinusOneTriangles) {
  std::string bytes(84 + 50, '\0');
  const std::uint32_t count = 0xFFFFFFFFu;
  std::memcpy(bytes.data() + 80, &count, 4);
  EXPECT_EQ(error_of([&] { parse_mesh(bytes, MeshFormat::stl, "huge.stl"); }),
            "huge.stl: binary STL header claims 4294967295 facets (214748364834 bytes) but the file has 134 bytes");
}

TEST(HostileMesh, AMillionIdenticalDegenerateAsciiTrianglesFinishAndAreRefused) {
  const std::string facet = "facet normal 0 0 0\nouter loop\nvertex 1 2 3\nvertex 1 2 3\nvertex 1 2 3\nendloop\nendfacet\n";
  std::string text = "solid many\n";
  text.reserve(text.size() + facet.size() * 1000000 + 16);
  for (int i = 0; i < 1000000; ++i) text += facet;
  text += "endsolid many\n";
  EXPECT_EQ(error_of([&] { parse_mesh(text, MeshFormat::stl, "many.stl"); }),
            "many.stl: contains no valid triangles (all are degenerate)");
  // Welded, the soup is one vertex and one degenerate face, which weld drops.
  TriangleMesh soup;
  soup.vertices.assign(3000, Eigen::Vector3d(1, 2, 3));
  for (std::int32_t i = 0; i < 1000; ++i) soup.triangles.push_back({3 * i, 3 * i + 1, 3 * i + 2});
  const WeldReport r = weld(soup);
  EXPECT_EQ(r.degenerate_faces_removed, 1000u);
  EXPECT_EQ(soup.triangle_count(), 0u);
}

TEST(HostileMesh, ObjWithOneHundredThousandVerticesOnOneFace) {
  std::string obj;
  const int n = 100000;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    obj.append("v ").append(std::to_string(50 * std::cos(a))).append(" ").append(std::to_string(50 * std::sin(a))).append(" 0\n");
  }
  obj += "f";
  for (int i = 1; i <= n; ++i) obj.append(" ").append(std::to_string(i));
  obj += "\n";
  TriangleMesh m = parse_mesh(obj, MeshFormat::obj, "disc.obj");
  EXPECT_EQ(m.triangle_count(), static_cast<std::size_t>(n - 2));
  weld(m);
  const MeshCheck k = check_mesh(m);
  EXPECT_FALSE(k.watertight());
  EXPECT_EQ(k.boundary_edges, static_cast<std::size_t>(n));
  EXPECT_NEAR(surface_area(m), M_PI * 2500, 1.0);
  EXPECT_NE(error_of([&] { orient(m, "disc.obj"); }).find("disc.obj: not watertight"), std::string::npos);
}

TEST(HostileMesh, PlyDeclaringMoreElementsThanTheFileHolds) {
  const std::string head =
      "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  EXPECT_EQ(error_of([&] { parse_mesh(head + std::string(36, '\0'), MeshFormat::ply, "big.ply"); }),
            "big.ply: PLY header declares 4000000000 vertex elements but only 36 bytes of data follow");
  // ascii: the data runs out long before the count.
  const std::string ascii =
      "ply\nformat ascii 1.0\nelement vertex 2000000000\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n";
  EXPECT_NE(error_of([&] { parse_mesh(ascii, MeshFormat::ply, "big.ply"); }).find("ends inside vertex 3 of 2000000000"),
            std::string::npos);
  // A list claiming 2^32−1 entries in a few bytes.
  std::string list = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                     "property float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n";
  list += std::string(36, '\0');
  const std::uint32_t huge = 0xFFFFFFFFu;
  list.append(reinterpret_cast<const char*>(&huge), 4);
  EXPECT_NE(error_of([&] { parse_mesh(list, MeshFormat::ply, "list.ply"); }).find("ends inside face 1 of 1"),
            std::string::npos);
}

TEST(HostileMesh, VtpWithMismatchedArrayLengths) {
  const std::string points_short =
      "<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"4\"><Points><DataArray "
      "NumberOfComponents=\"3\" format=\"ascii\">0 0 0 1 0 0 0 1 0</DataArray></Points><Polys><DataArray "
      "Name=\"connectivity\" format=\"ascii\">0 1 2</DataArray><DataArray Name=\"offsets\" "
      "format=\"ascii\">3</DataArray></Polys></Piece></PolyData></VTKFile>";
  EXPECT_EQ(error_of([&] { parse_mesh(points_short, MeshFormat::vtp, "a.vtp"); }),
            "a.vtp: line 1: Points has 9 numbers, expected 3 × NumberOfPoints = 12");
  const std::string offsets_long =
      "<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"3\"><Points><DataArray "
      "NumberOfComponents=\"3\" format=\"ascii\">0 0 0 1 0 0 0 1 0</DataArray></Points><Polys><DataArray "
      "Name=\"connectivity\" format=\"ascii\">0 1 2</DataArray><DataArray Name=\"offsets\" "
      "format=\"ascii\">3 6</DataArray></Polys></Piece></PolyData></VTKFile>";
  EXPECT_NE(error_of([&] { parse_mesh(offsets_long, MeshFormat::vtp, "b.vtp"); }).find("b.vtp: Polys offsets"),
            std::string::npos);
  const std::string bad_index =
      "<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"3\"><Points><DataArray "
      "NumberOfComponents=\"3\" format=\"ascii\">0 0 0 1 0 0 0 1 0</DataArray></Points><Polys><DataArray "
      "Name=\"connectivity\" format=\"ascii\">0 1 3</DataArray><DataArray Name=\"offsets\" "
      "format=\"ascii\">3</DataArray></Polys></Piece></PolyData></VTKFile>";
  EXPECT_EQ(error_of([&] { parse_mesh(bad_index, MeshFormat::vtp, "c.vtp"); }),
            "c.vtp: Polys cell 1 refers to point 3 but the piece has 3 points");
}

TEST(HostileMesh, HugeCoordinatesStayFiniteAndDenormalsAreDegenerate) {
  // A box 1e30 mm wide: a finite, valid solid, whose measures stay finite.
  TriangleMesh big = make_box(Eigen::Vector3d::Constant(-1e30), Eigen::Vector3d::Constant(1e30));
  const TriangleMesh back = parse_mesh(encode_mesh(big, MeshEncoding::stl_binary), MeshFormat::stl, "big.stl");
  TriangleMesh welded = back;
  weld(welded);
  const MeshCheck k = check_mesh(welded);
  EXPECT_TRUE(k.valid_solid());
  EXPECT_TRUE(std::isfinite(k.signed_volume_mm3));
  EXPECT_NEAR(k.signed_volume_mm3 / 8e90, 1.0, 1e-6);
  EXPECT_NE(error_of([&] { remesh_max_edge(welded, 4.0); }).find("would make about"), std::string::npos);
  // 1e300 overflows a float: writing that as STL is refused rather than writing infinities.
  EXPECT_NE(error_of([&] { encode_mesh(make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(1e300)),
                                       MeshEncoding::stl_binary); })
                .find("outside the float range"),
            std::string::npos);
  EXPECT_NE(error_of([&] { parse_mesh("v 1e999 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n", MeshFormat::obj, "inf.obj"); })
                .find("infinite coordinate"),
            std::string::npos);
  // Denormal corners: the area underflows to zero, so there is no valid triangle.
  EXPECT_EQ(error_of([&] {
              parse_mesh("v 0 0 0\nv 4e-320 0 0\nv 0 4e-320 0\nf 1 2 3\n", MeshFormat::obj, "tiny.obj");
            }),
            "tiny.obj: contains no valid triangles (all are degenerate)");
}

TEST(HostileMesh, InwardNormalsAreReportedAndFixedByPrepare) {
  test::TempDir dir;
  TriangleMesh m = make_icosphere(Eigen::Vector3d::Zero(), 20, 2);
  for (auto& t : m.triangles) std::swap(t[1], t[2]);
  write_mesh(dir / "inward.obj", m);
  const auto info = test::run_cli("mesh info " + (dir / "inward.obj").string());
  EXPECT_EQ(info.exit_code, 0);
  EXPECT_NE(info.out.find("outward oriented   no"), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("consistent faces   yes"), std::string::npos) << info.out;
  const auto prep = test::run_cli("mesh prepare " + (dir / "inward.obj").string() + " --out " + (dir / "o.stl").string());
  EXPECT_EQ(prep.exit_code, 0) << prep.err;
  EXPECT_NE(prep.err.find("faces were oriented inward"), std::string::npos);
  EXPECT_TRUE(check_mesh([&] { TriangleMesh o = read_mesh(dir / "o.stl"); weld(o); return o; }()).outward_oriented());
}

TEST(HostileMesh, BowTieVertexIsReportedNonManifold) {
  test::TempDir dir;
  // Two tetrahedra touching at one vertex (see test_checks.cpp).
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {10, 0, 0}, {0, 10, 0}, {0, 0, 10}, {-10, 0, 0}, {0, -10, 0}, {0, 0, -10}};
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}, {0, 4, 5}, {0, 6, 4}, {0, 5, 6}, {4, 6, 5}};
  write_mesh(dir / "bowtie.ply", m);
  const auto info = test::run_cli("mesh info " + (dir / "bowtie.ply").string() + " --json");
  ASSERT_EQ(info.exit_code, 0);
  EXPECT_NE(info.out.find("\"manifold\": false"), std::string::npos);
  EXPECT_NE(info.out.find("\"non_manifold_vertices\": 1"), std::string::npos);
  const auto prep = test::run_cli("mesh prepare " + (dir / "bowtie.ply").string() + " --out " + (dir / "o.stl").string());
  EXPECT_EQ(prep.exit_code, 0) << prep.err;
  EXPECT_NE(prep.err.find("1 bow-tie (non-manifold) vertices"), std::string::npos) << prep.err;
}

}  // namespace
}  // namespace orthosim::mesh

namespace orthosim::anatomy {
namespace {

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(HostileLandmarks, MarkupsDefectsEachGiveOneLine) {
  EXPECT_EQ(error_of([] { parse_markups_json(R"({"markups":[{"controlPoints":[{"position":[1,2,3]}]}]})", "a.mrk.json"); }),
            "a.mrk.json: markups[0].controlPoints[0] has no label");
  EXPECT_EQ(error_of([] {
              parse_markups_json(
                  R"({"markups":[{"controlPoints":[{"label":"HC","position":[1,2,3]},{"label":"HC","position":[1,2,3]}]}]})",
                  "b.mrk.json");
            }),
            "b.mrk.json: duplicate landmark 'HC'");
  // JSON has no NaN literal: a file holding one is not JSON (Slicer writes none).
  EXPECT_EQ(error_of([] { parse_markups_json(R"({"markups":[{"controlPoints":[{"label":"HC","position":[NaN,0,0]}]}]})", "c.mrk.json"); })
                .rfind("c.mrk.json: not valid JSON", 0),
            0u);
  EXPECT_NE(error_of([] { parse_landmarks_csv("HC,nan,0,0\n", "e.csv"); }).find("e.csv"), std::string::npos);
}

// Found by fuzz_markups: nlohmann::json throws out_of_range (406, "number overflow") for 1e999;
// the reader used to catch only parse_error, so a foreign exception escaped. The fuzzer's input
// is now part of tests/fuzz/corpus/markups/ (replayed by test_fuzz_corpus).
TEST(HostileLandmarks, NumberOverflowInMarkupsIsAnInputError) {
  EXPECT_EQ(error_of([] {
              parse_markups_json(R"({"markups":[{"controlPoints":[{"label":"HC","position":[1e999,0,0]}]}]})", "d.mrk.json");
            }).rfind("d.mrk.json: ", 0),
            0u);
}

TEST(HostileLandmarks, RasIsConvertedToLpsWithANote) {
  LandmarkReadNotes notes;
  const Landmarks lm = parse_markups_json(
      R"({"markups":[{"coordinateSystem":"RAS","controlPoints":[{"label":"FHC","position":[10,20,30]}]}]})", "r.mrk.json",
      &notes);
  EXPECT_EQ(lm.at("FHC"), Eigen::Vector3d(-10, -20, 30));
  ASSERT_EQ(notes.notes.size(), 1u);
  EXPECT_NE(notes.notes[0].find("RAS converted to LPS"), std::string::npos);
}

}  // namespace
}  // namespace orthosim::anatomy
