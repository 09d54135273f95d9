// isochron::Client against the real server (python -m service.server on a free port).
//
// Oracles: the server's Sample stream, computed by the server's own evaluator (Python,
// solvers/trajectory.py), a code path separate from isochron::Trajectory; the server's method
// registry read directly from Python; the request's own numbers for the field paths of errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <sstream>
#include <string>

#include "isochron/client.h"
#include "isochron/request.h"
#include "isochron/trajectory.h"
#include "test_server.h"

namespace {

namespace v1 = isochron::v1;
using isochron_test::SharedServer;

v1::PlanRequest PointToPoint() {
  return isochron::LoadPlanRequest(isochron_test::RepoRoot() + "/examples/point_to_point.json");
}

// Four waypoints of three joints, no robot, every limit given: many pieces per method.
v1::PlanRequest ThreeJointsFourWaypoints() {
  v1::PlanRequest r;
  auto* w = r.mutable_joint_waypoints();
  for (const char* n : {"j1", "j2", "j3"}) w->add_joint_names(n);
  const double q[4][3] = {{0, 0, 0}, {0.8, -0.4, 0.3}, {1.5, 0.2, -0.5}, {0.4, 0.9, 0.1}};
  for (const auto& row : q) {
    auto* p = w->add_points();
    for (double x : row) p->add_positions(x);
  }
  for (const char* n : {"j1", "j2", "j3"}) {
    auto* l = r.add_limits();
    l->set_joint_name(n);
    l->set_max_velocity(1.2);
    l->set_max_acceleration(3.0);
    l->set_max_jerk(30.0);
  }
  return r;
}

// examples/ur5_joint.yaml in proto-JSON (the robot's own limits on four joints).
v1::PlanRequest Ur5FourWaypoints() {
  return isochron::ParsePlanRequestJson(R"({
    "robot": {"name": "ur5"},
    "jointWaypoints": {
      "jointNames": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                     "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"],
      "points": [{"positions": [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]},
                 {"positions": [0.6, -1.2, 1.3, -1.7, -1.5708, 0.4]},
                 {"positions": [1.2, -1.0, 0.9, -1.5, -1.3, 0.9]},
                 {"positions": [1.5, -1.4, 1.6, -1.8, -1.5708, 1.2]}]},
    "limits": [
      {"jointName": "shoulder_pan_joint", "maxVelocity": 1.5, "maxAcceleration": 3.0,
       "maxJerk": 30.0},
      {"jointName": "shoulder_lift_joint", "maxVelocity": 1.5, "maxAcceleration": 3.0,
       "maxJerk": 30.0}],
    "motionType": "MOTION_TYPE_COORDINATED"})");
}

// examples/planar_2dof_line.yaml in proto-JSON (the lecture's straight line, given times), with
// the methods whose Sample re-solves the Cartesian path quickly.
v1::PlanRequest PlanarLine() {
  return isochron::ParsePlanRequestJson(R"({
    "robot": {"name": "planar_2dof"},
    "cartesian_waypoints": {
      "knot_placement": "KNOT_PLACEMENT_ADAPTIVE",
      "points": [
        {"pose": {"position": {"x": 1.2, "y": 0.4}, "orientation": {"w": 1}},
         "time_from_start": "0s"},
        {"pose": {"position": {"x": 0.4, "y": 1.2}, "orientation": {"w": 1}},
         "time_from_start": "2s", "shape": "SEGMENT_SHAPE_LINE"}]},
    "cartesian_tolerance": {"position": 1e-3},
    "methods": ["linear", "cubic_spline", "cubic_task_velocities"]})");
}

std::vector<std::string> Names(const v1::PlanResponse& plan) {
  return {plan.joint_names().begin(), plan.joint_names().end()};
}

isochron::Client MakeClient() { return isochron::Client(SharedServer().address()); }

