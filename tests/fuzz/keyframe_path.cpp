// libFuzzer target for the keyframe_path parser (issue 10); see entry.hpp for what counts as a bug.
#include <cstddef>
#include <cstdint>

#include "entry.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  orthosim::fuzz::run_target("keyframe_path", std::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}
