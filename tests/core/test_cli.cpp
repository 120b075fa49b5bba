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

// The one line an unknown word gets: it is named, and the commands of its level listed.
void expect_unknown_command(const test::CliResult& r, const std::string& prefix) {
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind(prefix, 0), 0u) << r.err;
  EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << r.err;  // one line
  EXPECT_TRUE(r.out.empty()) << r.out;
}

TEST(Cli, UnknownSubcommandIsNamedOnOneLineWithExitTwo) {
  const auto r = test::run_cli("no-such-command");
  expect_unknown_command(r, "orthosim: error: unknown command 'no-such-command' (commands: ");
  EXPECT_NE(r.err.find("register"), std::string::npos) << r.err;  // the list of commands
  EXPECT_NE(r.err.find("rom"), std::string::npos) << r.err;
}

TEST(Cli, HelpAfterAnUnknownSubcommandIsStillAnError) {
  // CLI11 alone printed the top-level help and exited 0.
  expect_unknown_command(test::run_cli("bogus --help"), "orthosim: error: unknown command 'bogus'");
  expect_unknown_command(test::run_cli("--help bogus"), "orthosim: error: unknown command 'bogus'");
}

TEST(Cli, RootOptionsAndTheirValuesAreNotTakenForCommands) {
  expect_unknown_command(test::run_cli("--threads 1 bogus"), "orthosim: error: unknown command 'bogus'");
  expect_unknown_command(test::run_cli("--threads=1 bogus"), "orthosim: error: unknown command 'bogus'");
  const auto help = test::run_cli("--threads 1 register --help");
  EXPECT_EQ(help.exit_code, 0) << help.err;
  EXPECT_NE(help.out.find("study"), std::string::npos);
}

TEST(Cli, UnknownWordInAGroupNamesTheGroup) {
  const auto r = test::run_cli("register bogus");
  expect_unknown_command(r, "orthosim: error: unknown command 'bogus' of 'register' (commands: ");
  EXPECT_NE(r.err.find("study"), std::string::npos) << r.err;
}

TEST(Cli, ACommandsOwnArgumentsAreNotCommands) {
  // `mesh info` takes a file: its argument is the command's to judge (a missing file is an input
  // error of its own, not an unknown command).
  const auto r = test::run_cli("mesh info no-such-file.stl");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.find("unknown command"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace orthosim
