#include "orthosim/mesh/io.hpp"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <vector>

#include <fmt/format.h>

#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/error.hpp"
#include "orthosim/core/parse_number.hpp"

namespace orthosim::mesh {
namespace fs = std::filesystem;

static_assert(std::endian::native == std::endian::little,
              "binary STL/PLY readers assume a little-endian host");

namespace {

// ---------------------------------------------------------------- text helpers

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; }

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) != std::tolower(static_cast<unsigned char>(b[i]))) {
      return false;
    }
  }
  return true;
}

/// Printable form of a token for an error message (bounded, control bytes escaped).
std::string quote(std::string_view token) {
  std::string out = "'";
  for (std::size_t i = 0; i < token.size() && i < 40; ++i) {
    const auto c = static_cast<unsigned char>(token[i]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      out += fmt::format("\\x{:02x}", c);
    }
  }
  if (token.size() > 40) out += "...";
  return out + "'";
}

/// Splits a line into whitespace-separated tokens (into a reused vector).
void split(std::string_view line, std::vector<std::string_view>& tokens) {
  tokens.clear();
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_space(line[i])) ++i;
    const std::size_t start = i;
    while (i < line.size() && !is_space(line[i])) ++i;
    if (i > start) tokens.push_back(line.substr(start, i - start));
  }
}

/// Iterates the lines of a text, counting them (1-based) for error messages.
class Lines {
 public:
  explicit Lines(std::string_view text) : text_(text) {}
  bool next(std::string_view& line) {
    if (pos_ >= text_.size()) return false;
    const std::size_t end = text_.find('\n', pos_);
    const std::size_t stop = end == std::string_view::npos ? text_.size() : end;
    line = text_.substr(pos_, stop - pos_);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    pos_ = end == std::string_view::npos ? text_.size() : end + 1;
    ++number_;
    return true;
  }
  std::size_t number() const { return number_; }
  std::size_t position() const { return pos_; }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  std::size_t number_ = 0;
};

Eigen::Vector3d scaled(double x, double y, double z, double factor) {
  return Eigen::Vector3d(x, y, z) * factor;
}

/// Rejects an index list that points outside the vertex array, a non-finite vertex, and a mesh
/// with no triangle of three distinct, non-coincident corners.
void validate(const TriangleMesh& mesh, const std::string& source, const char* vertex_word) {
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    if (!mesh.vertices[v].allFinite()) {
      const bool nan = mesh.vertices[v].hasNaN();
      throw InputError(source, fmt::format("{} {} has a {} coordinate", vertex_word, v + 1,
                                           nan ? "NaN" : "infinite"));
    }
  }
  if (mesh.triangles.empty()) throw InputError(source, "contains no triangles");
  const auto n = static_cast<std::int32_t>(mesh.vertices.size());
  bool any_valid = false;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tri = mesh.triangles[t];
    for (const std::int32_t i : tri) {
      if (i < 0 || i >= n) {
        throw InputError(source, fmt::format("face {} refers to vertex {} but there are {} vertices",
                                             t + 1, static_cast<long long>(i) + 1, n));
      }
    }
    if (!any_valid && tri[0] != tri[1] && tri[1] != tri[2] && tri[0] != tri[2] &&
        mesh.scaled_normal(t).squaredNorm() > 0.0) {
      any_valid = true;
    }
  }
  if (!any_valid) throw InputError(source, "contains no valid triangles (all are degenerate)");
}

std::int32_t checked_index(long long index, const std::string& source, std::string_view where) {
  if (index < 0 || index > std::numeric_limits<std::int32_t>::max()) {
    throw InputError(source, fmt::format("{}: vertex index {} out of range", where, index));
  }
  return static_cast<std::int32_t>(index);
}

/// Fan triangulation of a polygon (v0, v1, v2), (v0, v2, v3), ... keeps its orientation.
void add_fan(TriangleMesh& mesh, const std::vector<std::int32_t>& polygon) {
  for (std::size_t k = 1; k + 1 < polygon.size(); ++k) {
    mesh.triangles.push_back({polygon[0], polygon[k], polygon[k + 1]});
  }
}

// ---------------------------------------------------------------- STL

constexpr std::size_t kStlHeader = 84;
constexpr std::size_t kStlFacet = 50;

TriangleMesh parse_stl_binary(std::string_view bytes, std::uint32_t count, double factor) {
  TriangleMesh mesh;
  // The caller checked bytes.size() == 84 + 50·count, so this allocation is backed by data.
  mesh.vertices.resize(static_cast<std::size_t>(count) * 3);
  mesh.triangles.resize(count);
  const char* p = bytes.data() + kStlHeader;
  for (std::uint32_t f = 0; f < count; ++f, p += kStlFacet) {
    float xyz[9];
    std::memcpy(xyz, p + 12, sizeof xyz);  // skip the stored normal: recomputed from the corners
    for (int c = 0; c < 3; ++c) {
      mesh.vertices[3 * std::size_t{f} + c] =
          scaled(xyz[3 * c], xyz[3 * c + 1], xyz[3 * c + 2], factor);
    }
    const auto base = static_cast<std::int32_t>(3 * f);
    mesh.triangles[f] = {base, base + 1, base + 2};
  }
  return mesh;
}

