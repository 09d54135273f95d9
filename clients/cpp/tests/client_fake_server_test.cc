// isochron::Client against in-process fake servers whose behaviour the test dictates: the
// retry policy (UNAVAILABLE retried, other codes not), the per-call deadline, round_robin
// across two servers, and the decoding of a google.rpc.Status the test encoded itself.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>

#include "google/rpc/error_details.pb.h"
#include "google/rpc/status.pb.h"
#include "isochron/client.h"

namespace {

namespace v1 = isochron::v1;

class FakeService final : public v1::TrajectoryService::Service {
 public:
  std::atomic<int> calls{0};
  std::atomic<int> fail_first{0};  // this many calls answer fail_code
  grpc::StatusCode fail_code = grpc::StatusCode::UNAVAILABLE;
  std::string fail_details;         // grpc-status-details-bin of the failures
  std::chrono::milliseconds delay{0};
  std::string name = "fake";

  grpc::Status ListRobots(grpc::ServerContext*, const v1::ListRobotsRequest*,
                          v1::ListRobotsResponse* reply) override {
    const int n = ++calls;
    if (n <= fail_first) return grpc::Status(fail_code, "not now", fail_details);
    reply->add_robots()->set_name(name);
    return grpc::Status::OK;
  }

  grpc::Status ListMethods(grpc::ServerContext* context, const v1::ListMethodsRequest*,
                           v1::ListMethodsResponse* reply) override {
    ++calls;
    const auto until = std::chrono::steady_clock::now() + delay;
    while (std::chrono::steady_clock::now() < until && !context->IsCancelled()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    reply->add_methods()->set_name("slow");
    return grpc::Status::OK;
  }
};

struct FakeServer {
  FakeService service;
  std::unique_ptr<grpc::Server> server;
  int port = 0;

