// Local evaluation of the parametric trajectory the service returns.
//
// A PiecewiseTrajectory (proto/isochron/v1/isochron.proto) is piecewise in time. On piece i
// (breakpoints[i] <= t <= breakpoints[i+1]), in the local time tau = t - breakpoints[i] (s),
// joint j moves as
//
//   q_j(tau) = sum_k c[i][j][k] tau^k + s[i][j] sin(w[i][j] tau) + c0[i][j] cos(w[i][j] tau)
//
// with the coefficients lowest order first (rad / s^k), the harmonic amplitudes in rad and w
// the angular frequency in rad/s. Outside [0, duration] the end points hold: the position is
// the end position and every derivative is zero. Evaluated at the same times, this reproduces
// the server's Sample stream (tested to 1e-9).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "isochron/v1/isochron.pb.h"

namespace isochron {

// One point of a JointTrajectory (the shape of ROS trajectory_msgs/JointTrajectoryPoint).
struct JointTrajectoryPoint {
  std::vector<double> positions;      // rad (or m), one per joint
  std::vector<double> velocities;     // rad/s
  std::vector<double> accelerations;  // rad/s^2
  double time_from_start = 0.0;       // s
};

// The shape of ROS trajectory_msgs/JointTrajectory: joint names and time-stamped points.
struct JointTrajectory {
  std::vector<std::string> joint_names;
  std::vector<JointTrajectoryPoint> points;
};

class Trajectory {
 public:
  // Validates the message (at least one piece, len(breakpoints) = pieces + 1, non-decreasing
  // breakpoints, the same joint count in every piece, finite numbers); throws
  // std::invalid_argument otherwise. Joints may carry coefficient lists of different lengths.
  explicit Trajectory(const v1::PiecewiseTrajectory& message,
                      std::vector<std::string> joint_names = {});

  std::size_t dof() const { return dof_; }
  std::size_t pieces() const { return breakpoints_.size() - 1; }
  double duration() const { return breakpoints_.back() - breakpoints_.front(); }
  const std::vector<double>& breakpoints() const { return breakpoints_; }
  const std::vector<std::string>& joint_names() const { return joint_names_; }

  // The derivative-th time derivative at t (s), one value per joint: 0 position (rad),
  // 1 velocity (rad/s), 2 acceleration (rad/s^2), 3 jerk (rad/s^3), ...
  std::vector<double> Evaluate(double t, int derivative = 0) const;
  // The same into out (resized to dof()), without allocating once out has the size.
  void Evaluate(double t, int derivative, std::vector<double>* out) const;

  // Times 0, T, 2T, ... with the end time always the last one: a last regular sample closer
  // than T * 1e-6 to the end is replaced by the end (the service's Sample rule).
  std::vector<double> SampleTimes(double period) const;

  // Positions, velocities and accelerations at SampleTimes(period).
  JointTrajectory Sample(double period) const;

 private:
  struct Poly {
    std::vector<double> coefficients;  // lowest order first
    double sine = 0.0, cosine = 0.0, angular_frequency = 0.0;
  };
  std::vector<double> breakpoints_;
  std::vector<std::vector<Poly>> pieces_;  // [piece][joint]
  std::vector<std::string> joint_names_;
  std::size_t dof_ = 0;
};

// The points of a Sample stream, collected: joint names of the first chunk, every point.
JointTrajectory ToJointTrajectory(const std::vector<v1::SampleResponse>& chunks);

// One TrajectoryPoint message as a JointTrajectoryPoint.
JointTrajectoryPoint ToJointTrajectoryPoint(const v1::TrajectoryPoint& point);

// Seconds of a google.protobuf.Duration, and back (rounded to the nanosecond).
double Seconds(const google::protobuf::Duration& d);
void SetSeconds(double seconds, google::protobuf::Duration* d);

}  // namespace isochron