TriangleMesh parse_stl_ascii(std::string_view text, const std::string& source, double factor) {
  TriangleMesh mesh;
  Lines lines(text);
  std::string_view line;
  std::vector<std::string_view> tok;
  enum class State { outside, in_solid, in_facet, in_loop, after_loop };
  State state = State::outside;
  int corners = 0;
  std::size_t facets = 0;
  auto fail = [&](const std::string& what) {
    throw InputError(source, fmt::format("line {}: {}", lines.number(), what));
  };
  while (lines.next(line)) {
    split(line, tok);
    if (tok.empty()) continue;
    const std::string key = lower(tok[0]);
    switch (state) {
      case State::outside:
        if (key != "solid") fail("expected 'solid', found " + quote(tok[0]));
        state = State::in_solid;
        break;
      case State::in_solid:
        if (key == "endsolid") {
          state = State::outside;
        } else if (key == "facet") {
          state = State::in_facet;
        } else {
          fail("expected 'facet' or 'endsolid', found " + quote(tok[0]));
        }
        break;
      case State::in_facet:
        if (key != "outer" || tok.size() < 2 || lower(tok[1]) != "loop") {
          fail("expected 'outer loop', found " + quote(tok[0]));
        }
        state = State::in_loop;
        corners = 0;
        break;
      case State::in_loop:
        if (key == "vertex") {
          std::optional<double> x, y, z;
          if (tok.size() == 4) {
            x = parse_double(tok[1], NonFinite::accept);
            y = parse_double(tok[2], NonFinite::accept);
            z = parse_double(tok[3], NonFinite::accept);
          }
          if (!x || !y || !z) fail("malformed vertex line (expected 'vertex x y z')");
          if (corners == 3) fail("facet has more than 3 vertices");
          mesh.vertices.push_back(scaled(*x, *y, *z, factor));
          ++corners;
        } else if (key == "endloop") {
          if (corners != 3) fail(fmt::format("facet has {} vertices, expected 3", corners));
          const auto base = static_cast<std::int32_t>(mesh.vertices.size() - 3);
          mesh.triangles.push_back({base, base + 1, base + 2});
          ++facets;
          if (!mesh.vertices[base].allFinite() || !mesh.vertices[base + 1].allFinite() ||
              !mesh.vertices[base + 2].allFinite()) {
            const bool nan = mesh.vertices[base].hasNaN() || mesh.vertices[base + 1].hasNaN() ||
                             mesh.vertices[base + 2].hasNaN();
            throw InputError(source, fmt::format("line {}: facet {} has a {} vertex", lines.number(),
                                                 facets, nan ? "NaN" : "infinite"));
          }
          state = State::after_loop;
        } else {
          fail("expected 'vertex' or 'endloop', found " + quote(tok[0]));
        }
        break;
      case State::after_loop:
        if (key != "endfacet") fail("expected 'endfacet', found " + quote(tok[0]));
        state = State::in_solid;
        break;
    }
  }
  if (state == State::in_facet || state == State::in_loop || state == State::after_loop) {
    throw InputError(source, "ends inside a facet (truncated ASCII STL)");
  }
  if (state == State::in_solid && facets == 0) {
    throw InputError(source, "ends without 'endsolid' (truncated ASCII STL)");
  }
  return mesh;
}

TriangleMesh parse_stl(std::string_view bytes, const std::string& source, double factor) {
  if (bytes.size() >= kStlHeader) {
    std::uint32_t count = 0;
    std::memcpy(&count, bytes.data() + 80, sizeof count);
    if (bytes.size() == kStlHeader + kStlFacet * std::uint64_t{count}) {
      TriangleMesh mesh = parse_stl_binary(bytes, count, factor);
      for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
        if (!mesh.vertices[v].allFinite()) {
          throw InputError(source, fmt::format("facet {} has a {} vertex", v / 3 + 1,
                                               mesh.vertices[v].hasNaN() ? "NaN" : "infinite"));
        }
      }
      return mesh;
    }
  }
  // Not a consistent binary STL. ASCII STL is text starting with "solid"; a binary file whose
  // header happens to start with "solid" still contains bytes no text has.
  std::size_t first = 0;
  while (first < bytes.size() && is_space(bytes[first])) ++first;
  const bool starts_solid = bytes.size() - first >= 5 && iequals(bytes.substr(first, 5), "solid");
  const bool has_nul = std::memchr(bytes.data(), '\0', bytes.size()) != nullptr;
  if (starts_solid && !has_nul) return parse_stl_ascii(bytes, source, factor);
  if (bytes.size() < kStlHeader) {
    throw InputError(source, fmt::format("{} bytes is too short for a binary STL (84-byte header) "
                                         "and it is not an ASCII STL",
                                         bytes.size()));
  }
  std::uint32_t count = 0;
  std::memcpy(&count, bytes.data() + 80, sizeof count);
  throw InputError(source, fmt::format("binary STL header claims {} facets ({} bytes) but the file "
                                       "has {} bytes",
                                       count, kStlHeader + kStlFacet * std::uint64_t{count},
                                       bytes.size()));
}

// ---------------------------------------------------------------- OBJ

TriangleMesh parse_obj(std::string_view text, const std::string& source, double factor) {
  TriangleMesh mesh;
  Lines lines(text);
  std::string_view line;
  std::vector<std::string_view> tok;
  std::vector<std::int32_t> polygon;
  while (lines.next(line)) {
    split(line, tok);
    if (tok.empty() || tok[0].front() == '#') continue;
    const std::string where = fmt::format("line {}", lines.number());
    if (tok[0] == "v") {
      if (tok.size() < 4 || tok.size() > 8) {
        throw InputError(source, where + ": malformed vertex line (expected 'v x y z')");
      }
      // Non-finite coordinates are read, then refused by validate() naming the vertex.
      const auto x = parse_double(tok[1], NonFinite::accept), y = parse_double(tok[2], NonFinite::accept),
                 z = parse_double(tok[3], NonFinite::accept);
      if (!x || !y || !z) throw InputError(source, where + ": malformed vertex line (expected 'v x y z')");
      if (!std::isfinite(*x) || !std::isfinite(*y) || !std::isfinite(*z)) {
        const bool nan = std::isnan(*x) || std::isnan(*y) || std::isnan(*z);
        throw InputError(source, fmt::format("{}: vertex {} has a {} coordinate", where,
                                             mesh.vertices.size() + 1, nan ? "NaN" : "infinite"));
      }
      mesh.vertices.push_back(scaled(*x, *y, *z, factor));
    } else if (tok[0] == "f") {
      if (tok.size() < 4) throw InputError(source, where + ": face with fewer than 3 vertices");
      polygon.clear();
      for (std::size_t k = 1; k < tok.size(); ++k) {
        // "i", "i/t", "i//n", "i/t/n": the position index is before the first slash.
        const std::string_view ref = tok[k].substr(0, tok[k].find('/'));
        const auto index = parse_integer(ref);
        if (!index) throw InputError(source, where + ": malformed face index " + quote(tok[k]));
        const auto n = static_cast<long long>(mesh.vertices.size());
        // OBJ indices are 1-based; negative ones count back from the last vertex defined.
        const long long resolved = *index > 0 ? *index - 1 : n + *index;
        if (*index == 0 || resolved < 0 || resolved >= n) {
          throw InputError(source, fmt::format("{}: face index {} out of range ({} vertices defined "
                                               "so far)",
                                               where, *index, n));
        }
        polygon.push_back(checked_index(resolved, source, where));
      }
      add_fan(mesh, polygon);
    }
    // vt, vn, g, o, s, usemtl, mtllib, l, p ...: not geometry we use.
  }
  return mesh;
}