  FakeServer() {
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(&service);
    server = builder.BuildAndStart();
  }
  ~FakeServer() { server->Shutdown(std::chrono::system_clock::now()); }
  std::string address() const { return "127.0.0.1:" + std::to_string(port); }
};

isochron::ClientOptions FastRetries() {
  isochron::ClientOptions options;
  options.timeout = isochron::DoubleSeconds(10.0);
  options.retry.initial_backoff = isochron::DoubleSeconds(0.01);
  options.retry.max_backoff = isochron::DoubleSeconds(0.05);
  return options;
}

TEST(ClientFakeServer, UnavailableIsRetriedUpToMaxAttempts) {
  FakeServer fake;
  fake.service.fail_first = 3;
  isochron::Client client(fake.address(), FastRetries());
  const auto robots = client.ListRobots();
  ASSERT_EQ(robots.robots_size(), 1);
  EXPECT_EQ(fake.service.calls.load(), 4);  // 3 failures + the answer, one call for the caller

  fake.service.calls = 0;
  fake.service.fail_first = 10;  // more than the 5 attempts
  try {
    client.ListRobots();
    FAIL() << "expected UNAVAILABLE";
  } catch (const isochron::Error& err) {
    EXPECT_EQ(err.code(), grpc::StatusCode::UNAVAILABLE);
  }
  EXPECT_EQ(fake.service.calls.load(), 5);
}

TEST(ClientFakeServer, OtherCodesAreNotRetried) {
  FakeServer fake;
  fake.service.fail_first = 1;
  fake.service.fail_code = grpc::StatusCode::INVALID_ARGUMENT;
  isochron::Client client(fake.address(), FastRetries());
  EXPECT_THROW(client.ListRobots(), isochron::Error);
  EXPECT_EQ(fake.service.calls.load(), 1);
}

TEST(ClientFakeServer, NoRetriesWhenTurnedOff) {
  FakeServer fake;
  fake.service.fail_first = 1;
  auto options = FastRetries();
  options.retry.max_attempts = 1;
  isochron::Client client(fake.address(), options);
  EXPECT_THROW(client.ListRobots(), isochron::Error);
  EXPECT_EQ(fake.service.calls.load(), 1);
}

TEST(ClientFakeServer, PerCallDeadlineCutsASlowCall) {
  FakeServer fake;
  fake.service.delay = std::chrono::milliseconds(3000);
  isochron::Client client(fake.address(), FastRetries());
  ASSERT_TRUE(client.WaitForConnected(isochron::DoubleSeconds(5.0)));
  isochron::CallOptions call;
  call.timeout = isochron::DoubleSeconds(0.2);
  const auto start = std::chrono::steady_clock::now();
  try {
    client.ListMethods(call);
    FAIL() << "expected DEADLINE_EXCEEDED";
  } catch (const isochron::Error& err) {
    EXPECT_EQ(err.code(), grpc::StatusCode::DEADLINE_EXCEEDED);
    EXPECT_EQ(err.code_name(), "DEADLINE_EXCEEDED");
    EXPECT_EQ(err.reason(), "");
  }
  const double waited = isochron::DoubleSeconds(std::chrono::steady_clock::now() - start).count();
  EXPECT_GE(waited, 0.19);
  EXPECT_LT(waited, 2.0);
  fake.service.delay = std::chrono::milliseconds(0);
  EXPECT_EQ(client.ListMethods(call).methods(0).name(), "slow");  // the client is still usable
}

TEST(ClientFakeServer, RoundRobinSpreadsCallsOverEveryAddress) {
  FakeServer a, b;
  a.service.name = "a";
  b.service.name = "b";
  // One target resolving to both servers, as a headless Service's DNS name does.
  isochron::Client client("ipv4:" + a.address() + "," + b.address(), FastRetries());
  ASSERT_TRUE(client.WaitForConnected(isochron::DoubleSeconds(5.0)));
  // The channel is READY with the first connected address; the other may take a moment.
  int seen_a = 0, seen_b = 0;
  for (int i = 0; i < 200 && (seen_a < 10 || seen_b < 10); ++i) {
    const auto name = client.ListRobots().robots(0).name();
    (name == "a" ? seen_a : seen_b) += 1;
  }
  EXPECT_EQ(client.channel()->GetLoadBalancingPolicyName(), "round_robin");
  EXPECT_GE(seen_a, 10);
  EXPECT_GE(seen_b, 10);
  seen_a = seen_b = 0;
  for (int i = 0; i < 20; ++i) {  // once both are connected, strictly in turn
    const auto name = client.ListRobots().robots(0).name();
    (name == "a" ? seen_a : seen_b) += 1;
  }
  EXPECT_EQ(seen_a, 10);
  EXPECT_EQ(seen_b, 10);

  auto pick_first = FastRetries();
  pick_first.load_balancing = "";
  isochron::Client sticky("ipv4:" + a.address() + "," + b.address(), pick_first);
  std::string first = sticky.ListRobots().robots(0).name();
  for (int i = 0; i < 10; ++i) EXPECT_EQ(sticky.ListRobots().robots(0).name(), first);
}

TEST(ClientFakeServer, ErrorDetailsAreDecoded) {
  google::rpc::Status status;
  status.set_code(static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  status.set_message("limits[1].max_velocity: must be positive, got -1.0");
  google::rpc::ErrorInfo info;
  info.set_reason("INVALID_LIMIT");
  info.set_domain("isochron.dev");
  (*info.mutable_metadata())["request_id"] = "req-42";
  status.add_details()->PackFrom(info);
  google::rpc::BadRequest bad;
  auto* v = bad.add_field_violations();
  v->set_field("limits[1].max_velocity");
  v->set_description("must be positive, got -1.0");
  v = bad.add_field_violations();
  v->set_field("limits[0].max_jerk");
  v->set_description("must be positive, got 0.0");
  status.add_details()->PackFrom(bad);

  FakeServer fake;
  fake.service.fail_first = 1;
  fake.service.fail_code = grpc::StatusCode::INVALID_ARGUMENT;
  fake.service.fail_details = status.SerializeAsString();
  isochron::Client client(fake.address(), FastRetries());
  try {
    client.ListRobots();
    FAIL() << "expected INVALID_ARGUMENT";
  } catch (const isochron::Error& err) {
    EXPECT_EQ(err.code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(err.message(), "limits[1].max_velocity: must be positive, got -1.0");
    EXPECT_EQ(err.reason(), "INVALID_LIMIT");
    EXPECT_EQ(err.domain(), "isochron.dev");
    EXPECT_EQ(err.request_id(), "req-42");
    ASSERT_EQ(err.field_violations().size(), 2u);
    EXPECT_EQ(err.field_violations()[0].field, "limits[1].max_velocity");
    EXPECT_EQ(err.field_violations()[1].field, "limits[0].max_jerk");
    EXPECT_EQ(err.field_violations()[1].description, "must be positive, got 0.0");
    const std::string what = err.what();
    EXPECT_NE(what.find("INVALID_ARGUMENT (INVALID_LIMIT)"), std::string::npos) << what;
    EXPECT_NE(what.find("\n  limits[0].max_jerk: must be positive"), std::string::npos) << what;
  }
}

TEST(ErrorFromStatus, DetailsDisagreeingWithTheCodeOrUnparsableAreIgnored) {
  google::rpc::Status status;
  status.set_code(static_cast<int>(grpc::StatusCode::NOT_FOUND));
  google::rpc::ErrorInfo info;
  info.set_reason("SOMETHING");
  status.add_details()->PackFrom(info);
  const auto err = isochron::Error::FromStatus(
      grpc::Status(grpc::StatusCode::INTERNAL, "boom", status.SerializeAsString()));
  EXPECT_EQ(err.code(), grpc::StatusCode::INTERNAL);
  EXPECT_EQ(err.message(), "boom");
  EXPECT_EQ(err.reason(), "");
  const auto junk = isochron::Error::FromStatus(
      grpc::Status(grpc::StatusCode::INTERNAL, "boom", std::string("\xff\xff\xff", 3)));
  EXPECT_EQ(junk.message(), "boom");
  EXPECT_TRUE(junk.field_violations().empty());
}

TEST(ServiceConfig, NamesThePolicyAndTheRetry) {
  isochron::ClientOptions options;
  const auto json = isochron::ServiceConfigJson(options);
  EXPECT_NE(json.find("\"loadBalancingConfig\":[{\"round_robin\":{}}]"), std::string::npos);
  EXPECT_NE(json.find("\"retryableStatusCodes\":[\"UNAVAILABLE\"]"), std::string::npos);
  EXPECT_NE(json.find("\"maxAttempts\":5"), std::string::npos);
  options.retry.max_attempts = 1;
  options.load_balancing = "";
  EXPECT_EQ(isochron::ServiceConfigJson(options),
            "{\"methodConfig\":[{\"name\":[{\"service\":\"isochron.v1.TrajectoryService\"}]}]}");
}

}  // namespace
