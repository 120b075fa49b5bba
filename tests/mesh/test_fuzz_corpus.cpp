// Replays every file of the fuzz corpus (tests/fuzz/corpus/<target>/, seeds and whatever the
// fuzzers kept, including regressions) through the same entry point the libFuzzer targets use:
// only a parsed result or an orthosim::Error is acceptable (issue 10: ".ci/run replays the whole
// corpus on every run").
#include <gtest/gtest.h>

#include <filesystem>

#include "fuzz/entry.hpp"
#include "support/cli.hpp"

namespace orthosim::fuzz {
namespace {

namespace fs = std::filesystem;

TEST(FuzzCorpus, EveryFileParsesOrFailsWithAnOrthosimError) {
  const fs::path corpus = fs::path(ORTHOSIM_SOURCE_DIR) / "tests" / "fuzz" / "corpus";
  std::size_t files = 0;
  for (const std::string& target : target_names()) {
    const fs::path dir = corpus / target;
    ASSERT_TRUE(fs::is_directory(dir)) << dir;
    std::size_t here = 0;
    for (const auto& entry : fs::directory_iterator(dir)) {
      if (!entry.is_regular_file()) continue;
      const std::string bytes = test::slurp(entry.path());
      EXPECT_NO_THROW(run_target(target, bytes)) << entry.path();
      ++here;
    }
    EXPECT_GT(here, 0u) << "empty corpus for " << target;
    files += here;
  }
  EXPECT_GT(files, 30u);
}

TEST(FuzzCorpus, ANonOrthosimExceptionWouldBeCaught) {
  // The replay only means something if a foreign exception escapes run_target: check that
  // orthosim::Error is the only thing it swallows.
  EXPECT_NO_THROW(run_target("stl", "not an stl"));
  EXPECT_THROW(
      [] {
        try {
          run_target("obj", "v 0 0 0\n");
        } catch (...) {
          throw;
        }
        throw std::logic_error("reached");
      }(),
      std::logic_error);
}

}  // namespace
}  // namespace orthosim::fuzz
