#include "core/logging.h"

#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/sinks/dist_sink.h>
#include <spdlog/sinks/stdout_color_sinks.h>

#include <mutex>
#include <vector>

namespace m23 {
namespace {

struct Registry {
  std::mutex mutex;
  std::shared_ptr<spdlog::sinks::dist_sink_mt> sink;
  spdlog::level::level_enum level = spdlog::level::info;
  std::vector<std::shared_ptr<spdlog::logger>> loggers;
};

Registry& GetRegistry() {
  static Registry* registry = [] {
    auto* r = new Registry;
    r->sink = std::make_shared<spdlog::sinks::dist_sink_mt>();
    r->sink->add_sink(std::make_shared<spdlog::sinks::stderr_color_sink_mt>());
    return r;
  }();
  return *registry;
}

}  // namespace

std::shared_ptr<spdlog::logger> GetLogger(const std::string& module) {
  Registry& registry = GetRegistry();
  std::lock_guard lock(registry.mutex);
  for (const auto& logger : registry.loggers) {
    if (logger->name() == module) return logger;
  }
  auto logger = std::make_shared<spdlog::logger>(module, registry.sink);
  logger->set_level(registry.level);
  logger->set_pattern("%Y-%m-%d %H:%M:%S.%e %^%-5l%$ [%n] %v");
  registry.loggers.push_back(logger);
  return logger;
}

Status SetLogLevel(const std::string& level) {
  const auto parsed = spdlog::level::from_str(level);
  // from_str answers "off" for any unknown name, so check the name itself.
  if (parsed == spdlog::level::off && level != "off") {
    return InvalidInput("--log-level: unknown level '" + level + "' (expected trace, debug, info, warn, error or off)");
  }
  Registry& registry = GetRegistry();
  std::lock_guard lock(registry.mutex);
  registry.level = parsed;
  for (const auto& logger : registry.loggers) logger->set_level(parsed);
  return Status::Ok();
}

Status AddLogFile(const std::string& path) {
  try {
    auto file_sink = std::make_shared<spdlog::sinks::basic_file_sink_mt>(path, /*truncate=*/false);
    GetRegistry().sink->add_sink(file_sink);
  } catch (const spdlog::spdlog_ex& e) {
    return IoError("cannot open log file " + path + ": " + e.what());
  }
  return Status::Ok();
}

}  // namespace m23