// ---------------------------------------------------------------- PLY

enum class PlyType { int8, uint8, int16, uint16, int32, uint32, float32, float64 };

std::optional<PlyType> ply_type(std::string_view name) {
  if (name == "char" || name == "int8") return PlyType::int8;
  if (name == "uchar" || name == "uint8") return PlyType::uint8;
  if (name == "short" || name == "int16") return PlyType::int16;
  if (name == "ushort" || name == "uint16") return PlyType::uint16;
  if (name == "int" || name == "int32") return PlyType::int32;
  if (name == "uint" || name == "uint32") return PlyType::uint32;
  if (name == "float" || name == "float32") return PlyType::float32;
  if (name == "double" || name == "float64") return PlyType::float64;
  return std::nullopt;
}

std::size_t ply_size(PlyType t) {
  switch (t) {
    case PlyType::int8:
    case PlyType::uint8: return 1;
    case PlyType::int16:
    case PlyType::uint16: return 2;
    case PlyType::int32:
    case PlyType::uint32:
    case PlyType::float32: return 4;
    case PlyType::float64: return 8;
  }
  return 1;
}

bool ply_is_integer(PlyType t) { return t != PlyType::float32 && t != PlyType::float64; }

template <typename T>
T load(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

double ply_load(PlyType t, const char* p) {
  switch (t) {
    case PlyType::int8: return load<std::int8_t>(p);
    case PlyType::uint8: return load<std::uint8_t>(p);
    case PlyType::int16: return load<std::int16_t>(p);
    case PlyType::uint16: return load<std::uint16_t>(p);
    case PlyType::int32: return load<std::int32_t>(p);
    case PlyType::uint32: return load<std::uint32_t>(p);
    case PlyType::float32: return load<float>(p);
    case PlyType::float64: return load<double>(p);
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::float32;
  bool is_list = false;
  PlyType count_type = PlyType::uint8;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

class PlyReader {
 public:
  PlyReader(std::string_view bytes, const std::string& source, double factor)
      : bytes_(bytes), source_(source), factor_(factor) {}

  TriangleMesh read() {
    parse_header();
    if (binary_) {
      read_binary();
    } else {
      read_ascii();
    }
    return std::move(mesh_);
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw InputError(source_, what); }

  void parse_header() {
    Lines lines(bytes_);
    std::string_view line;
    std::vector<std::string_view> tok;
    if (!lines.next(line) || line != "ply") fail("not a PLY file (first line is not 'ply')");
    bool have_format = false;
    while (true) {
      if (!lines.next(line)) fail("PLY header has no 'end_header'");
      const std::string where = fmt::format("line {}", lines.number());
      split(line, tok);
      if (tok.empty()) continue;
      if (tok[0] == "end_header") break;
      if (tok[0] == "comment" || tok[0] == "obj_info") continue;
      if (tok[0] == "format") {
        if (tok.size() != 3) fail(where + ": malformed format line");
        if (tok[1] == "ascii") {
          binary_ = false;
        } else if (tok[1] == "binary_little_endian") {
          binary_ = true;
        } else if (tok[1] == "binary_big_endian") {
          fail(where + ": binary_big_endian PLY is not supported (use ascii or binary_little_endian)");
        } else {
          fail(where + ": unknown PLY format " + quote(tok[1]));
        }
        have_format = true;
      } else if (tok[0] == "element") {
        if (tok.size() != 3) fail(where + ": malformed element line (expected 'element NAME COUNT')");
        const auto count = parse_integer(tok[2]);
        if (!count || *count < 0) fail(where + ": malformed element count " + quote(tok[2]));
        elements_.push_back({std::string(tok[1]), static_cast<std::uint64_t>(*count), {}});
      } else if (tok[0] == "property") {
        if (elements_.empty()) fail(where + ": property before any element");
        PlyProperty prop;
        if (tok.size() >= 2 && tok[1] == "list") {
          if (tok.size() != 5) fail(where + ": malformed list property");
          const auto ct = ply_type(tok[2]);
          const auto it = ply_type(tok[3]);
          if (!ct) fail(where + ": unsupported PLY property type " + quote(tok[2]));
          if (!it) fail(where + ": unsupported PLY property type " + quote(tok[3]));
          if (!ply_is_integer(*ct)) fail(where + ": list count type must be an integer type");
          prop.is_list = true;
          prop.count_type = *ct;
          prop.type = *it;
          prop.name = std::string(tok[4]);
        } else {
          if (tok.size() != 3) fail(where + ": malformed property line");
          const auto t = ply_type(tok[1]);
          if (!t) fail(where + ": unsupported PLY property type " + quote(tok[1]));
          prop.type = *t;
          prop.name = std::string(tok[2]);
        }
        elements_.back().properties.push_back(prop);
      } else {
        fail(where + ": unexpected PLY header keyword " + quote(tok[0]));
      }
    }
    if (!have_format) fail("PLY header has no format line");
    data_ = lines.position();
    for (std::size_t e = 0; e < elements_.size(); ++e) {
      const PlyElement& el = elements_[e];
      if (el.name == "vertex") {
        vertex_element_ = e;
        for (std::size_t p = 0; p < el.properties.size(); ++p) {
          const PlyProperty& prop = el.properties[p];
          int* slot = prop.name == "x" ? &xyz_[0] : prop.name == "y" ? &xyz_[1] : prop.name == "z" ? &xyz_[2] : nullptr;
          if (slot) {
            if (prop.is_list) fail("vertex property '" + prop.name + "' is a list");
            *slot = static_cast<int>(p);
          }
        }
        if (xyz_[0] < 0 || xyz_[1] < 0 || xyz_[2] < 0) fail("PLY vertex element lacks x, y or z");
      } else if (el.name == "face") {
        face_element_ = e;
        for (std::size_t p = 0; p < el.properties.size(); ++p) {
          const PlyProperty& prop = el.properties[p];
          if (prop.name == "vertex_indices" || prop.name == "vertex_index") {
            if (!prop.is_list || !ply_is_integer(prop.type)) {
              fail("face property '" + prop.name + "' must be a list of integers");
            }
            index_property_ = static_cast<int>(p);
          }
        }
        if (index_property_ < 0) fail("PLY face element has no vertex_indices list");
      }
    }
    if (!vertex_element_) fail("PLY file has no vertex element");
    if (!face_element_) fail("PLY file has no face element (a point cloud, not a mesh)");
  }

  void finish_polygon(std::uint64_t face_number) {
    if (polygon_.size() < 3) {
      fail(fmt::format("face {} has {} vertices, fewer than 3", face_number + 1, polygon_.size()));
    }
    add_fan(mesh_, polygon_);
  }

  std::int32_t face_index(double value, std::uint64_t face_number) const {
    const double limit = static_cast<double>(elements_[*vertex_element_].count);
    if (!(value >= 0 && value < limit)) {
      fail(fmt::format("face {} refers to vertex {} but there are {} vertices", face_number + 1,
                       value, elements_[*vertex_element_].count));
    }
    return static_cast<std::int32_t>(value);
  }

  void read_binary() {
    const char* p = bytes_.data() + data_;
    const char* end = bytes_.data() + bytes_.size();
    auto need = [&](std::size_t n, const PlyElement& el, std::uint64_t i) {
      if (static_cast<std::size_t>(end - p) < n) {
        fail(fmt::format("binary PLY data ends inside {} {} of {} (truncated file)", el.name, i + 1,
                         el.count));
      }
    };
    for (std::size_t e = 0; e < elements_.size(); ++e) {
      const PlyElement& el = elements_[e];
      // Bytes one element needs at least: every scalar plus every list's count.
      std::size_t minimum = 0;
      for (const PlyProperty& prop : el.properties) minimum += ply_size(prop.is_list ? prop.count_type : prop.type);
      const auto remaining = static_cast<std::uint64_t>(end - p);
      if (minimum > 0 && el.count > remaining / minimum) {
        fail(fmt::format("PLY header declares {} {} elements but only {} bytes of data follow",
                         el.count, el.name, remaining));
      }
      if (minimum == 0) continue;  // an element without properties occupies no bytes
      const bool is_vertex = e == vertex_element_;
      const bool is_face = e == face_element_;
      if (is_vertex) {
        if (el.count > static_cast<std::uint64_t>(std::numeric_limits<std::int32_t>::max())) {
          fail(fmt::format("PLY header declares {} vertices, more than the {} supported", el.count, std::numeric_limits<std::int32_t>::max()));
        }
        mesh_.vertices.reserve(el.count);
      }
      if (is_face) mesh_.triangles.reserve(el.count);
      for (std::uint64_t i = 0; i < el.count; ++i) {
        double xyz[3] = {0, 0, 0};
        for (std::size_t pi = 0; pi < el.properties.size(); ++pi) {
          const PlyProperty& prop = el.properties[pi];
          if (!prop.is_list) {
            const std::size_t sz = ply_size(prop.type);
            need(sz, el, i);
            if (is_vertex) {
              for (int k = 0; k < 3; ++k) {
                if (xyz_[k] == static_cast<int>(pi)) xyz[k] = ply_load(prop.type, p);
              }
            }
            p += sz;
            continue;
          }
          const std::size_t csz = ply_size(prop.count_type);
          need(csz, el, i);
          const double count_value = ply_load(prop.count_type, p);
          p += csz;
          if (count_value < 0) fail(fmt::format("{} {} has a negative list length", el.name, i + 1));
          const auto count = static_cast<std::uint64_t>(count_value);
          const std::size_t isz = ply_size(prop.type);
          if (count > static_cast<std::uint64_t>(end - p) / isz) need(SIZE_MAX, el, i);
          const bool indices = is_face && static_cast<int>(pi) == index_property_;
          if (indices) {
            polygon_.clear();
            for (std::uint64_t k = 0; k < count; ++k) {
              polygon_.push_back(face_index(ply_load(prop.type, p + k * isz), i));
            }
            finish_polygon(i);
          }
          p += count * isz;
        }
        if (is_vertex) mesh_.vertices.push_back(scaled(xyz[0], xyz[1], xyz[2], factor_));
      }
    }
  }

  void read_ascii() {
    std::string_view body = bytes_.substr(data_);
    Lines lines(body);
    std::string_view line;
    std::vector<std::string_view> tok;
    std::size_t header_lines = 0;
    for (char c : bytes_.substr(0, data_)) header_lines += c == '\n';
    std::size_t cursor = 0;  // next token of the current line
    auto where = [&] { return fmt::format("line {}", header_lines + lines.number()); };
    // The next whitespace-separated token, crossing line ends (PLY ascii does not require one
    // element per line, although every writer does that).
    auto next_token = [&](const PlyElement& el, std::uint64_t i) -> std::string_view {
      while (cursor >= tok.size()) {
        if (!lines.next(line)) {
          fail(fmt::format("ascii PLY data ends inside {} {} of {} (truncated file)", el.name, i + 1,
                           el.count));
        }
        split(line, tok);
        cursor = 0;
      }
      return tok[cursor++];
    };
    for (std::size_t e = 0; e < elements_.size(); ++e) {
      const PlyElement& el = elements_[e];
      if (el.properties.empty()) continue;  // no tokens to read, however large the count
      const bool is_vertex = e == vertex_element_;
      const bool is_face = e == face_element_;
      if (is_vertex && el.count > static_cast<std::uint64_t>(std::numeric_limits<std::int32_t>::max())) {
        fail(fmt::format("PLY header declares {} vertices, more than the {} supported", el.count, std::numeric_limits<std::int32_t>::max()));
      }
      // Each element takes at least two bytes of text: bound the reservation by the data size.
      const std::uint64_t plausible = std::min<std::uint64_t>(el.count, body.size() / 2 + 1);
      if (is_vertex) mesh_.vertices.reserve(plausible);
      if (is_face) mesh_.triangles.reserve(plausible);
      for (std::uint64_t i = 0; i < el.count; ++i) {
        double xyz[3] = {0, 0, 0};
        for (std::size_t pi = 0; pi < el.properties.size(); ++pi) {
          const PlyProperty& prop = el.properties[pi];
          if (!prop.is_list) {
            const std::string_view t = next_token(el, i);
            const auto value = parse_double(t, NonFinite::accept);
            if (!value) fail(where() + ": malformed number " + quote(t) + " in " + el.name);
            if (is_vertex) {
              for (int k = 0; k < 3; ++k) {
                if (xyz_[k] == static_cast<int>(pi)) xyz[k] = *value;
              }
            }
            continue;
          }
          const std::string_view ct = next_token(el, i);
          const auto count = parse_integer(ct);
          if (!count || *count < 0) fail(where() + ": malformed list length " + quote(ct));
          const bool indices = is_face && static_cast<int>(pi) == index_property_;
          if (indices) polygon_.clear();
          for (long long k = 0; k < *count; ++k) {
            const std::string_view t = next_token(el, i);
            std::optional<double> value;
            if (ply_is_integer(prop.type)) {
              if (const auto integer = parse_integer(t)) value = static_cast<double>(*integer);
            } else {
              value = parse_double(t, NonFinite::accept);
            }
            if (!value) fail(where() + ": malformed number " + quote(t) + " in " + el.name);
            if (indices) polygon_.push_back(face_index(*value, i));
          }
          if (indices) finish_polygon(i);
        }
        if (is_vertex) mesh_.vertices.push_back(scaled(xyz[0], xyz[1], xyz[2], factor_));
      }
    }
  }

  std::string_view bytes_;
  const std::string& source_;
  double factor_;
  bool binary_ = false;
  std::size_t data_ = 0;
  std::vector<PlyElement> elements_;
  std::optional<std::size_t> vertex_element_, face_element_;
  int xyz_[3] = {-1, -1, -1};
  int index_property_ = -1;
  std::vector<std::int32_t> polygon_;
  TriangleMesh mesh_;
};

// ---------------------------------------------------------------- VTP (VTK XML PolyData)

struct XmlTag {
  std::string name;  // without '/'
  bool closing = false;
  bool self_closing = false;
  std::vector<std::pair<std::string, std::string>> attributes;
  std::size_t end = 0;  // offset just past '>'

  const std::string* attribute(std::string_view key) const {
    for (const auto& [k, v] : attributes) {
      if (k == key) return &v;
    }
    return nullptr;
  }
};

/// A minimal XML scanner: enough for VTK's files (elements, attributes, text), no DTDs.
class XmlScanner {
 public:
  XmlScanner(std::string_view text, const std::string& source) : text_(text), source_(source) {}

  /// The next tag at or after the cursor; false at the end of the text.
  bool next(XmlTag& tag) {
    while (true) {
      const std::size_t lt = text_.find('<', pos_);
      if (lt == std::string_view::npos) return false;
      if (text_.substr(lt, 4) == "<!--") {
        const std::size_t close = text_.find("-->", lt + 4);
        if (close == std::string_view::npos) fail(lt, "unterminated XML comment");
        pos_ = close + 3;
        continue;
      }
      if (text_.substr(lt, 2) == "<?" || text_.substr(lt, 2) == "<!") {
        const std::size_t close = text_.find('>', lt);
        if (close == std::string_view::npos) fail(lt, "unterminated XML declaration");
        pos_ = close + 1;
        continue;
      }
      parse_tag(lt, tag);
      pos_ = tag.end;
      return true;
    }
  }

  /// Text from the cursor to the next '<'.
  std::string_view text() const {
    const std::size_t lt = text_.find('<', pos_);
    return text_.substr(pos_, (lt == std::string_view::npos ? text_.size() : lt) - pos_);
  }
  std::size_t line_at(std::size_t offset) const {
    return 1 + static_cast<std::size_t>(std::count(text_.begin(), text_.begin() + static_cast<std::ptrdiff_t>(offset), '\n'));
  }
  std::size_t position() const { return pos_; }

 private:
  [[noreturn]] void fail(std::size_t offset, const std::string& what) const {
    throw InputError(source_, fmt::format("line {}: {}", line_at(offset), what));
  }

  void parse_tag(std::size_t lt, XmlTag& tag) {
    tag = XmlTag{};
    std::size_t i = lt + 1;
    if (i < text_.size() && text_[i] == '/') {
      tag.closing = true;
      ++i;
    }
    const std::size_t name_start = i;
    while (i < text_.size() && !is_space(text_[i]) && text_[i] != '>' && text_[i] != '/') ++i;
    tag.name = std::string(text_.substr(name_start, i - name_start));
    if (tag.name.empty()) fail(lt, "malformed XML tag");
    while (true) {
      while (i < text_.size() && is_space(text_[i])) ++i;
      if (i >= text_.size()) fail(lt, "unterminated XML tag <" + tag.name + ">");
      if (text_[i] == '>') {
        tag.end = i + 1;
        return;
      }
      if (text_[i] == '/') {
        if (i + 1 >= text_.size() || text_[i + 1] != '>') fail(lt, "malformed XML tag <" + tag.name + ">");
        tag.self_closing = true;
        tag.end = i + 2;
        return;
      }
      const std::size_t key_start = i;
      while (i < text_.size() && !is_space(text_[i]) && text_[i] != '=' && text_[i] != '>' && text_[i] != '/') ++i;
      const std::string key(text_.substr(key_start, i - key_start));
      while (i < text_.size() && is_space(text_[i])) ++i;
      if (key.empty() || i >= text_.size() || text_[i] != '=') {
        fail(lt, "malformed attribute in XML tag <" + tag.name + ">");
      }
      ++i;
      while (i < text_.size() && is_space(text_[i])) ++i;
      if (i >= text_.size() || (text_[i] != '"' && text_[i] != '\'')) {
        fail(lt, "unquoted attribute value in XML tag <" + tag.name + ">");
      }
      const char quote_char = text_[i++];
      const std::size_t close = text_.find(quote_char, i);
      if (close == std::string_view::npos) fail(lt, "unterminated attribute value in <" + tag.name + ">");
      tag.attributes.emplace_back(key, std::string(text_.substr(i, close - i)));
      i = close + 1;
    }
  }

  std::string_view text_;
  const std::string& source_;
  std::size_t pos_ = 0;
};

TriangleMesh parse_vtp(std::string_view text, const std::string& source, double factor) {
  XmlScanner xml(text, source);
  XmlTag tag;
  TriangleMesh mesh;
  bool saw_polydata = false, saw_polys = false;
  std::vector<std::string> stack;
  std::size_t piece_offset = 0;  // vertices of earlier <Piece>s
  std::size_t piece_points = 0;
  bool piece_has_points = false;
  std::vector<double> numbers;
  std::vector<long long> connectivity, offsets;
  std::vector<std::int32_t> polygon;
  std::vector<std::string_view> tok;

  auto read_numbers = [&](const XmlTag& array, std::size_t tag_offset, auto& out, bool integer) {
    const std::string* format = array.attribute("format");
    const std::string name = array.attribute("Name") ? *array.attribute("Name") : std::string("?");
    if (format && *format != "ascii") {
      throw InputError(source, fmt::format("line {}: DataArray '{}' is in {} format; only ascii VTP "
                                           "is supported (save the file with ascii data)",
                                           xml.line_at(tag_offset), name, *format));
    }
    out.clear();
    if (array.self_closing) return;
    split(xml.text(), tok);
    for (const std::string_view t : tok) {
      if (integer) {
        const auto v = parse_integer(t);
        if (!v) throw InputError(source, fmt::format("line {}: DataArray '{}' has a malformed integer {}",
                                                     xml.line_at(tag_offset), name, quote(t)));
        out.push_back(*v);
      } else {
        const auto v = parse_double(t, NonFinite::accept);
        if (!v) throw InputError(source, fmt::format("line {}: DataArray '{}' has a malformed number {}",
                                                     xml.line_at(tag_offset), name, quote(t)));
        out.push_back(*v);
      }
    }
  };

  while (true) {
    const std::size_t tag_offset = xml.position();
    if (!xml.next(tag)) break;
    if (tag.closing) {
      if (stack.empty() || stack.back() != tag.name) {
        throw InputError(source, fmt::format("line {}: unexpected </{}>", xml.line_at(tag_offset), tag.name));
      }
      stack.pop_back();
      continue;
    }
    const std::string parent = stack.empty() ? std::string() : stack.back();
    if (tag.name == "VTKFile") {
      const std::string* type = tag.attribute("type");
      if (type && *type != "PolyData") {
        throw InputError(source, "VTK file of type '" + *type + "', expected PolyData");
      }
      const std::string* compressor = tag.attribute("compressor");
      (void)compressor;  // only matters for binary arrays, which are refused anyway
    } else if (tag.name == "PolyData") {
      saw_polydata = true;
    } else if (tag.name == "AppendedData") {
      // Only refused when Points/Polys reference it (format="appended" on their arrays).
    } else if (tag.name == "Piece") {
      piece_offset = mesh.vertices.size();
      const std::string* n = tag.attribute("NumberOfPoints");
      const auto count = n ? parse_integer(*n) : std::optional<long long>(0);
      if (!count || *count < 0) throw InputError(source, "Piece has a malformed NumberOfPoints");
      piece_points = static_cast<std::size_t>(*count);
      piece_has_points = false;
    } else if (tag.name == "DataArray" && parent == "Points") {
      read_numbers(tag, tag_offset, numbers, false);
      const std::string* comps = tag.attribute("NumberOfComponents");
      if (comps && *comps != "3") throw InputError(source, "Points DataArray must have 3 components");
      if (numbers.size() % 3 != 0 || numbers.size() / 3 != piece_points) {
        throw InputError(source, fmt::format("line {}: Points has {} numbers, expected 3 × "
                                             "NumberOfPoints = {}",
                                             xml.line_at(tag_offset), numbers.size(), 3 * piece_points));
      }
      if (piece_offset + piece_points > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
        throw InputError(source, "too many points");
      }
      for (std::size_t i = 0; i < piece_points; ++i) {
        mesh.vertices.push_back(scaled(numbers[3 * i], numbers[3 * i + 1], numbers[3 * i + 2], factor));
      }
      piece_has_points = true;
    } else if (tag.name == "DataArray" && parent == "Polys") {
      const std::string* name = tag.attribute("Name");
      if (name && *name == "connectivity") {
        read_numbers(tag, tag_offset, connectivity, true);
      } else if (name && *name == "offsets") {
        read_numbers(tag, tag_offset, offsets, true);
      }
    } else if (tag.name == "Polys") {
      connectivity.clear();
      offsets.clear();
    }
    if (tag.name == "Polys" && tag.self_closing) {
      // <Polys/>: an empty cell array, equivalent to no Polys.
    } else if (!tag.self_closing) {
      stack.push_back(tag.name);
    }
    // End of a Polys block is handled when its closing tag arrives: peek by checking stack.
    if (tag.name == "DataArray" && parent == "Polys" && !offsets.empty() && !connectivity.empty()) {
      // Both arrays present (in either order): build the polygons now.
      if (!piece_has_points) throw InputError(source, "a Piece has Polys but no Points before them");
      saw_polys = true;
      long long start = 0;
      for (std::size_t c = 0; c < offsets.size(); ++c) {
        const long long stop = offsets[c];
        if (stop < start || stop > static_cast<long long>(connectivity.size())) {
          throw InputError(source, fmt::format("Polys offsets are not increasing within the "
                                               "connectivity array (cell {})",
                                               c + 1));
        }
        if (stop - start < 3) {
          throw InputError(source, fmt::format("Polys cell {} has {} points, fewer than 3", c + 1, stop - start));
        }
        polygon.clear();
        for (long long k = start; k < stop; ++k) {
          const long long v = connectivity[static_cast<std::size_t>(k)];
          if (v < 0 || static_cast<std::size_t>(v) >= piece_points) {
            throw InputError(source, fmt::format("Polys cell {} refers to point {} but the piece has "
                                                 "{} points",
                                                 c + 1, v, piece_points));
          }
          polygon.push_back(static_cast<std::int32_t>(piece_offset + static_cast<std::size_t>(v)));
        }
        add_fan(mesh, polygon);
        start = stop;
      }
      if (start != static_cast<long long>(connectivity.size())) {
        throw InputError(source, "Polys connectivity has entries after the last offset");
      }
      offsets.clear();
      connectivity.clear();
    }
  }
  if (!saw_polydata) throw InputError(source, "not a VTK XML PolyData file (no <PolyData>)");
  if (!saw_polys || mesh.triangles.empty()) {
    throw InputError(source, "VTP has no Polys (no polygon connectivity/offsets): not a surface mesh");
  }
  return mesh;
}

// ---------------------------------------------------------------- writers

void append_double(std::string& out, double v) {
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, end);
}

template <typename T>
void append_raw(std::string& out, T v) {
  char buf[sizeof(T)];
  std::memcpy(buf, &v, sizeof v);
  out.append(buf, sizeof buf);
}

Eigen::Vector3f unit_normal(const TriangleMesh& mesh, std::size_t t) {
  const Eigen::Vector3d n = mesh.scaled_normal(t);
  const double len = n.norm();
  return len > 0 ? (n / len).cast<float>().eval() : Eigen::Vector3f::Zero().eval();
}

std::string encode_stl_binary(const TriangleMesh& mesh) {
  if (mesh.triangles.size() > std::numeric_limits<std::uint32_t>::max()) {
    throw InputError("binary STL", "too many triangles for a binary STL");
  }
  constexpr double kFloatMax = static_cast<double>(std::numeric_limits<float>::max());
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    if (!(mesh.vertices[v].cwiseAbs().maxCoeff() <= kFloatMax)) {
      throw InputError("binary STL", fmt::format("vertex {} is outside the float range STL stores "
                                                 "(write PLY or OBJ instead)",
                                                 v + 1));
    }
  }
  std::string out;
  out.reserve(kStlHeader + kStlFacet * mesh.triangles.size());
  std::string header = "orthosim binary STL, millimetres";
  header.resize(80, ' ');
  out += header;
  append_raw(out, static_cast<std::uint32_t>(mesh.triangles.size()));
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const Eigen::Vector3f n = unit_normal(mesh, t);
    for (int k = 0; k < 3; ++k) append_raw(out, n[k]);
    for (int c = 0; c < 3; ++c) {
      const Eigen::Vector3d& p = mesh.corner(t, c);
      for (int k = 0; k < 3; ++k) append_raw(out, static_cast<float>(p[k]));
    }
    append_raw(out, std::uint16_t{0});
  }
  return out;
}

