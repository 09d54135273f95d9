#include "isochron/trajectory.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

namespace isochron {
namespace {

constexpr double kHalfPi = 1.57079632679489661923;  // pi / 2

// k! / (k - d)!, the factor of c_k tau^(k-d) in the d-th derivative of c_k tau^k.
double FallingFactorial(int k, int d) {
  double f = 1.0;
  for (int i = k - d + 1; i <= k; ++i) f *= i;
  return f;
}

bool Finite(double x) { return std::isfinite(x); }

}  // namespace

Trajectory::Trajectory(const v1::PiecewiseTrajectory& message,
                       std::vector<std::string> joint_names)
    : joint_names_(std::move(joint_names)) {
  if (message.pieces_size() < 1) throw std::invalid_argument("the trajectory has no pieces");
  if (message.breakpoints_size() != message.pieces_size() + 1) {
    throw std::invalid_argument(std::to_string(message.breakpoints_size()) +
                                " breakpoints do not match " +
                                std::to_string(message.pieces_size()) + " pieces");
  }
  breakpoints_.assign(message.breakpoints().begin(), message.breakpoints().end());
  for (std::size_t i = 0; i < breakpoints_.size(); ++i) {
    if (!Finite(breakpoints_[i]) || (i > 0 && breakpoints_[i] < breakpoints_[i - 1])) {
      throw std::invalid_argument("breakpoints must be finite and non-decreasing");
    }
  }
  dof_ = static_cast<std::size_t>(message.pieces(0).joints_size());
  pieces_.reserve(message.pieces_size());
  for (const auto& piece : message.pieces()) {
    if (static_cast<std::size_t>(piece.joints_size()) != dof_) {
      throw std::invalid_argument("pieces have different joint counts");
    }
    std::vector<Poly> joints;
    joints.reserve(dof_);
    for (const auto& j : piece.joints()) {
      Poly p;
      p.coefficients.assign(j.coefficients().begin(), j.coefficients().end());
      p.sine = j.sine();
      p.cosine = j.cosine();
      p.angular_frequency = j.angular_frequency();
      bool finite = Finite(p.sine) && Finite(p.cosine) && Finite(p.angular_frequency);
      for (double c : p.coefficients) finite = finite && Finite(c);
      if (!finite) throw std::invalid_argument("the trajectory holds a non-finite number");
      joints.push_back(std::move(p));
    }
    pieces_.push_back(std::move(joints));
  }
  if (!joint_names_.empty() && joint_names_.size() != dof_) {
    throw std::invalid_argument(std::to_string(joint_names_.size()) + " joint names for " +
                                std::to_string(dof_) + " joints");
  }
}

std::vector<double> Trajectory::Evaluate(double t, int derivative) const {
  std::vector<double> out;
  Evaluate(t, derivative, &out);
  return out;
}

void Trajectory::Evaluate(double t, int derivative, std::vector<double>* out) const {
  if (derivative < 0) throw std::invalid_argument("derivative must be >= 0");
  out->assign(dof_, 0.0);
  const double t0 = breakpoints_.front(), t1 = breakpoints_.back();
  const bool inside = t >= t0 && t <= t1;
  if (derivative > 0 && !inside) return;  // the end points hold: every derivative is zero
  const double tc = std::min(std::max(t, t0), t1);
  // The last piece whose start is <= tc (a breakpoint starts the next piece), clipped.
  std::size_t i = static_cast<std::size_t>(
      std::upper_bound(breakpoints_.begin(), breakpoints_.end(), tc) - breakpoints_.begin());
  i = i == 0 ? 0 : std::min(i - 1, pieces() - 1);
  const double tau = tc - breakpoints_[i];
  for (std::size_t j = 0; j < dof_; ++j) {
    const Poly& p = pieces_[i][j];
    double v = 0.0;
    for (int k = static_cast<int>(p.coefficients.size()) - 1; k >= derivative; --k) {  // Horner
      v = v * tau + p.coefficients[k] * FallingFactorial(k, derivative);
    }
    if (p.sine != 0.0 || p.cosine != 0.0) {
      // d^n/dtau^n sin(w tau) = w^n sin(w tau + n pi / 2); the same for cos.
      const double w = p.angular_frequency;
      const double phase = w * tau + derivative * kHalfPi;
      v += std::pow(w, derivative) * (p.sine * std::sin(phase) + p.cosine * std::cos(phase));
    }
    (*out)[j] = v;
  }
}

std::vector<double> Trajectory::SampleTimes(double period) const {
  if (!(period > 0.0) || !Finite(period)) {
    throw std::invalid_argument("sample period must be positive and finite");
  }
  const double steps = std::floor(duration() / period + 1e-9);
  if (steps > 1e9) throw std::invalid_argument("more than 1e9 samples");
  const auto n = static_cast<std::size_t>(steps);
  std::vector<double> times;
  times.reserve(n + 2);
  for (std::size_t k = 0; k <= n; ++k) {
    times.push_back(breakpoints_.front() + period * static_cast<double>(k));
  }
  const double end = breakpoints_.back();
  if (end - times.back() > period * 1e-6) {
    times.push_back(end);
  } else {
    times.back() = end;
  }
  return times;
}

JointTrajectory Trajectory::Sample(double period) const {
  JointTrajectory out;
  out.joint_names = joint_names_;
  for (double t : SampleTimes(period)) {
    JointTrajectoryPoint p;
    Evaluate(t, 0, &p.positions);
    Evaluate(t, 1, &p.velocities);
    Evaluate(t, 2, &p.accelerations);
    p.time_from_start = t;
    out.points.push_back(std::move(p));
  }
  return out;
}

JointTrajectoryPoint ToJointTrajectoryPoint(const v1::TrajectoryPoint& point) {
  JointTrajectoryPoint p;
  p.positions.assign(point.positions().begin(), point.positions().end());
  p.velocities.assign(point.velocities().begin(), point.velocities().end());
  p.accelerations.assign(point.accelerations().begin(), point.accelerations().end());
  p.time_from_start = Seconds(point.time_from_start());
  return p;
}

JointTrajectory ToJointTrajectory(const std::vector<v1::SampleResponse>& chunks) {
  JointTrajectory out;
  if (chunks.empty()) return out;
  out.joint_names.assign(chunks.front().joint_names().begin(), chunks.front().joint_names().end());
  for (const auto& chunk : chunks) {
    for (const auto& point : chunk.points()) out.points.push_back(ToJointTrajectoryPoint(point));
  }
  return out;
}

double Seconds(const google::protobuf::Duration& d) {
  return static_cast<double>(d.seconds()) + static_cast<double>(d.nanos()) * 1e-9;
}

void SetSeconds(double seconds, google::protobuf::Duration* d) {
  if (!Finite(seconds)) throw std::invalid_argument("a time must be finite");
  const double ns = std::round(seconds * 1e9);
  if (std::fabs(ns) > 9.2e18) throw std::invalid_argument("a time out of range");
  const auto total = static_cast<long long>(ns);
  d->set_seconds(total / 1000000000LL);
  d->set_nanos(static_cast<int>(total % 1000000000LL));
}

}  // namespace isochron
