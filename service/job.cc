#include "service/job.h"

#include <toml++/toml.h>

#include <cctype>
#include <limits>
#include <sstream>

namespace m23 {
namespace {

constexpr int kMaxParamsDepth = 16;  // tables within tables; deeper bodies are refused
constexpr size_t kMaxSteps = 64;

bool IsStepName(const std::string& name) {
  if (name.empty() || name.size() > 64) return false;
  for (const char c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-') return false;
  }
  return true;
}

// One JSON value as a TOML node; `field` names it in errors ("params.ps.method").
StatusOr<std::unique_ptr<toml::node>> ToTomlNode(const Json& value, const std::string& field) {
  switch (value.type()) {
    case Json::value_t::boolean: return std::unique_ptr<toml::node>(new toml::value<bool>(value.get<bool>()));
    case Json::value_t::number_integer:
      return std::unique_ptr<toml::node>(new toml::value<int64_t>(value.get<int64_t>()));
    case Json::value_t::number_unsigned: {
      const uint64_t v = value.get<uint64_t>();
      if (v > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
        return InvalidInput(field + ": integer " + std::to_string(v) + " is out of TOML's 64-bit range");
      }
      return std::unique_ptr<toml::node>(new toml::value<int64_t>(static_cast<int64_t>(v)));
    }
    case Json::value_t::number_float: return std::unique_ptr<toml::node>(new toml::value<double>(value.get<double>()));
    case Json::value_t::string:
      return std::unique_ptr<toml::node>(new toml::value<std::string>(value.get<std::string>()));
    case Json::value_t::array: {
      auto array = std::make_unique<toml::array>();
      for (size_t i = 0; i < value.size(); ++i) {
        M23_ASSIGN_OR_RETURN(std::unique_ptr<toml::node> node,
                             ToTomlNode(value[i], field + "[" + std::to_string(i) + "]"));
        array->push_back(std::move(*node));
      }
      return std::unique_ptr<toml::node>(std::move(array));
    }
    case Json::value_t::object: {
      auto table = std::make_unique<toml::table>();
      for (const auto& [key, item] : value.items()) {
        M23_ASSIGN_OR_RETURN(std::unique_ptr<toml::node> node, ToTomlNode(item, field + "." + key));
        table->insert_or_assign(key, std::move(*node));
      }
      return std::unique_ptr<toml::node>(std::move(table));
    }
    default: return InvalidInput(field + ": " + value.type_name() + " has no TOML equivalent");
  }
}

}  // namespace

const char* JobStateName(JobState state) {
  switch (state) {
    case JobState::kQueued: return "queued";
    case JobState::kRunning: return "running";
    case JobState::kSucceeded: return "succeeded";
    case JobState::kFailed: return "failed";
    case JobState::kCancelled: return "cancelled";
  }
  return "unknown";
}

StatusOr<JobState> ParseJobState(const std::string& name) {
  for (const JobState state :
       {JobState::kQueued, JobState::kRunning, JobState::kSucceeded, JobState::kFailed, JobState::kCancelled}) {
    if (name == JobStateName(state)) return state;
  }
  return InvalidInput("unknown job state '" + name + "'");
}

bool IsFinished(JobState state) {
  return state == JobState::kSucceeded || state == JobState::kFailed || state == JobState::kCancelled;
}

std::optional<JobProgress> ParseProgressLine(const std::string& line) {
  static constexpr std::string_view kPrefix = "progress: step ";
  if (line.rfind(kPrefix, 0) != 0) return std::nullopt;
  std::istringstream in(line.substr(kPrefix.size()));
  JobProgress progress;
  std::string fraction, rest;
  if (!(in >> progress.step >> fraction) || (in >> rest)) return std::nullopt;
  const size_t slash = fraction.find('/');
  if (slash == std::string::npos) return std::nullopt;
  try {
    size_t used_index = 0, used_count = 0;
    progress.index = std::stoi(fraction.substr(0, slash), &used_index);
    progress.count = std::stoi(fraction.substr(slash + 1), &used_count);
    if (used_index != slash || used_count != fraction.size() - slash - 1) return std::nullopt;
  } catch (const std::exception&) {
    return std::nullopt;
  }
  if (progress.index < 1 || progress.index > progress.count) return std::nullopt;
  return progress;
}

StatusOr<JobRequest> ParseJobRequest(const std::string& body) {
  bool too_deep = false;
  const Json::parser_callback_t check_depth = [&too_deep](int depth, Json::parse_event_t, Json&) {
    if (depth > kMaxParamsDepth + 1) too_deep = true;
    return true;
  };
  Json json;
  try {
    json = Json::parse(body, check_depth);
  } catch (const Json::exception& e) {  // parse_error, and out_of_range for a number like 1e999
    return InvalidInput(std::string("body: not valid JSON (") + e.what() + ")");
  }
  if (too_deep) return InvalidInput("body: nested deeper than " + std::to_string(kMaxParamsDepth) + " levels");
  if (!json.is_object()) return InvalidInput(std::string("body: expected a JSON object, got ") + json.type_name());
  for (const auto& [key, value] : json.items()) {
    if (key != "session" && key != "steps" && key != "params") {
      return InvalidInput("body: unknown field '" + key + "' (expected session, steps, params)");
    }
  }
  JobRequest request;
  M23_RETURN_IF_ERROR(GetJsonField(json, "session", "body", &request.session));
  if (request.session.empty()) return InvalidInput("body: field 'session' is empty");
  if (const auto it = json.find("steps"); it != json.end()) {
    if (!it->is_array()) return InvalidInput(std::string("body: field 'steps' must be an array of step names"));
    if (it->size() > kMaxSteps) return InvalidInput("body: field 'steps' has more than " + std::to_string(kMaxSteps));
    for (size_t i = 0; i < it->size(); ++i) {
      const Json& step = (*it)[i];
      if (!step.is_string() || !IsStepName(step.get<std::string>())) {
        return InvalidInput("body: steps[" + std::to_string(i) +
                            "]: expected a step name (letters, digits, _ and -), got " + DumpJson(step));
      }
      request.steps.push_back(step.get<std::string>());
    }
  }
  if (const auto it = json.find("params"); it != json.end()) {
    if (!it->is_object()) return InvalidInput(std::string("body: field 'params' must be an object"));
    request.params = *it;
    M23_RETURN_IF_ERROR(ParamsToToml(request.params).status().WithContext("body"));
  }
  return request;
}

StatusOr<std::string> ParamsToToml(const Json& params) {
  if (!params.is_object()) return InvalidInput(std::string("params: expected an object, got ") + params.type_name());
  M23_ASSIGN_OR_RETURN(std::unique_ptr<toml::node> node, ToTomlNode(params, "params"));
  std::ostringstream out;
  out << *node->as_table() << "\n";
  return out.str();
}

Json Job::ToJson() const {
  double fraction = 0;
  if (state == JobState::kSucceeded) {
    fraction = 1;
  } else if (progress.count > 0) {
    fraction = static_cast<double>(progress.index - 1) / progress.count;
  }
  Json json = {
      {"id", id},
      {"session", session},
      {"steps", steps},
      {"params", params},
      {"state", JobStateName(state)},
      {"cancel_requested", cancel_requested},
      {"attempts", attempts},
      {"progress",
       {{"step", progress.step}, {"index", progress.index}, {"count", progress.count}, {"fraction", fraction}}},
      {"run_dir", run_dir},
      {"metrics", result.is_object() && result.contains("metrics") ? result["metrics"] : Json()},
      {"result", result},
      {"message", message},
      {"exit_code", exit_code ? Json(*exit_code) : Json()},
      {"created_time", created_time},
      {"started_time", started_time},
      {"finished_time", finished_time},
      {"slurm_job_id", slurm_job_id.empty() ? Json() : Json(slurm_job_id)},
  };
  return json;
}

}  // namespace m23