std::string encode_stl_ascii(const TriangleMesh& mesh) {
  std::string out = "solid orthosim\n";
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const Eigen::Vector3f n = unit_normal(mesh, t);
    out += "  facet normal ";
    for (int k = 0; k < 3; ++k) {
      append_double(out, n[k]);
      out += k < 2 ? ' ' : '\n';
    }
    out += "    outer loop\n";
    for (int c = 0; c < 3; ++c) {
      out += "      vertex ";
      const Eigen::Vector3d& p = mesh.corner(t, c);
      for (int k = 0; k < 3; ++k) {
        append_double(out, p[k]);
        out += k < 2 ? ' ' : '\n';
      }
    }
    out += "    endloop\n  endfacet\n";
  }
  out += "endsolid orthosim\n";
  return out;
}

std::string encode_obj(const TriangleMesh& mesh) {
  std::string out = "# orthosim mesh, millimetres\n";
  for (const Eigen::Vector3d& v : mesh.vertices) {
    out += "v ";
    for (int k = 0; k < 3; ++k) {
      append_double(out, v[k]);
      out += k < 2 ? ' ' : '\n';
    }
  }
  for (const auto& tri : mesh.triangles) {
    out += fmt::format("f {} {} {}\n", tri[0] + 1, tri[1] + 1, tri[2] + 1);
  }
  return out;
}

