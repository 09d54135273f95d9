#include "isochron/request.h"

#include <google/protobuf/util/json_util.h>

#include <fstream>
#include <sstream>

namespace isochron {

v1::PlanRequest ParsePlanRequestJson(const std::string& json) {
  v1::PlanRequest request;
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(json, &request, options);
  if (!status.ok()) throw RequestError("not a PlanRequest in JSON: " + status.ToString());
  return request;
}

v1::PlanRequest LoadPlanRequest(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw RequestError("cannot read " + path);
  std::ostringstream text;
  text << in.rdbuf();
  try {
    return ParsePlanRequestJson(text.str());
  } catch (const RequestError& err) {
    throw RequestError(path + ": " + err.what());
  }
}

}  // namespace isochron
