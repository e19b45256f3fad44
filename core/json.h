// JSON (nlohmann) for manifests, camera files and `--json` outputs.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "core/status.h"

namespace m23 {

using Json = nlohmann::json;

/// Serialises `value` (compact when `indent` < 0). Strings that are not UTF-8 (a file name in
/// another encoding, say) get U+FFFD in place of each bad byte instead of throwing: every JSON
/// this program writes goes through here.
std::string DumpJson(const Json& value, int indent = -1);

/// Parses a JSON file; errors name the file and the byte where parsing stopped.
StatusOr<Json> ReadJsonFile(const std::filesystem::path& path);

/// Writes `value` pretty-printed, atomically (temporary name, then rename).
Status WriteJsonFile(const std::filesystem::path& path, const Json& value);

/// Reads a required field `key` of object `object` into `*out`; the error names `context`
/// (usually the file) and the field, and says what type was expected.
template <typename T>
Status GetJsonField(const Json& object, const std::string& key, const std::string& context, T* out) {
  if (!object.is_object()) return InvalidInput(context + ": expected a JSON object");
  auto it = object.find(key);
  if (it == object.end()) return InvalidInput(context + ": missing field '" + key + "'");
  try {
    *out = it->template get<T>();
  } catch (const nlohmann::json::exception&) {
    return InvalidInput(context + ": field '" + key + "' has the wrong type (" + it->type_name() + ")");
  }
  return Status::Ok();
}

}  // namespace m23