std::string ply_header(const TriangleMesh& mesh, bool binary) {
  return fmt::format(
      "ply\nformat {} 1.0\ncomment orthosim mesh, millimetres\nelement vertex {}\nproperty double x\n"
      "property double y\nproperty double z\nelement face {}\nproperty list uchar int "
      "vertex_indices\nend_header\n",
      binary ? "binary_little_endian" : "ascii", mesh.vertices.size(), mesh.triangles.size());
}

std::string encode_ply(const TriangleMesh& mesh, bool binary) {
  std::string out = ply_header(mesh, binary);
  if (binary) {
    out.reserve(out.size() + 24 * mesh.vertices.size() + 13 * mesh.triangles.size());
    for (const Eigen::Vector3d& v : mesh.vertices) {
      for (int k = 0; k < 3; ++k) append_raw(out, v[k]);
    }
    for (const auto& tri : mesh.triangles) {
      append_raw(out, std::uint8_t{3});
      for (const std::int32_t i : tri) append_raw(out, i);
    }
    return out;
  }
  for (const Eigen::Vector3d& v : mesh.vertices) {
    for (int k = 0; k < 3; ++k) {
      append_double(out, v[k]);
      out += k < 2 ? ' ' : '\n';
    }
  }
  for (const auto& tri : mesh.triangles) out += fmt::format("3 {} {} {}\n", tri[0], tri[1], tri[2]);
  return out;
}

