#include "orthosim/core/provenance.hpp"

#include <cstdio>

#include "orthosim/core/atomic_file.hpp"
#include "orthosim/core/version.hpp"

namespace orthosim {

std::string fnv1a64_hex(std::string_view bytes) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(h));
  return text;
}

nlohmann::json describe_input(const std::filesystem::path& path) {
  return {{"path", path.string()}, {"fnv1a64", fnv1a64_hex(read_file(path))}};
}

nlohmann::json make_output_document(std::string_view schema) {
  nlohmann::json doc = nlohmann::json::object();
  doc["orthosim_version"] = kVersion;
  doc["schema"] = std::string(schema);
  return doc;
}

void write_json_atomically(const std::filesystem::path& path, const nlohmann::json& doc) {
  write_text_atomically(path, doc.dump(2) + "\n");
}

}  // namespace orthosim
