#pragma once
// Atomic output: every result is written to a temporary file beside its destination and renamed
// into place only when complete, so a failed run never leaves a half-written result (DESIGN.md).
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

namespace orthosim {

/// A file being written. `stream()` writes to `<path>.tmp-<pid>-<n>`; `commit()` flushes and
/// renames it onto `path`. Destroyed without commit (an exception, an early return), the
/// temporary is removed and `path` is untouched.
class AtomicFile {
 public:
  /// Throws InputError("<path>: directory does not exist") when the parent directory is missing,
  /// and InputError when the temporary cannot be created.
  explicit AtomicFile(std::filesystem::path path, bool binary = false);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  std::ostream& stream() { return out_; }
  const std::filesystem::path& path() const { return path_; }
  /// Flushes, checks the stream, renames. Throws InputError on any I/O failure.
  void commit();

 private:
  std::filesystem::path path_;
  std::filesystem::path temporary_;
  std::ofstream out_;
  bool committed_ = false;
};

/// Writes a whole file atomically through `write`.
void write_file_atomically(const std::filesystem::path& path,
                           const std::function<void(std::ostream&)>& write, bool binary = false);

/// Writes `text` to `path` atomically.
void write_text_atomically(const std::filesystem::path& path, const std::string& text);

/// Reads a whole file; InputError "<path>: cannot open file" / "is a directory" when it cannot.
std::string read_file(const std::filesystem::path& path);

/// Creates `dir` (and parents) for a command's --out DIR; InputError naming it on failure.
void ensure_output_directory(const std::filesystem::path& dir);

}  // namespace orthosim
