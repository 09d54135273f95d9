// isochron::Trajectory against closed-form derivatives of hand-built pieces (the oracle is
// calculus, not the evaluator), and the sampling rule against its definition.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "isochron/trajectory.h"

namespace {

using isochron::Trajectory;
using isochron::v1::PiecewiseTrajectory;

void AddJoint(isochron::v1::Piece* piece, std::vector<double> c, double s = 0, double co = 0,
              double w = 0) {
  auto* p = piece->add_joints();
  for (double x : c) p->add_coefficients(x);
  p->set_sine(s);
  p->set_cosine(co);
  p->set_angular_frequency(w);
}

// q(tau) = 1 + 2 tau + 3 tau^2 + 4 tau^3 + 0.5 sin(3 tau) + 0.25 cos(3 tau) and its
// derivatives, by hand.
double Q(double t, int d) {
  const double s = std::sin(3 * t), c = std::cos(3 * t);
  switch (d) {
    case 0: return 1 + 2 * t + 3 * t * t + 4 * t * t * t + 0.5 * s + 0.25 * c;
    case 1: return 2 + 6 * t + 12 * t * t + 1.5 * c - 0.75 * s;
    case 2: return 6 + 24 * t - 4.5 * s - 2.25 * c;
    case 3: return 24 - 13.5 * c + 6.75 * s;
    default: return 40.5 * s + 20.25 * c;  // d = 4
  }
}

// Piece 0 on [0, 1]: joint 0 is Q, joint 1 is 5 - tau (a shorter coefficient list).
// Piece 1 on [1, 3]: joint 0 is 7 + tau^2 / 2, joint 1 is 4 + 0.1 cos(2 tau).
PiecewiseTrajectory TwoPieces() {
  PiecewiseTrajectory m;
  for (double b : {0.0, 1.0, 3.0}) m.add_breakpoints(b);
  auto* p0 = m.add_pieces();
  AddJoint(p0, {1, 2, 3, 4}, 0.5, 0.25, 3.0);
  AddJoint(p0, {5, -1});
  auto* p1 = m.add_pieces();
  AddJoint(p1, {7, 0, 0.5});
  AddJoint(p1, {4}, 0.0, 0.1, 2.0);
  return m;
}

TEST(Trajectory, DerivativesMatchTheClosedForm) {
  const Trajectory traj(TwoPieces(), {"a", "b"});
  EXPECT_EQ(traj.dof(), 2u);
  EXPECT_EQ(traj.pieces(), 2u);
  EXPECT_DOUBLE_EQ(traj.duration(), 3.0);
  for (double t : {0.0, 0.1, 0.37, 0.5, 0.999}) {
    for (int d = 0; d <= 4; ++d) {
      const auto v = traj.Evaluate(t, d);
      EXPECT_NEAR(v[0], Q(t, d), 1e-12) << "t=" << t << " d=" << d;
      const double b = d == 0 ? 5 - t : d == 1 ? -1.0 : 0.0;
      EXPECT_NEAR(v[1], b, 1e-12) << "t=" << t << " d=" << d;
    }
  }
  for (double t : {1.0, 1.5, 2.25, 3.0}) {  // a breakpoint starts the next piece
    const double tau = t - 1.0;
    const double a[] = {7 + tau * tau / 2, tau, 1.0, 0.0};
    const double b[] = {4 + 0.1 * std::cos(2 * tau), -0.2 * std::sin(2 * tau),
                        -0.4 * std::cos(2 * tau), 0.8 * std::sin(2 * tau)};
    for (int d = 0; d <= 3; ++d) {
      const auto v = traj.Evaluate(t, d);
      EXPECT_NEAR(v[0], a[d], 1e-12) << "t=" << t << " d=" << d;
      EXPECT_NEAR(v[1], b[d], 1e-12) << "t=" << t << " d=" << d;
    }
  }
}

TEST(Trajectory, OutsideTheSpanTheEndPointsHold) {
  const Trajectory traj(TwoPieces());
  const auto start = traj.Evaluate(0.0), end = traj.Evaluate(3.0);
  EXPECT_EQ(traj.Evaluate(-1.0), start);
  EXPECT_EQ(traj.Evaluate(10.0), end);
  for (int d = 1; d <= 3; ++d) {
    EXPECT_EQ(traj.Evaluate(-1e-9, d), std::vector<double>(2, 0.0));
    EXPECT_EQ(traj.Evaluate(3.0 + 1e-9, d), std::vector<double>(2, 0.0));
  }
  EXPECT_NE(traj.Evaluate(3.0, 1)[1], 0.0);  // at the end itself: the last piece's value
}

TEST(Trajectory, SampleTimesStartAtZeroAndEndExactlyAtTheDuration) {
  auto m = TwoPieces();
  m.set_breakpoints(2, 1.0101);
  const auto times = Trajectory(m).SampleTimes(0.004);
  ASSERT_EQ(times.size(), 254u);  // 0 .. 252 * 0.004 = 1.008, then the end 1.0101
  EXPECT_EQ(times.front(), 0.0);
  EXPECT_EQ(times.back(), 1.0101);
  for (std::size_t k = 0; k + 1 < times.size(); ++k) EXPECT_EQ(times[k], 0.004 * k);
  // A whole number of periods: no near-duplicate sample, the last one is the end itself.
  m.set_breakpoints(2, 2.0);
  const auto whole = Trajectory(m).SampleTimes(0.004);
  ASSERT_EQ(whole.size(), 501u);
  EXPECT_EQ(whole.back(), 2.0);
  // Closer than period * 1e-6 to the end: replaced by the end.
  m.set_breakpoints(2, 2.0 + 1e-10);
  const auto near = Trajectory(m).SampleTimes(0.004);
  ASSERT_EQ(near.size(), 501u);
  EXPECT_EQ(near.back(), 2.0 + 1e-10);
  EXPECT_THROW(Trajectory(m).SampleTimes(0.0), std::invalid_argument);
  EXPECT_THROW(Trajectory(m).SampleTimes(std::nan("")), std::invalid_argument);
}

TEST(Trajectory, SampleIsAJointTrajectoryOfTheEvaluations) {
  const Trajectory traj(TwoPieces(), {"a", "b"});
  const auto jt = traj.Sample(0.25);
  EXPECT_EQ(jt.joint_names, (std::vector<std::string>{"a", "b"}));
  ASSERT_EQ(jt.points.size(), 13u);
  for (const auto& p : jt.points) {
    if (p.time_from_start < 1.0) {
      EXPECT_NEAR(p.positions[0], Q(p.time_from_start, 0), 1e-12);
      EXPECT_NEAR(p.velocities[0], Q(p.time_from_start, 1), 1e-12);
      EXPECT_NEAR(p.accelerations[0], Q(p.time_from_start, 2), 1e-12);
    }
  }
}

TEST(Trajectory, RejectsMalformedMessages) {
  PiecewiseTrajectory empty;
  EXPECT_THROW(Trajectory{empty}, std::invalid_argument);
  auto m = TwoPieces();
  m.add_breakpoints(4.0);
  EXPECT_THROW(Trajectory{m}, std::invalid_argument);  // 4 breakpoints, 2 pieces
  m = TwoPieces();
  m.set_breakpoints(1, 5.0);
  EXPECT_THROW(Trajectory{m}, std::invalid_argument);  // decreasing
  m = TwoPieces();
  m.mutable_pieces(1)->mutable_joints()->RemoveLast();
  EXPECT_THROW(Trajectory{m}, std::invalid_argument);  // joint counts differ
  m = TwoPieces();
  m.mutable_pieces(0)->mutable_joints(0)->set_coefficients(0, std::nan(""));
  EXPECT_THROW(Trajectory{m}, std::invalid_argument);
  EXPECT_THROW(Trajectory(TwoPieces(), {"only_one"}), std::invalid_argument);
}

TEST(Duration, SecondsRoundTripToTheNanosecond) {
  google::protobuf::Duration d;
  isochron::SetSeconds(2.5, &d);
  EXPECT_EQ(d.seconds(), 2);
  EXPECT_EQ(d.nanos(), 500000000);
  isochron::SetSeconds(0.004, &d);
  EXPECT_EQ(d.seconds(), 0);
  EXPECT_EQ(d.nanos(), 4000000);
  EXPECT_EQ(isochron::Seconds(d), 0.004);
  EXPECT_THROW(isochron::SetSeconds(std::numeric_limits<double>::infinity(), &d),
               std::invalid_argument);
}

}  // namespace
