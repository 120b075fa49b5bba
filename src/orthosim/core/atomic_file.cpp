#include "orthosim/core/atomic_file.hpp"

#include <unistd.h>

#include <atomic>
#include <sstream>
#include <system_error>

#include "orthosim/core/error.hpp"

namespace orthosim {
namespace fs = std::filesystem;

namespace {
fs::path temporary_name(const fs::path& path) {
  static std::atomic<unsigned> counter{0};
  fs::path tmp = path;
  tmp += ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
  return tmp;
}
}  // namespace

AtomicFile::AtomicFile(fs::path path, bool binary) : path_(std::move(path)) {
  const fs::path parent = path_.has_parent_path() ? path_.parent_path() : fs::path(".");
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) {
    throw InputError(path_.string(), "directory '" + parent.string() + "' does not exist");
  }
  if (fs::is_directory(path_, ec)) throw InputError(path_.string(), "is a directory");
  temporary_ = temporary_name(path_);
  out_.open(temporary_, binary ? std::ios::out | std::ios::binary | std::ios::trunc
                               : std::ios::out | std::ios::trunc);
  if (!out_) throw InputError(path_.string(), "cannot create file (permission denied?)");
}

AtomicFile::~AtomicFile() {
  if (!committed_) {
    out_.close();
    std::error_code ec;
    fs::remove(temporary_, ec);
  }
}

void AtomicFile::commit() {
  out_.flush();
  const bool ok = static_cast<bool>(out_);
  out_.close();
  if (!ok) throw InputError(path_.string(), "write failed (disk full?)");
  std::error_code ec;
  fs::rename(temporary_, path_, ec);
  if (ec) throw InputError(path_.string(), "cannot rename temporary into place: " + ec.message());
  committed_ = true;
}

void write_file_atomically(const fs::path& path, const std::function<void(std::ostream&)>& write,
                           bool binary) {
  AtomicFile file(path, binary);
  write(file.stream());
  file.commit();
}

void write_text_atomically(const fs::path& path, const std::string& text) {
  write_file_atomically(path, [&](std::ostream& out) { out << text; });
}

std::string read_file(const fs::path& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) throw InputError(path.string(), "is a directory, not a file");
  if (!fs::exists(path, ec)) throw InputError(path.string(), "file does not exist");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot open file");
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) throw InputError(path.string(), "read failed");
  return std::move(buffer).str();
}

void ensure_output_directory(const fs::path& dir) {
  std::error_code ec;
  if (fs::is_directory(dir, ec)) return;
  if (fs::exists(dir, ec)) throw InputError(dir.string(), "exists and is not a directory");
  fs::create_directories(dir, ec);
  if (ec) throw InputError(dir.string(), "cannot create output directory: " + ec.message());
}

}  // namespace orthosim