// Every OK method's local evaluation equals the server's Sample stream at `period`.
void ExpectEvaluationEqualsSampleStream(const v1::PlanRequest& request, double period,
                                        int* compared_methods, std::size_t* compared_points,
                                        double* overall_worst) {
  auto client = MakeClient();
  const auto plan = client.Plan(request);
  ASSERT_GT(plan.results_size(), 0);
  for (const auto& result : plan.results()) {
    if (result.status() != v1::METHOD_STATUS_OK) continue;
    const isochron::Trajectory traj(result.trajectory(), Names(plan));
    EXPECT_NEAR(traj.duration(), isochron::Seconds(result.duration()), 1e-9) << result.method();
    const auto local_times = traj.SampleTimes(period);
    isochron::SampleSummary summary;
    const auto streamed = client.SampleAll(
        isochron::MakeSampleRequest(request, result.method(), period, 97), {}, &summary);
    EXPECT_EQ(streamed.joint_names, Names(plan));
    EXPECT_EQ(summary.result.method(), result.method());
    ASSERT_EQ(streamed.points.size(), local_times.size()) << result.method();
    ASSERT_EQ(summary.total_points, local_times.size());
    double worst = 0.0;
    for (std::size_t k = 0; k < local_times.size(); ++k) {
      const auto& p = streamed.points[k];
      // time_from_start travels as a Duration (ns), hence 0.5 ns.
      ASSERT_NEAR(p.time_from_start, local_times[k], 0.51e-9) << result.method() << " " << k;
      const double t = local_times[k];
      const auto q = traj.Evaluate(t, 0), v = traj.Evaluate(t, 1), a = traj.Evaluate(t, 2);
      ASSERT_EQ(p.positions.size(), traj.dof());
      for (std::size_t j = 0; j < traj.dof(); ++j) {
        worst = std::max({worst, std::fabs(p.positions[j] - q[j]),
                          std::fabs(p.velocities[j] - v[j]),
                          std::fabs(p.accelerations[j] - a[j])});
      }
    }
    EXPECT_LE(worst, 1e-9) << result.method() << " at period " << period;
    *overall_worst = std::max(*overall_worst, worst);
    ++*compared_methods;
    *compared_points += local_times.size();
  }
}

TEST(RealServer, LocalEvaluationEqualsTheSampleStream) {
  int methods = 0;
  std::size_t points = 0;
  double worst = 0.0;
  ExpectEvaluationEqualsSampleStream(PointToPoint(), 0.004, &methods, &points, &worst);
  // An odd period: the evaluation at times off any regular grid.
  ExpectEvaluationEqualsSampleStream(PointToPoint(), 0.0037, &methods, &points, &worst);
  ExpectEvaluationEqualsSampleStream(ThreeJointsFourWaypoints(), 0.004, &methods, &points, &worst);
  ExpectEvaluationEqualsSampleStream(Ur5FourWaypoints(), 0.002, &methods, &points, &worst);
  ExpectEvaluationEqualsSampleStream(PlanarLine(), 0.004, &methods, &points, &worst);
  // point_to_point: linear, two cubics, trapezoid, parabolic_blend, sinusoidal (the harmonic
  // term), toppra (degree 6), ruckig; the same on the 3-joint and the UR5 requests; three
  // methods through the IK knots of a Cartesian line.
  EXPECT_GE(methods, 30);
  std::cout << "compared " << methods << " method streams, " << points
            << " points; largest |local - streamed| " << worst << "\n";
}

TEST(RealServer, ListMethodsIsTheServerRegistry) {
  std::string out;
  const int rc = isochron_test::RunCommand(
      "cd " + isochron_test::RepoRoot() + " && " + isochron_test::Python() +
          " -c 'from solvers.methods import METHODS; print(\" \".join(METHODS))'",
      &out);
  ASSERT_EQ(rc, 0) << out;
  std::istringstream in(out);
  std::vector<std::string> expected;
  for (std::string m; in >> m;) expected.push_back(m);
  auto client = MakeClient();
  const auto listed = client.ListMethods();
  std::vector<std::string> got;
  for (const auto& m : listed.methods()) {
    got.push_back(m.name());
    EXPECT_FALSE(m.description().empty()) << m.name();
  }
  EXPECT_EQ(got, expected);
}

TEST(RealServer, ListRobotsGivesJointsAndLimits) {
  auto client = MakeClient();
  const auto robots = client.ListRobots();
  ASSERT_GT(robots.robots_size(), 0);
  std::set<std::string> names;
  for (const auto& robot : robots.robots()) {
    names.insert(robot.name());
    ASSERT_GT(robot.joints_size(), 0) << robot.name();
    for (const auto& j : robot.joints()) {
      EXPECT_LT(j.lower(), j.upper()) << robot.name() << " " << j.name();
      EXPECT_GT(j.max_velocity(), 0.0) << robot.name() << " " << j.name();
    }
  }
  EXPECT_TRUE(names.count("ur5")) << "ur5 is a built-in robot (robots/)";
}

