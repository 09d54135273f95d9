#include "isochron/client.h"

#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace isochron {
namespace {

// A duration in the form the service config wants: "0.1s".
std::string JsonSeconds(DoubleSeconds d) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "\"%.9gs\"", d.count());
  return buf;
}

std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

grpc::ChannelArguments ChannelArgs(const ClientOptions& options) {
  grpc::ChannelArguments args;
  args.SetServiceConfigJSON(ServiceConfigJson(options));
  args.SetMaxReceiveMessageSize(options.max_message_bytes);
  args.SetMaxSendMessageSize(options.max_message_bytes);
  return args;
}

void Check(const grpc::Status& status) {
  if (!status.ok()) throw Error::FromStatus(status);
}

}  // namespace

std::string ServiceConfigJson(const ClientOptions& options) {
  std::ostringstream json;
  json << "{";
  if (!options.load_balancing.empty()) {
    json << "\"loadBalancingConfig\":[{" << JsonString(options.load_balancing) << ":{}}],";
  }
  json << "\"methodConfig\":[{\"name\":[{\"service\":\"isochron.v1.TrajectoryService\"}]";
  const RetryPolicy& r = options.retry;
  if (r.max_attempts > 1 && !r.retryable_codes.empty()) {
    json << ",\"retryPolicy\":{\"maxAttempts\":" << r.max_attempts
         << ",\"initialBackoff\":" << JsonSeconds(r.initial_backoff)
         << ",\"maxBackoff\":" << JsonSeconds(r.max_backoff)
         << ",\"backoffMultiplier\":" << r.backoff_multiplier << ",\"retryableStatusCodes\":[";
    for (std::size_t i = 0; i < r.retryable_codes.size(); ++i) {
      json << (i ? "," : "") << JsonString(r.retryable_codes[i]);
    }
    json << "]}";
  }
  json << "}]}";
  return json.str();
}

v1::SampleRequest MakeSampleRequest(const v1::PlanRequest& plan, const std::string& method,
                                    double period_s, std::uint32_t chunk_size) {
  if (!(period_s > 0.0) || !std::isfinite(period_s)) {
    throw std::invalid_argument("the sample period must be positive and finite");
  }
  v1::SampleRequest request;
  *request.mutable_plan() = plan;
  request.set_method(method);
  SetSeconds(period_s, request.mutable_sample_period());
  request.set_chunk_size(chunk_size);
  return request;
}

// ------------------------------------------------------------------------------ Client
Client::Client(const std::string& address, ClientOptions options)
    : options_(std::move(options)),
      channel_(grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(),
                                         ChannelArgs(options_))),
      stub_(v1::TrajectoryService::NewStub(channel_)) {}

Client::Client(std::shared_ptr<grpc::Channel> channel, ClientOptions options)
    : options_(std::move(options)),
      channel_(std::move(channel)),
      stub_(v1::TrajectoryService::NewStub(channel_)) {}

bool Client::WaitForConnected(DoubleSeconds timeout) {
  return channel_->WaitForConnected(std::chrono::system_clock::now() +
                                    std::chrono::duration_cast<std::chrono::nanoseconds>(timeout));
}

std::unique_ptr<grpc::ClientContext> Client::Context(const CallOptions& call) const {
  auto context = std::make_unique<grpc::ClientContext>();
  const DoubleSeconds timeout = call.timeout.value_or(options_.timeout);
  context->set_deadline(std::chrono::system_clock::now() +
                        std::chrono::duration_cast<std::chrono::nanoseconds>(timeout));
  if (!call.request_id.empty()) context->AddMetadata("x-request-id", call.request_id);
  context->set_wait_for_ready(call.wait_for_ready);
  return context;
}

v1::PlanResponse Client::Plan(const v1::PlanRequest& request, const CallOptions& call) {
  auto context = Context(call);
  v1::PlanResponse response;
  Check(stub_->Plan(context.get(), request, &response));
  return response;
}

v1::ListRobotsResponse Client::ListRobots(const CallOptions& call) {
  auto context = Context(call);
  v1::ListRobotsResponse response;
  Check(stub_->ListRobots(context.get(), v1::ListRobotsRequest(), &response));
  return response;
}

v1::ListMethodsResponse Client::ListMethods(const CallOptions& call) {
  auto context = Context(call);
  v1::ListMethodsResponse response;
  Check(stub_->ListMethods(context.get(), v1::ListMethodsRequest(), &response));
  return response;
}

