// The example program isochron-cpp-plan, run as a user would, against the real server.
// Oracles: the Plan answer fetched by the test itself, and the request's own goal position.
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <regex>
#include <string>

#include "isochron/client.h"
#include "isochron/request.h"
#include "isochron/trajectory.h"
#include "test_server.h"

namespace {

namespace v1 = isochron::v1;

std::string Example() { return isochron_test::RepoRoot() + "/examples/point_to_point.json"; }

int RunPlan(const std::string& args, std::string* out) {
  return isochron_test::RunCommand(std::string(ISOCHRON_PLAN_EXE) + " " + args, out);
}

TEST(ExampleProgram, PrintsOneRowPerMethod) {
  const auto& server = isochron_test::SharedServer();
  std::string out;
  ASSERT_EQ(RunPlan("--address " + server.address() + " " + Example(), &out), 0) << out;
  isochron::Client client(server.address());
  const auto plan = client.Plan(isochron::LoadPlanRequest(Example()));
  for (const auto& r : plan.results()) {
    // "method  OK  duration ... limits-ok" or "method  n/a ..."
    std::smatch m;
    const std::regex row("(^|\\n)" + r.method() + " +(\\S+) +([0-9.]*)[^\\n]*");
    ASSERT_TRUE(std::regex_search(out, m, row)) << r.method() << "\n" << out;
    if (r.status() == v1::METHOD_STATUS_OK) {
      EXPECT_EQ(m[2], "OK") << m[0];
      EXPECT_NEAR(std::stod(m[3]), isochron::Seconds(r.duration()), 5e-4) << m[0];
      const std::string line = m[0];
      EXPECT_NE(line.find(r.limits_ok() ? " yes " : " no "), std::string::npos) << line;
    } else {
      EXPECT_EQ(m[2], r.status() == v1::METHOD_STATUS_NOT_APPLICABLE ? "n/a" : "FAILED");
    }
  }
}

TEST(ExampleProgram, SamplePrintsTheCountAndTheLastPoint) {
  const auto& server = isochron_test::SharedServer();
  std::string out;
  ASSERT_EQ(RunPlan("--address " + server.address() + " " + Example() +
                    " --sample ruckig --period 0.004",
                &out),
            0)
      << out;
  isochron::Client client(server.address());
  auto request = isochron::LoadPlanRequest(Example());
  request.add_methods("ruckig");
  const auto plan = client.Plan(request);
  const isochron::Trajectory traj(plan.results(0).trajectory());
  const auto n = traj.SampleTimes(0.004).size();
  EXPECT_NE(out.find("ruckig: " + std::to_string(n) + " samples every 4 ms"), std::string::npos)
      << out;
  // The goal of examples/point_to_point.json: a = 2.0, b = 0.1, at rest.
  std::smatch m;
  const std::string num = "(-?[0-9.e+-]+)";
  ASSERT_TRUE(std::regex_search(out, m, std::regex("last point: t = " + num + " s, positions \\[" +
                                                   num + ", " + num + "\\] rad, velocities \\[" +
                                                   num + ", " + num + "\\]")))
      << out;
  EXPECT_NEAR(std::stod(m[1]), traj.duration(), 1e-9);
  EXPECT_NEAR(std::stod(m[2]), 2.0, 1e-9);
  EXPECT_NEAR(std::stod(m[3]), 0.1, 1e-9);
  EXPECT_NEAR(std::stod(m[4]), 0.0, 1e-9);
  EXPECT_NEAR(std::stod(m[5]), 0.0, 1e-9);
}

TEST(ExampleProgram, BadInputExitsOneWithTheFieldViolation) {
  const auto& server = isochron_test::SharedServer();
  const std::string path = ::testing::TempDir() + "/isochron_bad_request.json";
  {
    auto request = isochron::LoadPlanRequest(Example());
    request.mutable_limits(0)->set_max_acceleration(-2.0);
    std::string json;
    ASSERT_TRUE(google::protobuf::util::MessageToJsonString(request, &json).ok());
    FILE* f = std::fopen(path.c_str(), "w");
    ASSERT_NE(f, nullptr);
    std::fputs(json.c_str(), f);
    std::fclose(f);
  }
  std::string out;
  EXPECT_EQ(RunPlan("--address " + server.address() + " " + path, &out), 1) << out;
  EXPECT_NE(out.find("INVALID_ARGUMENT (INVALID_LIMIT)"), std::string::npos) << out;
  EXPECT_NE(out.find("limits[0].max_acceleration: must be positive"), std::string::npos) << out;
  std::remove(path.c_str());
}

TEST(ExampleProgram, MalformedFileAndUsageExitTwo) {
  std::string out;
  EXPECT_EQ(RunPlan("--address 127.0.0.1:1 /nonexistent.json", &out), 2) << out;
  EXPECT_NE(out.find("cannot read /nonexistent.json"), std::string::npos) << out;
  const std::string path = ::testing::TempDir() + "/isochron_malformed.json";
  FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  std::fputs("{\"joint_waypoints\": {\"no_such_field\": 1}}", f);
  std::fclose(f);
  EXPECT_EQ(RunPlan(path, &out), 2) << out;
  EXPECT_NE(out.find("no_such_field"), std::string::npos) << out;
  std::remove(path.c_str());
  EXPECT_EQ(RunPlan("--period -1 " + Example(), &out), 2) << out;
}

}  // namespace
