#include "orthosim/core/atomic_file.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <stdexcept>

#include "orthosim/core/error.hpp"
#include "support/cli.hpp"

namespace orthosim {
namespace {
namespace fs = std::filesystem;

std::size_t file_count(const fs::path& dir) {
  return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

TEST(AtomicFile, CommitWritesAndLeavesNoTemporary) {
  test::TempDir dir;
  write_text_atomically(dir / "out.txt", "hello\n");
  EXPECT_EQ(test::slurp(dir / "out.txt"), "hello\n");
  EXPECT_EQ(file_count(dir.path()), 1u);
}

TEST(AtomicFile, FailureLeavesPreviousContentAndNoTemporary) {
  test::TempDir dir;
  write_text_atomically(dir / "out.txt", "old");
  EXPECT_THROW(write_file_atomically(dir / "out.txt",
                                     [](std::ostream& out) {
                                       out << "half";
                                       throw std::runtime_error("boom");
                                     }),
               std::runtime_error);
  EXPECT_EQ(test::slurp(dir / "out.txt"), "old");
  EXPECT_EQ(file_count(dir.path()), 1u);
}

TEST(AtomicFile, MissingDirectoryIsAnInputErrorNamingThePath) {
  test::TempDir dir;
  const fs::path target = dir / "no-such-dir/out.txt";
  try {
    write_text_atomically(target, "x");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(target.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos) << e.what();
  }
}

TEST(ReadFile, MissingAndDirectoryAreInputErrors) {
  test::TempDir dir;
  EXPECT_THROW(read_file(dir / "absent.stl"), InputError);
  EXPECT_THROW(read_file(dir.path()), InputError);
}

}  // namespace
}  // namespace orthosim
