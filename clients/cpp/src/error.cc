#include "isochron/error.h"

#include <utility>

#include "google/rpc/error_details.pb.h"
#include "google/rpc/status.pb.h"

namespace isochron {
namespace {

std::string Describe(grpc::StatusCode code, const std::string& message,
                     const std::string& reason, const std::vector<FieldViolation>& violations) {
  std::string text = StatusCodeName(code);
  if (!reason.empty()) text += " (" + reason + ")";
  text += ": " + message;
  for (const auto& v : violations) text += "\n  " + v.field + ": " + v.description;
  return text;
}

}  // namespace

Error::Error(grpc::StatusCode code, std::string message, std::string reason, std::string domain,
             std::map<std::string, std::string> metadata,
             std::vector<FieldViolation> field_violations)
    : std::runtime_error(Describe(code, message, reason, field_violations)),
      code_(code),
      message_(std::move(message)),
      reason_(std::move(reason)),
      domain_(std::move(domain)),
      metadata_(std::move(metadata)),
      field_violations_(std::move(field_violations)) {}

Error Error::FromStatus(const grpc::Status& status) {
  std::string message = status.error_message();
  std::string reason, domain;
  std::map<std::string, std::string> metadata;
  std::vector<FieldViolation> violations;
  google::rpc::Status details;
  // Trailers that do not parse, or that disagree with the code, are ignored: the code and the
  // message of the call stay.
  if (!status.error_details().empty() && details.ParseFromString(status.error_details()) &&
      details.code() == static_cast<int>(status.error_code())) {
    if (!details.message().empty()) message = details.message();
    for (const auto& any : details.details()) {
      google::rpc::ErrorInfo info;
      google::rpc::BadRequest bad;
      if (any.Is<google::rpc::ErrorInfo>() && any.UnpackTo(&info)) {
        reason = info.reason();
        domain = info.domain();
        metadata.insert(info.metadata().begin(), info.metadata().end());
      } else if (any.Is<google::rpc::BadRequest>() && any.UnpackTo(&bad)) {
        for (const auto& v : bad.field_violations()) {
          violations.push_back({v.field(), v.description()});
        }
      }
    }
  }
  return Error(status.error_code(), std::move(message), std::move(reason), std::move(domain),
               std::move(metadata), std::move(violations));
}

std::string Error::code_name() const { return StatusCodeName(code_); }

std::string Error::request_id() const {
  auto it = metadata_.find("request_id");
  return it == metadata_.end() ? "" : it->second;
}

std::string StatusCodeName(grpc::StatusCode code) {
  static const char* const kNames[] = {
      "OK",           "CANCELLED",         "UNKNOWN",         "INVALID_ARGUMENT",
      "DEADLINE_EXCEEDED", "NOT_FOUND",    "ALREADY_EXISTS",  "PERMISSION_DENIED",
      "RESOURCE_EXHAUSTED", "FAILED_PRECONDITION", "ABORTED", "OUT_OF_RANGE",
      "UNIMPLEMENTED", "INTERNAL",         "UNAVAILABLE",     "DATA_LOSS",
      "UNAUTHENTICATED"};
  int i = static_cast<int>(code);
  if (i >= 0 && i < static_cast<int>(sizeof(kNames) / sizeof(kNames[0]))) return kNames[i];
  return "CODE_" + std::to_string(i);
}

}  // namespace isochron