std::string encode_vtp(const TriangleMesh& mesh) {
  std::string out = fmt::format(
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" "
      "byte_order=\"LittleEndian\">\n  <PolyData>\n    <Piece NumberOfPoints=\"{}\" "
      "NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{}\">\n"
      "      <Points>\n        <DataArray type=\"Float64\" NumberOfComponents=\"3\" "
      "format=\"ascii\">\n",
      mesh.vertices.size(), mesh.triangles.size());
  for (const Eigen::Vector3d& v : mesh.vertices) {
    out += "          ";
    for (int k = 0; k < 3; ++k) {
      append_double(out, v[k]);
      out += k < 2 ? ' ' : '\n';
    }
  }
  out += "        </DataArray>\n      </Points>\n      <Polys>\n        <DataArray type=\"Int32\" "
         "Name=\"connectivity\" format=\"ascii\">\n";
  for (const auto& tri : mesh.triangles) out += fmt::format("          {} {} {}\n", tri[0], tri[1], tri[2]);
  out += "        </DataArray>\n        <DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\">\n";
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) out += fmt::format("          {}\n", 3 * (t + 1));
  out += "        </DataArray>\n      </Polys>\n    </Piece>\n  </PolyData>\n</VTKFile>\n";
  return out;
}

}  // namespace

