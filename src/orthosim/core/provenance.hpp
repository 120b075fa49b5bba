#pragma once
// The common head of every JSON output (DESIGN.md, Conventions: Output): orthosim_version,
// schema, the inputs' paths and hashes, the seed and the parameters actually used.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace orthosim {

/// FNV-1a 64-bit hash of bytes, as 16 lowercase hex digits ("fnv1a64:" is not prefixed).
std::string fnv1a64_hex(std::string_view bytes);

/// {"path": ..., "fnv1a64": ...} for an input file (reads the file).
nlohmann::json describe_input(const std::filesystem::path& path);

/// A JSON object holding "orthosim_version" and "schema" (e.g. "orthosim.rom/1"); commands add
/// "inputs", "seed", "parameters" and their results.
nlohmann::json make_output_document(std::string_view schema);

/// Dumps `doc` with 2-space indentation to `path` atomically (trailing newline).
void write_json_atomically(const std::filesystem::path& path, const nlohmann::json& doc);

}  // namespace orthosim
