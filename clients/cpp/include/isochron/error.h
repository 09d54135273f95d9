// Typed errors of the Isochron C++ client.
//
// The service answers a failed call with a google.rpc.Status in the grpc-status-details-bin
// trailer: a canonical gRPC code, one ErrorInfo (a fixed UPPER_SNAKE reason, a domain and
// metadata such as request_id) and, for bad input, a BadRequest listing each field violation
// with its path ("joint_waypoints.points[1].positions[0]") and what is wrong with its value.
// isochron::Error carries all of it.
#pragma once

#include <grpcpp/support/status.h>

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace isochron {

// One bad field of a request: its path and what is wrong with it.
struct FieldViolation {
  std::string field;
  std::string description;
};

// A failed RPC (or a request that cannot be built locally), with its decoded details.
class Error : public std::runtime_error {
 public:
  Error(grpc::StatusCode code, std::string message, std::string reason = "",
        std::string domain = "", std::map<std::string, std::string> metadata = {},
        std::vector<FieldViolation> field_violations = {});

  // Decodes a failed grpc::Status: its code and message, and the ErrorInfo and BadRequest
  // details of the google.rpc.Status it carries (grpc::Status::error_details()).
  static Error FromStatus(const grpc::Status& status);

  grpc::StatusCode code() const { return code_; }
  // The canonical name of the code: "INVALID_ARGUMENT", "UNAVAILABLE", ...
  std::string code_name() const;
  // The status message.
  const std::string& message() const { return message_; }
  // ErrorInfo.reason (UPPER_SNAKE); "" when the server sent none (e.g. a client deadline).
  const std::string& reason() const { return reason_; }
  // ErrorInfo.domain.
  const std::string& domain() const { return domain_; }
  // ErrorInfo.metadata.
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  // BadRequest.field_violations.
  const std::vector<FieldViolation>& field_violations() const { return field_violations_; }
  // The server's request id of the failed call (also in its logs); "" if unknown.
  std::string request_id() const;

 private:
  grpc::StatusCode code_;
  std::string message_;
  std::string reason_;
  std::string domain_;
  std::map<std::string, std::string> metadata_;
  std::vector<FieldViolation> field_violations_;
};

// "OK", "CANCELLED", ..., "UNAUTHENTICATED" for a gRPC code.
std::string StatusCodeName(grpc::StatusCode code);

}  // namespace isochron
