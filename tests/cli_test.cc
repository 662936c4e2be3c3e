// End-to-end tests of the `traqpoint` binary's command dispatch.
#include <gtest/gtest.h>

#include <string>

#include "cli_runner.h"

namespace {

using traqpoint::testing::RunCli;

TEST(Cli, HelpListsCommands) {
  const auto r = RunCli("--help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("info"), std::string::npos) << r.output;
}

TEST(Cli, UnknownCommandFails) {
  const auto r = RunCli("no-such-command");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("unknown command"), std::string::npos) << r.output;
}

TEST(Cli, ThreadsFlagIsApplied) {
  const auto r = RunCli("info --threads 1");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("threads: 1"), std::string::npos) << r.output;
}

TEST(Cli, SubcommandHelp) {
  const auto r = RunCli("info --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("--threads"), std::string::npos) << r.output;
}

}  // namespace