MeshFormat mesh_format_from_path(const fs::path& path) {
  const std::string ext = lower(path.extension().string());
  if (ext == ".stl") return MeshFormat::stl;
  if (ext == ".obj") return MeshFormat::obj;
  if (ext == ".ply") return MeshFormat::ply;
  if (ext == ".vtp") return MeshFormat::vtp;
  throw InputError(path.string(), "unknown mesh file extension '" + path.extension().string() +
                                      "' (expected .stl, .obj, .ply or .vtp)");
}

TriangleMesh parse_mesh(std::string_view bytes, MeshFormat format, const std::string& source_name,
                        LengthUnit unit) {
  if (bytes.empty()) throw InputError(source_name, "file is empty");
  const double factor = to_mm_factor(unit);
  TriangleMesh mesh;
  const char* vertex_word = "vertex";
  switch (format) {
    case MeshFormat::stl:
      mesh = parse_stl(bytes, source_name, factor);
      break;
    case MeshFormat::obj:
      mesh = parse_obj(bytes, source_name, factor);
      break;
    case MeshFormat::ply:
      mesh = PlyReader(bytes, source_name, factor).read();
      break;
    case MeshFormat::vtp:
      mesh = parse_vtp(bytes, source_name, factor);
      vertex_word = "point";
      break;
  }
  validate(mesh, source_name, vertex_word);
  return mesh;
}

