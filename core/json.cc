#include "core/json.h"

#include "core/file_util.h"

namespace m23 {

StatusOr<Json> ReadJsonFile(const std::filesystem::path& path) {
  M23_ASSIGN_OR_RETURN(std::string text, ReadTextFile(path));
  try {
    return Json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    return InvalidInput(path.string() + ": not valid JSON at byte " + std::to_string(e.byte) + ": " + e.what());
  } catch (const nlohmann::json::exception& e) {  // e.g. out_of_range: a number beyond a double (1e999)
    return InvalidInput(path.string() + ": not valid JSON: " + e.what());
  }
}

std::string DumpJson(const Json& value, int indent) {
  return value.dump(indent, ' ', false, Json::error_handler_t::replace);
}

Status WriteJsonFile(const std::filesystem::path& path, const Json& value) {
  return WriteFileAtomic(path, DumpJson(value, 2) + "\n");
}

}  // namespace m23
