#include "core/process.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include "core/error.h"

namespace geolift {
namespace {

TEST(Process, CapturesOutputAndExitCode) {
  RunResult r = RunProcess({"/bin/sh", "-c", "echo out; echo err >&2; exit 3"});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.output.find("out"), std::string::npos);
  EXPECT_NE(r.output.find("err"), std::string::npos);
}

TEST(Process, SplitsStderrWhenAsked) {
  RunOptions o;
  o.split_stderr = true;
  RunResult r = RunProcess({"/bin/sh", "-c", "echo out; echo err >&2"}, o);
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.output, "out\n");
  EXPECT_EQ(r.error_output, "err\n");
}

TEST(Process, EnvironmentOverridesAndRemovals) {
  setenv("GEOLIFT_PROCESS_TEST_A", "parent", 1);
  RunOptions o;
  o.env = {"GEOLIFT_PROCESS_TEST_B=first", "GEOLIFT_PROCESS_TEST_B=second",
           "GEOLIFT_PROCESS_TEST_A="};
  RunResult r = RunProcess(
      {"/bin/sh", "-c", "echo \"${GEOLIFT_PROCESS_TEST_A-unset}:$GEOLIFT_PROCESS_TEST_B\""}, o);
  EXPECT_EQ(r.output, "unset:second\n") << "the last entry wins; NAME= removes NAME";
}

TEST(Process, TimeoutKillsTheChild) {
  RunOptions o;
  o.timeout_s = 1;
  RunResult r = RunProcess({"/bin/sleep", "30"}, o);
  EXPECT_EQ(r.exit_code, -1);
  EXPECT_NE(r.output.find("killed"), std::string::npos);
}

TEST(Process, MissingProgramIsAnError) {
  EXPECT_THROW(RunProcess({"/nonexistent/program"}), Error);
}

TEST(Process, CurrentUserAndLookup) {
  const OsUser me = CurrentOsUser();
  EXPECT_EQ(me.uid, geteuid());
  auto root = FindOsUser("root");
  ASSERT_TRUE(root.has_value());
  EXPECT_EQ(root->uid, 0u);
  EXPECT_FALSE(FindOsUser("no-such-user-geolift").has_value());
  EXPECT_TRUE(UserCanTraverse(me, "/"));
}

}  // namespace
}  // namespace geolift
