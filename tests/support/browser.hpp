#pragma once
// Headless Chromium for tests that look at a page as a person would (flags as the workplace
// documents: no GPU, no background networking, a fresh profile).
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>

#include "support/cli.hpp"

namespace orthosim::test {

/// Path of a Chromium binary, or nullopt when none is installed.
inline std::optional<std::string> find_chromium() {
  for (const char* candidate : {"/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome"}) {
    if (std::filesystem::exists(candidate)) return std::string(candidate);
  }
  return std::nullopt;
}

inline std::string chromium_command(const std::string& chromium, const TempDir& profile) {
  return chromium +
         " --headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking"
         " --disable-component-update --disable-sync --disable-dev-shm-usage --user-data-dir=" +
         profile.path().string();
}

/// The DOM after the page's scripts ran (chromium --dump-dom).
inline std::string dump_dom(const std::string& chromium, const std::filesystem::path& page) {
  TempDir profile;
  const auto out = profile / "dom.html";
  const std::string cmd = chromium_command(chromium, profile) + " --virtual-time-budget=20000 --dump-dom file://" +
                          std::filesystem::absolute(page).string() + " >" + out.string() + " 2>/dev/null";
  if (std::system(cmd.c_str()) != 0) return "";
  return slurp(out);
}

/// A PNG screenshot of the page at the given window size; true when the file was written.
inline bool screenshot(const std::string& chromium, const std::filesystem::path& page,
                       const std::filesystem::path& png, int width = 1280, int height = 4000) {
  TempDir profile;
  const std::string cmd = chromium_command(chromium, profile) + " --virtual-time-budget=20000 --hide-scrollbars" +
                          " --window-size=" + std::to_string(width) + "," + std::to_string(height) +
                          " --screenshot=" + std::filesystem::absolute(png).string() + " file://" +
                          std::filesystem::absolute(page).string() + " >/dev/null 2>&1";
  return std::system(cmd.c_str()) == 0 && std::filesystem::exists(png);
}

}  // namespace orthosim::test
