// Readers and writers: round trips per format, the STL binary/ASCII detection, units, and the
// defects each reader must refuse with a message naming the file and the defect.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "orthosim/core/error.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "support/cli.hpp"

namespace orthosim::mesh {
namespace {

/// A mesh whose coordinates are exact in float32 (so STL round trips are exact too).
TriangleMesh float_exact_mesh() {
  TriangleMesh m = make_icosphere(Eigen::Vector3d(1, 2, 3), 10.0, 2);
  for (auto& v : m.vertices) {
    // volatile: g++ 12's loop vectoriser drops a (double)(float) round trip at -O2.
    for (int k = 0; k < 3; ++k) {
      volatile float f = static_cast<float>(v[k]);
      v[k] = f;
    }
  }
  return m;
}

/// Same triangles corner by corner (a soup and its indexed original compare equal).
void expect_same_triangles(const TriangleMesh& a, const TriangleMesh& b) {
  ASSERT_EQ(a.triangle_count(), b.triangle_count());
  for (std::size_t t = 0; t < a.triangle_count(); ++t) {
    for (int k = 0; k < 3; ++k) ASSERT_EQ(a.corner(t, k), b.corner(t, k)) << "triangle " << t;
  }
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

TEST(MeshIo, EveryEncodingRoundTripsThroughTheParser) {
  const TriangleMesh m = float_exact_mesh();
  const std::pair<MeshEncoding, MeshFormat> cases[] = {
      {MeshEncoding::stl_binary, MeshFormat::stl}, {MeshEncoding::stl_ascii, MeshFormat::stl},
      {MeshEncoding::obj, MeshFormat::obj},        {MeshEncoding::ply_binary, MeshFormat::ply},
      {MeshEncoding::ply_ascii, MeshFormat::ply},  {MeshEncoding::vtp_ascii, MeshFormat::vtp}};
  for (const auto& [encoding, format] : cases) {
    SCOPED_TRACE(static_cast<int>(encoding));
    const TriangleMesh back = parse_mesh(encode_mesh(m, encoding), format, "mem");
    expect_same_triangles(m, back);
    if (format == MeshFormat::stl) {
      EXPECT_EQ(back.vertex_count(), 3 * m.triangle_count());  // STL is a triangle soup
    } else {
      EXPECT_EQ(back.vertices, m.vertices);
      EXPECT_EQ(back.triangles, m.triangles);
    }
  }
}

TEST(MeshIo, DoublePrecisionSurvivesTextAndPlyFormats) {
  const TriangleMesh m = make_icosphere(Eigen::Vector3d(0.1, 0.2, 0.3), 7.123456789, 1);
  for (const auto& [encoding, format] :
       {std::pair{MeshEncoding::obj, MeshFormat::obj}, std::pair{MeshEncoding::ply_binary, MeshFormat::ply},
        std::pair{MeshEncoding::ply_ascii, MeshFormat::ply}, std::pair{MeshEncoding::vtp_ascii, MeshFormat::vtp},
        std::pair{MeshEncoding::stl_ascii, MeshFormat::stl}}) {
    expect_same_triangles(m, parse_mesh(encode_mesh(m, encoding), format, "mem"));
  }
}

TEST(MeshIo, WriteThenReadFilesByExtensionCaseInsensitive) {
  test::TempDir dir;
  const TriangleMesh m = float_exact_mesh();
  for (const char* name : {"a.stl", "b.PLY", "c.Obj", "d.vtp"}) {
    write_mesh(dir / name, m);
    expect_same_triangles(m, read_mesh(dir / name));
  }
  EXPECT_THROW(write_mesh(dir / "x.off", m), InputError);
  EXPECT_THROW(write_mesh(dir / "missing" / "x.stl", m), InputError);
  EXPECT_FALSE(std::filesystem::exists(dir / "missing"));
}

TEST(MeshIo, BinaryStlStartingWithSolidIsStillBinary) {
  const TriangleMesh m = float_exact_mesh();
  std::string bytes = encode_mesh(m, MeshEncoding::stl_binary);
  std::memcpy(bytes.data(), "solid exported by a CAD tool", 28);
  expect_same_triangles(m, parse_mesh(bytes, MeshFormat::stl, "cad.stl"));
}

TEST(MeshIo, MetreUnitsScaleToMillimetres) {
  const TriangleMesh m = float_exact_mesh();
  const TriangleMesh mm = parse_mesh(encode_mesh(m, MeshEncoding::obj), MeshFormat::obj, "x", LengthUnit::metre);
  for (std::size_t v = 0; v < m.vertex_count(); ++v) EXPECT_EQ(mm.vertices[v], 1000.0 * m.vertices[v]);
}

TEST(MeshIo, ObjPolygonsAreFanTriangulatedAndNegativeIndicesResolve) {
  const std::string obj =
      "# a unit square as a quad and a triangle with relative indices\n"
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\n"
      "f 1/1/1 2/1/1 3/1/1 4/1/1\nv 0 0 1\nf -1 -4 -3\n";
  const TriangleMesh m = parse_mesh(obj, MeshFormat::obj, "q.obj");
  ASSERT_EQ(m.triangle_count(), 3u);
  EXPECT_EQ(m.triangles[0], (std::array<std::int32_t, 3>{0, 1, 2}));
  EXPECT_EQ(m.triangles[1], (std::array<std::int32_t, 3>{0, 2, 3}));
  EXPECT_EQ(m.triangles[2], (std::array<std::int32_t, 3>{4, 1, 2}));
}

TEST(MeshIo, DefectsAreInputErrorsNamingTheSourceAndTheDefect) {
  const TriangleMesh m = float_exact_mesh();
  const std::string stl = encode_mesh(m, MeshEncoding::stl_binary);
  auto msg = [&](std::string_view bytes, MeshFormat f) {
    return message_of([&] { parse_mesh(bytes, f, "in.x"); });
  };
  EXPECT_EQ(msg("", MeshFormat::stl), "in.x: file is empty");
  EXPECT_NE(msg(stl.substr(0, stl.size() - 1), MeshFormat::stl).find("header claims 320 facets"), std::string::npos);
  std::string nan_stl = stl;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(nan_stl.data() + 84 + 50 * 4 + 12 + 4, &nan, 4);
  EXPECT_EQ(msg(nan_stl, MeshFormat::stl), "in.x: facet 5 has a NaN vertex");
  EXPECT_EQ(msg("solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0\n", MeshFormat::stl),
            "in.x: line 4: malformed vertex line (expected 'vertex x y z')");
  EXPECT_NE(msg("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", MeshFormat::obj).find("line 4: face index 4 out of range"),
            std::string::npos);
  EXPECT_NE(msg("v 0 0 nan\n", MeshFormat::obj).find("NaN"), std::string::npos);
  EXPECT_NE(msg("ply\nformat ascii 1.0\nelement vertex 3\nproperty int128 x\nend_header\n", MeshFormat::ply)
                .find("line 4: unsupported PLY property type 'int128'"),
            std::string::npos);
  EXPECT_NE(msg("<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"0\"></Piece></PolyData></VTKFile>",
                MeshFormat::vtp)
                .find("no Polys"),
            std::string::npos);
  EXPECT_NE(msg("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", MeshFormat::obj).find("no valid triangles"),
            std::string::npos);
  EXPECT_EQ(msg("v 0 0 0\n", MeshFormat::obj), "in.x: contains no triangles");
}

TEST(MeshIo, PlyFaceIndicesMustBeIntegersAndVtpPolysNeedPoints) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1.5 2\n";
  EXPECT_NE(message_of([&] { parse_mesh(ply, MeshFormat::ply, "f.ply"); }).find("line 13: malformed number '1.5'"),
            std::string::npos);
  const std::string vtp =
      "<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"3000000000\"><Polys><DataArray "
      "Name=\"connectivity\" format=\"ascii\">0 1 2999999999</DataArray><DataArray Name=\"offsets\" "
      "format=\"ascii\">3</DataArray></Polys></Piece></PolyData></VTKFile>";
  EXPECT_EQ(message_of([&] { parse_mesh(vtp, MeshFormat::vtp, "p.vtp"); }),
            "p.vtp: a Piece has Polys but no Points before them");
}

TEST(MeshIo, HeaderCountsAreNotTrustedForAllocation) {
  // A PLY claiming 2^40 vertices with a few bytes of data must fail on the count, not allocate.
  const std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex 1099511627776\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n"
      "end_header\n0123456789";
  EXPECT_NE(message_of([&] { parse_mesh(ply, MeshFormat::ply, "big.ply"); }).find("declares 1099511627776 vertex"),
            std::string::npos);
  std::string stl(84, '\0');
  const std::uint32_t huge = 0xffffffffu;
  std::memcpy(stl.data() + 80, &huge, 4);
  EXPECT_NE(message_of([&] { parse_mesh(stl, MeshFormat::stl, "big.stl"); }).find("4294967295 facets"),
            std::string::npos);
}

}  // namespace
}  // namespace orthosim::mesh
