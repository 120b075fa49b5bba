#pragma once
// Mesh file readers and writers (docs/formats.md, "Mesh formats").
//
// Readers: STL (binary and ASCII, told apart by size consistency — a binary STL is exactly
// 84 + 50·N bytes for the N in its header — never by the word "solid", which binary exporters
// also write), OBJ (v/f, polygons fan-triangulated, negative indices), PLY (ascii and
// binary_little_endian; vertex x/y/z of any numeric type, face vertex_indices list), VTK XML
// PolyData .vtp (ascii DataArrays, as OpenSim Geometry files are; binary/appended refused).
// Every reader is safe on hostile input: nothing is allocated in proportion to a count a header
// claims before the bytes that back it are known to be there, and each defect is reported as
// InputError("<source>: <defect>") naming the line or facet where that applies.
//
// STL is read as a triangle soup (3 vertices per facet, as the file stores them: the
// "pre-compression" vertex count of Table 5-1); weld() (weld.hpp) merges them.
#include <filesystem>
#include <string>
#include <string_view>

#include "orthosim/core/units.hpp"
#include "orthosim/mesh/triangle_mesh.hpp"

namespace orthosim::mesh {

enum class MeshFormat { stl, obj, ply, vtp };

/// How encode_mesh() writes a mesh.
enum class MeshEncoding { stl_binary, stl_ascii, obj, ply_binary, ply_ascii, vtp_ascii };

/// The format for a path's extension (case-insensitive: .stl .obj .ply .vtp); InputError
/// naming the path otherwise.
MeshFormat mesh_format_from_path(const std::filesystem::path& path);

/// Parses a whole file's bytes. `source_name` names the input in errors. Coordinates are
/// multiplied by to_mm_factor(unit). Throws InputError for any defect, including a mesh with no
/// triangles or only degenerate ones and a non-finite coordinate. Never throws anything but
/// orthosim::Error (and std::bad_alloc) — the fuzz targets hold it to that.
TriangleMesh parse_mesh(std::string_view bytes, MeshFormat format, const std::string& source_name,
                        LengthUnit unit = LengthUnit::millimetre);

/// Reads a mesh file; format from the extension. InputError for a missing or empty file.
TriangleMesh read_mesh(const std::filesystem::path& path, LengthUnit unit = LengthUnit::millimetre);

/// The bytes of `mesh` in `encoding` (doubles written shortest-round-trip in text formats,
/// float32 in STL binary as the format demands, float64 in PLY binary).
std::string encode_mesh(const TriangleMesh& mesh, MeshEncoding encoding);

/// Writes `mesh` atomically (core/atomic_file.hpp): .stl → binary STL, .ply → binary PLY,
/// .obj → OBJ, .vtp → ascii VTP. InputError when the extension is unknown or the directory does
/// not exist; nothing is left at `path` on failure.
void write_mesh(const std::filesystem::path& path, const TriangleMesh& mesh);

}  // namespace orthosim::mesh