TEST(RealServer, BadInputIsInvalidArgumentWithTheFieldViolation) {
  auto client = MakeClient();
  auto request = PointToPoint();
  request.mutable_joint_waypoints()->mutable_points(1)->set_positions(
      0, std::numeric_limits<double>::quiet_NaN());
  try {
    client.Plan(request);
    FAIL() << "expected INVALID_ARGUMENT";
  } catch (const isochron::Error& err) {
    EXPECT_EQ(err.code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(err.reason(), "INVALID_NUMBER");
    EXPECT_FALSE(err.request_id().empty());
    ASSERT_EQ(err.field_violations().size(), 1u);
    EXPECT_EQ(err.field_violations()[0].field, "joint_waypoints.points[1].positions[0]");
    EXPECT_NE(err.field_violations()[0].description.find("nan"), std::string::npos);
  }
  request = PointToPoint();
  request.mutable_limits(1)->set_max_velocity(-1.0);
  try {
    client.Plan(request);
    FAIL() << "expected INVALID_ARGUMENT";
  } catch (const isochron::Error& err) {
    EXPECT_EQ(err.code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(err.reason(), "INVALID_LIMIT");
    ASSERT_EQ(err.field_violations().size(), 1u);
    EXPECT_EQ(err.field_violations()[0].field, "limits[1].max_velocity");
    EXPECT_NE(err.field_violations()[0].description.find("-1"), std::string::npos);
  }
}

TEST(RealServer, SampleErrorsComeFromTheStream) {
  auto client = MakeClient();
  try {
    client.Sample(isochron::MakeSampleRequest(PointToPoint(), "no_such_method", 0.004),
                  [](const isochron::JointTrajectoryPoint&) { return true; });
    FAIL() << "expected INVALID_ARGUMENT";
  } catch (const isochron::Error& err) {
    EXPECT_EQ(err.code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(err.reason(), "UNKNOWN_METHOD");
    ASSERT_EQ(err.field_violations().size(), 1u);
    EXPECT_EQ(err.field_violations()[0].field, "method");
  }
  auto queue = client.SampleToQueue(
      isochron::MakeSampleRequest(PointToPoint(), "no_such_method", 0.004), 4);
  isochron::JointTrajectoryPoint p;
  EXPECT_EQ(queue->Next(&p), isochron::SampleQueue::Pop::kEnd);
  EXPECT_THROW(queue->Finish(), isochron::Error);
}

TEST(RealServer, PerCallDeadline) {
  auto client = MakeClient();
  isochron::CallOptions call;
  call.timeout = isochron::DoubleSeconds(1e-6);
  try {
    client.Plan(PointToPoint(), call);
    FAIL() << "expected DEADLINE_EXCEEDED";
  } catch (const isochron::Error& err) {
    EXPECT_EQ(err.code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  }
  call.timeout = isochron::DoubleSeconds(30.0);
  EXPECT_GT(client.Plan(PointToPoint(), call).results_size(), 0);
}

TEST(RealServer, RequestIdTravels) {
  auto client = MakeClient();
  isochron::CallOptions call;
  call.request_id = "cpp-client-test-1";
  EXPECT_EQ(client.Plan(PointToPoint(), call).request_id(), "cpp-client-test-1");
}

TEST(RealServer, BoundedQueueDeliversEveryPointInOrder) {
  auto client = MakeClient();
  auto request = PointToPoint();
  request.add_methods("ruckig");
  const auto plan = client.Plan(request);
  const isochron::Trajectory traj(plan.results(0).trajectory(), Names(plan));
  const auto times = traj.SampleTimes(0.004);

  auto queue = client.SampleToQueue(isochron::MakeSampleRequest(request, "ruckig", 0.004, 50), 8);
  EXPECT_EQ(queue->WaitHeader().total_points, times.size());
  isochron::JointTrajectoryPoint p;
  std::size_t k = 0;
  while (queue->Next(&p) == isochron::SampleQueue::Pop::kPoint) {
    ASSERT_LT(k, times.size());
    EXPECT_NEAR(p.time_from_start, times[k], 0.51e-9);
    ++k;
  }
  EXPECT_EQ(k, times.size());
  const auto summary = queue->Finish();
  EXPECT_EQ(summary.received, times.size());
  EXPECT_FALSE(summary.stopped_early);
  EXPECT_EQ(p.positions, traj.Evaluate(traj.duration()));  // the last point is the goal
}

TEST(RealServer, StoppingEarlyCancelsTheStream) {
  auto client = MakeClient();
  const auto request = isochron::MakeSampleRequest(PointToPoint(), "sinusoidal", 0.001, 10);
  std::size_t seen = 0;
  const auto summary = client.Sample(request, [&seen](const isochron::JointTrajectoryPoint&) {
    return ++seen < 25;
  });
  EXPECT_TRUE(summary.stopped_early);
  EXPECT_EQ(seen, 25u);
  EXPECT_GT(summary.total_points, 1000u);

  auto queue = client.SampleToQueue(request, 4);
  isochron::JointTrajectoryPoint p;
  for (int i = 0; i < 10; ++i) ASSERT_EQ(queue->Next(&p), isochron::SampleQueue::Pop::kPoint);
  queue->Cancel();
  while (queue->Next(&p) == isochron::SampleQueue::Pop::kPoint) {
  }
  const auto after = queue->Finish();  // no throw after Cancel()
  EXPECT_TRUE(after.stopped_early);
  EXPECT_LT(after.received, 10u + 4u + 1u);  // at most the queue's content was still there
}

}  // namespace
