// Request files: a PlanRequest in protobuf's JSON mapping (examples/point_to_point.json),
// the format every protobuf runtime reads (Python: json_format.Parse; the Python CLI reads
// it too, JSON being YAML). Field names in either lowerCamelCase or the proto's snake_case,
// enums by name ("MOTION_TYPE_COORDINATED"), Durations as "1.5s".
#pragma once

#include <stdexcept>
#include <string>

#include "isochron/v1/isochron.pb.h"

namespace isochron {

// A request file that cannot be read or parsed (raised locally, before anything is sent).
class RequestError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Parses JSON text into a PlanRequest; unknown fields are an error.
v1::PlanRequest ParsePlanRequestJson(const std::string& json);

// Reads a JSON request file.
v1::PlanRequest LoadPlanRequest(const std::string& path);

}  // namespace isochron
