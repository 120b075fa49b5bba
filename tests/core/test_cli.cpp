// End-to-end checks of the CLI skeleton: help, version, unknown commands.
#include <gtest/gtest.h>

#include "orthosim/core/version.hpp"
#include "support/cli.hpp"

namespace orthosim {
namespace {

TEST(Cli, HelpListsTheToolAndExitsZero) {
  const auto r = test::run_cli("--help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("orthosim"), std::string::npos);
}

TEST(Cli, VersionPrintsTheVersion) {
  const auto r = test::run_cli("--version");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find(kVersion), std::string::npos);
}

TEST(Cli, UnknownSubcommandIsABadInputExitTwoWithOneLine) {
  const auto r = test::run_cli("no-such-command");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind("orthosim: error: ", 0), 0u) << r.err;
}

}  // namespace
}  // namespace orthosim
