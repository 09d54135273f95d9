// isochron-cpp-plan: plan a JSON request with every method and print them side by side, or
// stream one method's samples at a controller period.
//
//   isochron-cpp-plan --address localhost:50051 examples/point_to_point.json
//   isochron-cpp-plan --address localhost:50051 examples/point_to_point.json --sample ruckig
//       --period 0.004
//
// Exit codes: 0 done, 1 the service refused the call (the error and its field violations are
// printed), 2 bad usage or a malformed request file.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "isochron/client.h"
#include "isochron/request.h"
#include "isochron/trajectory.h"

namespace {

const char kUsage[] =
    "usage: isochron-cpp-plan [--address HOST:PORT] [--timeout S] [--methods A,B]\n"
    "                         [--sample METHOD [--period S] [--chunk-size N]] FILE.json\n"
    "  --address   server address (default $ISOCHRON_ADDRESS or localhost:50051)\n"
    "  --timeout   deadline of the call in s (default 120)\n"
    "  --methods   comma-separated methods (overrides the file)\n"
    "  --sample    stream this method's samples; prints their count and the last point\n"
    "  --period    sample period in s (default 0.004)\n";

struct Args {
  std::string address;
  std::string file;
  std::string methods;
  std::string sample;
  double period = 0.004;
  double timeout = 120.0;
  unsigned chunk_size = 0;
};

[[noreturn]] void Usage(const std::string& why) {
  std::cerr << "isochron-cpp-plan: " << why << "\n" << kUsage;
  std::exit(2);
}

double Number(const std::string& flag, const std::string& text) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(v) || v <= 0.0) {
    Usage(flag + " wants a positive number, got '" + text + "'");
  }
  return v;
}

Args Parse(int argc, char** argv) {
  Args a;
  const char* env = std::getenv("ISOCHRON_ADDRESS");
  a.address = env && *env ? env : "localhost:50051";
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) Usage(arg + " needs a value");
      return argv[++i];
    };
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      std::exit(0);
    } else if (arg == "--address" || arg == "-a") {
      a.address = value();
    } else if (arg == "--timeout") {
      a.timeout = Number(arg, value());
    } else if (arg == "--methods" || arg == "-m") {
      a.methods = value();
    } else if (arg == "--sample") {
      a.sample = value();
    } else if (arg == "--period") {
      a.period = Number(arg, value());
    } else if (arg == "--chunk-size") {
      a.chunk_size = static_cast<unsigned>(Number(arg, value()));
    } else if (!arg.empty() && arg[0] == '-') {
      Usage("unknown option " + arg);
    } else if (a.file.empty()) {
      a.file = arg;
    } else {
      Usage("one request file only");
    }
  }
  if (a.file.empty()) Usage("a request file is required");
  return a;
}

// Max over the joints of peak / limit: inf when unbounded, NaN when no joint is limited.
double PeakUse(const isochron::v1::MethodResult& r, int quantity) {
  double use = std::numeric_limits<double>::quiet_NaN();
  for (const auto& jc : r.joint_checks()) {
    const auto& c = quantity == 0 ? jc.velocity() : quantity == 1 ? jc.acceleration() : jc.jerk();
    if (c.unbounded()) return std::numeric_limits<double>::infinity();
    if (c.limit() > 0.0) use = std::isnan(use) ? c.peak() / c.limit()
                                               : std::max(use, c.peak() / c.limit());
  }
  return use;
}

std::string Percent(double use) {
  if (std::isinf(use)) return "inf";
  if (std::isnan(use)) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", 100.0 * use);
  return buf;
}

std::string Continuity(isochron::v1::Continuity c) {
  switch (c) {
    case isochron::v1::CONTINUITY_C0: return "C0";
    case isochron::v1::CONTINUITY_C1: return "C1";
    case isochron::v1::CONTINUITY_C2: return "C2";
    case isochron::v1::CONTINUITY_DISCONTINUOUS: return "discontinuous";
    default: return "-";
  }
}

std::string Status(isochron::v1::MethodStatus s) {
  switch (s) {
    case isochron::v1::METHOD_STATUS_OK: return "OK";
    case isochron::v1::METHOD_STATUS_FAILED: return "FAILED";
    case isochron::v1::METHOD_STATUS_NOT_APPLICABLE: return "n/a";
    default: return "?";
  }
}