namespace {
/// The whole file in one read of its size (an 80k-facet STL is 4 MB: no stream-buffer copies);
/// core's read_file words the errors for anything unusual (missing, a directory, unreadable).
std::string read_bytes(const fs::path& path) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec || !fs::is_regular_file(path, ec)) return read_file(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) return read_file(path);
  std::string bytes(static_cast<std::size_t>(size), '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(size));
  if (in.gcount() != static_cast<std::streamsize>(size)) return read_file(path);  // changed under us
  return bytes;
}
}  // namespace

TriangleMesh read_mesh(const fs::path& path, LengthUnit unit) {
  const MeshFormat format = mesh_format_from_path(path);
  const std::string bytes = read_bytes(path);
  return parse_mesh(bytes, format, path.string(), unit);
}

std::string encode_mesh(const TriangleMesh& mesh, MeshEncoding encoding) {
  switch (encoding) {
    case MeshEncoding::stl_binary: return encode_stl_binary(mesh);
    case MeshEncoding::stl_ascii: return encode_stl_ascii(mesh);
    case MeshEncoding::obj: return encode_obj(mesh);
    case MeshEncoding::ply_binary: return encode_ply(mesh, true);
    case MeshEncoding::ply_ascii: return encode_ply(mesh, false);
    case MeshEncoding::vtp_ascii: return encode_vtp(mesh);
  }
  return {};
}

void write_mesh(const fs::path& path, const TriangleMesh& mesh) {
  MeshEncoding encoding = MeshEncoding::stl_binary;
  switch (mesh_format_from_path(path)) {
    case MeshFormat::stl: encoding = MeshEncoding::stl_binary; break;
    case MeshFormat::obj: encoding = MeshEncoding::obj; break;
    case MeshFormat::ply: encoding = MeshEncoding::ply_binary; break;
    case MeshFormat::vtp: encoding = MeshEncoding::vtp_ascii; break;
  }
  // Open the destination first so that a missing directory is reported before encoding.
  AtomicFile file(path, true);
  const std::string bytes = encode_mesh(mesh, encoding);
  file.stream().write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  file.commit();
}

}  // namespace orthosim::mesh
