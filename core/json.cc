#include "core/json.h"

#include "core/file_util.h"

namespace m23 {

StatusOr<Json> ReadJsonFile(const std::filesystem::path& path) {
  M23_ASSIGN_OR_RETURN(std::string text, ReadTextFile(path));
  try {
    return Json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    return InvalidInput(path.string() + ": not valid JSON at byte " + std::to_string(e.byte) + ": " + e.what());
  }
}

Status WriteJsonFile(const std::filesystem::path& path, const Json& value) {
  return WriteFileAtomic(path, value.dump(2) + "\n");
}

}  // namespace m23