std::string Vector(const std::vector<double>& v) {
  std::ostringstream out;
  out.precision(9);
  out << "[";
  for (std::size_t i = 0; i < v.size(); ++i) out << (i ? ", " : "") << v[i];
  return out.str() + "]";
}

int PrintPlan(isochron::Client& client, const isochron::v1::PlanRequest& request,
              const isochron::CallOptions& call) {
  const auto plan = client.Plan(request, call);
  std::printf("%-24s %-8s %10s %7s %7s %7s %-9s %-10s %8s\n", "method", "status", "duration s",
              "vel %", "acc %", "jerk %", "limits ok", "continuity", "solve ms");
  for (const auto& r : plan.results()) {
    const double solve_ms = 1e3 * isochron::Seconds(r.solve_time());
    if (r.status() != isochron::v1::METHOD_STATUS_OK) {
      std::printf("%-24s %-8s %10s %7s %7s %7s %-9s %-10s %8.1f\n", r.method().c_str(),
                  Status(r.status()).c_str(), "", "", "", "", "", "", solve_ms);
      continue;
    }
    std::printf("%-24s %-8s %10.3f %7s %7s %7s %-9s %-10s %8.1f\n", r.method().c_str(), "OK",
                isochron::Seconds(r.duration()), Percent(PeakUse(r, 0)).c_str(),
                Percent(PeakUse(r, 1)).c_str(), Percent(PeakUse(r, 2)).c_str(),
                r.limits_ok() ? "yes" : "no", Continuity(r.continuity()).c_str(), solve_ms);
  }
  std::printf("request %s\n", plan.request_id().c_str());
  for (const auto& r : plan.results()) {
    if (r.status() != isochron::v1::METHOD_STATUS_OK) {
      std::printf("%s: %s: %s\n", r.method().c_str(), r.reason().c_str(), r.message().c_str());
    }
  }
  return 0;
}

int PrintSamples(isochron::Client& client, const isochron::v1::PlanRequest& request,
                 const Args& args, const isochron::CallOptions& call) {
  // The control-loop pattern: a bounded queue filled by the stream, popped one point per
  // period (here as fast as it comes: this program only counts).
  auto queue = client.SampleToQueue(
      isochron::MakeSampleRequest(request, args.sample, args.period, args.chunk_size), 256, call);
  isochron::JointTrajectoryPoint point, last;
  std::uint64_t count = 0;
  while (queue->Next(&point) == isochron::SampleQueue::Pop::kPoint) {
    last = point;
    ++count;
  }
  const auto summary = queue->Finish();
  std::string joints;
  for (std::size_t i = 0; i < summary.joint_names.size(); ++i) {
    joints += (i ? ", " : "") + summary.joint_names[i];
  }
  std::printf("%s: %llu samples every %g ms, t = 0 .. %.6f s, joints %s\n", args.sample.c_str(),
              static_cast<unsigned long long>(count), 1e3 * args.period, last.time_from_start,
              joints.c_str());
  std::printf("last point: t = %.9f s, positions %s rad, velocities %s rad/s, "
              "accelerations %s rad/s^2\n",
              last.time_from_start, Vector(last.positions).c_str(),
              Vector(last.velocities).c_str(), Vector(last.accelerations).c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = Parse(argc, argv);
  isochron::v1::PlanRequest request;
  try {
    request = isochron::LoadPlanRequest(args.file);
  } catch (const isochron::RequestError& err) {
    std::cerr << "bad request file: " << err.what() << "\n";
    return 2;
  }
  if (!args.methods.empty()) {
    request.clear_methods();
    std::stringstream list(args.methods);
    for (std::string m; std::getline(list, m, ',');) {
      if (!m.empty()) request.add_methods(m);
    }
  }
  isochron::ClientOptions options;
  options.timeout = isochron::DoubleSeconds(args.timeout);
  isochron::Client client(args.address, options);
  isochron::CallOptions call;
  try {
    return args.sample.empty() ? PrintPlan(client, request, call)
                               : PrintSamples(client, request, args, call);
  } catch (const isochron::Error& err) {
    std::cerr << "error: " << err.what() << "\n";
    return 1;
  }
}
