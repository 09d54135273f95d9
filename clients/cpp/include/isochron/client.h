// isochron::Client: the C++ client of isochron.v1.TrajectoryService.
//
//   isochron::Client client("localhost:50051");
//   isochron::v1::PlanResponse plan = client.Plan(request);           // throws isochron::Error
//   isochron::Trajectory traj(plan.results(0).trajectory(), {plan.joint_names().begin(),
//                                                            plan.joint_names().end()});
//   client.Sample(isochron::MakeSampleRequest(request, "ruckig", 0.004),
//                 [](const isochron::JointTrajectoryPoint& p) { /* control step */ return true; });
//
// The channel is built with a service config: a client-side load-balancing policy
// (round_robin by default, across every address the target resolves to, e.g. the replicas of
// a headless Kubernetes Service behind dns:///isochron.cell.svc:50051) and a retry policy for
// UNAVAILABLE (a replica restarting or not yet ready). Every call has a deadline: the one in
// CallOptions, else the client's default. A failed call throws isochron::Error with the gRPC
// code, the ErrorInfo reason and the BadRequest field violations.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "isochron/error.h"
#include "isochron/trajectory.h"
#include "isochron/v1/isochron.grpc.pb.h"
#include "isochron/v1/isochron.pb.h"

namespace isochron {

using DoubleSeconds = std::chrono::duration<double>;

// Retry of calls that fail before the server answered (gRPC's retryPolicy).
struct RetryPolicy {
  int max_attempts = 5;               // gRPC caps this at 5; 1 turns retries off
  DoubleSeconds initial_backoff{0.1};     // the n-th retry waits random(0, min(initial * m^(n-1), max))
  DoubleSeconds max_backoff{2.0};
  double backoff_multiplier = 2.0;
  std::vector<std::string> retryable_codes{"UNAVAILABLE"};
};

struct ClientOptions {
  // Default deadline of each call (a Sample stream's covers the whole stream).
  DoubleSeconds timeout{60.0};
  // Client-side load-balancing policy; "" leaves gRPC's default (pick_first).
  std::string load_balancing = "round_robin";
  RetryPolicy retry;
  // Largest message sent or received (a Plan answer with every trajectory can pass 4 MiB).
  int max_message_bytes = 64 * 1024 * 1024;
};

// Per-call options.
struct CallOptions {
  // Deadline of this call; default: ClientOptions::timeout.
  std::optional<DoubleSeconds> timeout;
  // Sent as x-request-id (1-64 of A-Za-z0-9._:-); the server logs it and answers with it.
  std::string request_id;
  // Wait for the channel to connect (within the deadline) instead of failing UNAVAILABLE.
  bool wait_for_ready = false;
};

// The service config JSON the channel is built with.
std::string ServiceConfigJson(const ClientOptions& options);

// A SampleRequest for one method of a plan at a controller period (s).
v1::SampleRequest MakeSampleRequest(const v1::PlanRequest& plan, const std::string& method,
                                    double period_s, std::uint32_t chunk_size = 0);

// What a Sample stream said besides its points.
struct SampleSummary {
  std::vector<std::string> joint_names;
  std::uint64_t total_points = 0;  // announced by the server
  std::uint64_t received = 0;      // delivered to the caller
  v1::MethodResult result;         // the sampled method's result (no trajectory)
  bool stopped_early = false;      // the callback returned false
};

// A Sample stream read by a background thread into a bounded queue: the control loop pops a
// point per period; when the queue is full the reader stops reading, and gRPC's flow control
// holds the server back. Destroying it cancels the stream.
class SampleQueue {
 public:
  ~SampleQueue();
  SampleQueue(const SampleQueue&) = delete;
  SampleQueue& operator=(const SampleQueue&) = delete;

  enum class Pop { kPoint, kEnd, kTimeout };
  // Blocks until a point is available (kPoint), the stream is over and drained (kEnd: call
  // Finish()), or the timeout passed (kTimeout).
  Pop Next(JointTrajectoryPoint* point, DoubleSeconds timeout = DoubleSeconds{3600.0});
  // Waits until the first chunk arrived (or the stream ended); the summary so far.
  SampleSummary WaitHeader();
  // Stops the stream (the server stops sampling); Next() then drains what was queued.
  void Cancel();
  // Waits for the stream's end; throws isochron::Error when it failed (not after Cancel()),
  // or DATA_LOSS when fewer points arrived than announced. The summary of the whole stream.
  SampleSummary Finish();
  std::size_t capacity() const { return capacity_; }

 private:
  friend class Client;
  SampleQueue(std::unique_ptr<grpc::ClientContext> context, std::size_t capacity);
  void Run(std::unique_ptr<grpc::ClientReader<v1::SampleResponse>> reader);

  std::unique_ptr<grpc::ClientContext> context_;
  std::size_t capacity_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<JointTrajectoryPoint> queue_;
  SampleSummary summary_;
  bool header_ = false, done_ = false, cancelled_ = false;
  std::uint64_t pushed_ = 0;
  grpc::Status status_;
  std::thread reader_;
};

class Client {
 public:
  // A channel to address ("host:port" or any gRPC target, e.g. dns:///name:port).
  explicit Client(const std::string& address, ClientOptions options = {});
  // Use this channel as is (its own service config and credentials).
  explicit Client(std::shared_ptr<grpc::Channel> channel, ClientOptions options = {});

  // Waits until the channel is connected; false when not within timeout.
  bool WaitForConnected(DoubleSeconds timeout);

  // Plan every requested method side by side.
  v1::PlanResponse Plan(const v1::PlanRequest& request, const CallOptions& call = {});

  // Stream one method's samples into on_point, one call per point in time order (first at
  // t = 0, last exactly at the end, request.sample_period apart). on_point returning false
  // cancels the stream. Throws isochron::Error on failure and DATA_LOSS when the stream ends
  // short of the announced count.
  SampleSummary Sample(const v1::SampleRequest& request,
                       const std::function<bool(const JointTrajectoryPoint&)>& on_point,
                       const CallOptions& call = {});
  // The whole stream collected, with the joint names.
  JointTrajectory SampleAll(const v1::SampleRequest& request, const CallOptions& call = {},
                            SampleSummary* summary = nullptr);
  // Start a stream read into a bounded queue of at most capacity points.
  std::unique_ptr<SampleQueue> SampleToQueue(const v1::SampleRequest& request,
                                             std::size_t capacity, const CallOptions& call = {});

  v1::ListRobotsResponse ListRobots(const CallOptions& call = {});
  v1::ListMethodsResponse ListMethods(const CallOptions& call = {});

  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }
  const ClientOptions& options() const { return options_; }

 private:
  std::unique_ptr<grpc::ClientContext> Context(const CallOptions& call) const;

  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::TrajectoryService::Stub> stub_;
};

}  // namespace isochron