SampleSummary Client::Sample(const v1::SampleRequest& request,
                             const std::function<bool(const JointTrajectoryPoint&)>& on_point,
                             const CallOptions& call) {
  auto context = Context(call);
  auto reader = stub_->Sample(context.get(), request);
  SampleSummary summary;
  v1::SampleResponse chunk;
  bool first = true;
  while (!summary.stopped_early && reader->Read(&chunk)) {
    if (first) {
      summary.joint_names.assign(chunk.joint_names().begin(), chunk.joint_names().end());
      summary.total_points = chunk.total_points();
      summary.result = chunk.result();
      first = false;
    }
    for (const auto& point : chunk.points()) {
      ++summary.received;
      if (!on_point(ToJointTrajectoryPoint(point))) {
        summary.stopped_early = true;
        context->TryCancel();
        break;
      }
    }
  }
  grpc::Status status = reader->Finish();
  if (summary.stopped_early) return summary;
  Check(status);
  if (first) throw Error(grpc::StatusCode::INTERNAL, "the Sample stream was empty");
  if (summary.received != summary.total_points) {
    throw Error(grpc::StatusCode::DATA_LOSS,
                "stream announced " + std::to_string(summary.total_points) + " samples, " +
                    std::to_string(summary.received) + " arrived");
  }
  return summary;
}

JointTrajectory Client::SampleAll(const v1::SampleRequest& request, const CallOptions& call,
                                  SampleSummary* summary) {
  JointTrajectory out;
  SampleSummary s = Sample(
      request,
      [&out](const JointTrajectoryPoint& p) {
        out.points.push_back(p);
        return true;
      },
      call);
  out.joint_names = s.joint_names;
  if (summary != nullptr) *summary = std::move(s);
  return out;
}

std::unique_ptr<SampleQueue> Client::SampleToQueue(const v1::SampleRequest& request,
                                                   std::size_t capacity,
                                                   const CallOptions& call) {
  if (capacity == 0) throw std::invalid_argument("the queue capacity must be at least 1");
  std::unique_ptr<SampleQueue> queue(new SampleQueue(Context(call), capacity));
  auto reader = stub_->Sample(queue->context_.get(), request);
  SampleQueue* q = queue.get();
  queue->reader_ = std::thread(
      [q, r = std::move(reader)]() mutable { q->Run(std::move(r)); });
  return queue;
}

// ------------------------------------------------------------------------------ SampleQueue
SampleQueue::SampleQueue(std::unique_ptr<grpc::ClientContext> context, std::size_t capacity)
    : context_(std::move(context)), capacity_(capacity) {}

SampleQueue::~SampleQueue() {
  Cancel();
  if (reader_.joinable()) reader_.join();
}

void SampleQueue::Run(std::unique_ptr<grpc::ClientReader<v1::SampleResponse>> reader) {
  v1::SampleResponse chunk;
  bool stop = false;
  while (!stop && reader->Read(&chunk)) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!header_) {
      summary_.joint_names.assign(chunk.joint_names().begin(), chunk.joint_names().end());
      summary_.total_points = chunk.total_points();
      summary_.result = chunk.result();
      header_ = true;
      changed_.notify_all();
    }
    for (const auto& point : chunk.points()) {
      changed_.wait(lock, [this] { return queue_.size() < capacity_ || cancelled_; });
      if (cancelled_) {
        stop = true;
        break;
      }
      queue_.push_back(ToJointTrajectoryPoint(point));
      ++pushed_;
      changed_.notify_all();
    }
  }
  grpc::Status status = reader->Finish();
  std::lock_guard<std::mutex> lock(mutex_);
  status_ = std::move(status);
  done_ = true;
  changed_.notify_all();
}

SampleQueue::Pop SampleQueue::Next(JointTrajectoryPoint* point, DoubleSeconds timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  const bool ready = changed_.wait_for(lock, timeout, [this] { return !queue_.empty() || done_; });
  if (!queue_.empty()) {
    *point = std::move(queue_.front());
    queue_.pop_front();
    ++summary_.received;
    changed_.notify_all();
    return Pop::kPoint;
  }
  return ready ? Pop::kEnd : Pop::kTimeout;
}

SampleSummary SampleQueue::WaitHeader() {
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [this] { return header_ || done_; });
  return summary_;
}

void SampleQueue::Cancel() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (done_ || cancelled_) return;
  cancelled_ = true;
  summary_.stopped_early = true;
  context_->TryCancel();
  changed_.notify_all();
}

SampleSummary SampleQueue::Finish() {
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [this] { return done_; });
  if (cancelled_) return summary_;
  Check(status_);
  if (!header_) throw Error(grpc::StatusCode::INTERNAL, "the Sample stream was empty");
  if (pushed_ != summary_.total_points) {
    throw Error(grpc::StatusCode::DATA_LOSS,
                "stream announced " + std::to_string(summary_.total_points) + " samples, " +
                    std::to_string(pushed_) + " arrived");
  }
  return summary_;
}

}  // namespace isochron
