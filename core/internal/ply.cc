#include "core/internal/ply.h"

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <sstream>

#include "core/file_util.h"

namespace m23::ply {
namespace {

bool ParseType(const std::string& name, Type* type) {
  static const std::pair<const char*, Type> kNames[] = {
      {"char", Type::kInt8},     {"int8", Type::kInt8},       {"uchar", Type::kUInt8},    {"uint8", Type::kUInt8},
      {"short", Type::kInt16},   {"int16", Type::kInt16},     {"ushort", Type::kUInt16},  {"uint16", Type::kUInt16},
      {"int", Type::kInt32},     {"int32", Type::kInt32},     {"uint", Type::kUInt32},    {"uint32", Type::kUInt32},
      {"float", Type::kFloat32}, {"float32", Type::kFloat32}, {"double", Type::kFloat64}, {"float64", Type::kFloat64}};
  for (const auto& [n, t] : kNames) {
    if (name == n) {
      *type = t;
      return true;
    }
  }
  return false;
}

int TypeSize(Type type) {
  switch (type) {
    case Type::kInt8:
    case Type::kUInt8: return 1;
    case Type::kInt16:
    case Type::kUInt16: return 2;
    case Type::kInt32:
    case Type::kUInt32:
    case Type::kFloat32: return 4;
    case Type::kFloat64: return 8;
  }
  return 0;
}

bool IsInteger(Type type) {
  return type != Type::kFloat32 && type != Type::kFloat64;
}

// The longest list a PLY entry may hold (a face of a million corners is no mesh).
constexpr int64_t kMaxListItems = int64_t{1} << 20;

// Reads values of one element entry after another, in the file's format.
class BodyReader {
 public:
  BodyReader(std::istream& in, Format format) : in_(in), format_(format) {}

  // Reads one scalar of `type` as a double; false at end of file or on a malformed token.
  bool Read(Type type, double* value) {
    if (format_ == Format::kAscii) {
      std::string token;
      if (!(in_ >> token)) return false;
      char* end = nullptr;
      *value = std::strtod(token.c_str(), &end);
      // The whole token: a NUL inside it ("4\0" "0") ends strtod early, and Open3D's reader
      // splits such a token differently, shifting every value after it (found by fuzz/mesh_ply).
      return end == token.c_str() + token.size();
    }
    unsigned char bytes[8];
    const int size = TypeSize(type);
    if (!in_.read(reinterpret_cast<char*>(bytes), size)) return false;
    const bool file_little = format_ == Format::kBinaryLittleEndian;
    if (file_little != (std::endian::native == std::endian::little)) std::reverse(bytes, bytes + size);
    switch (type) {
      case Type::kInt8: *value = static_cast<int8_t>(bytes[0]); break;
      case Type::kUInt8: *value = bytes[0]; break;
      case Type::kInt16: {
        int16_t v;
        std::memcpy(&v, bytes, 2);
        *value = v;
        break;
      }
      case Type::kUInt16: {
        uint16_t v;
        std::memcpy(&v, bytes, 2);
        *value = v;
        break;
      }
      case Type::kInt32: {
        int32_t v;
        std::memcpy(&v, bytes, 4);
        *value = v;
        break;
      }
      case Type::kUInt32: {
        uint32_t v;
        std::memcpy(&v, bytes, 4);
        *value = v;
        break;
      }
      case Type::kFloat32: {
        float v;
        std::memcpy(&v, bytes, 4);
        *value = v;
        break;
      }
      case Type::kFloat64: {
        std::memcpy(value, bytes, 8);
        break;
      }
    }
    return true;
  }

 private:
  std::istream& in_;
  Format format_;
};

// Calls `on_list(values)` for property `list_name` of element `element_name` (when given), and
// `on_scalars(values)` once per entry of that element with the values of its scalar properties
// named in `scalar_names`, in that order (when given); checks the structure of every entry of
// every element.
Status WalkBody(const std::filesystem::path& path, const Header& header, const std::string& element_name,
                const std::string& list_name, const std::function<Status(const std::vector<double>&)>& on_list,
                const std::vector<std::string>& scalar_names = {},
                const std::function<Status(const std::vector<double>&)>& on_scalars = nullptr) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError(path.string() + ": cannot open for reading");
  in.seekg(header.body_offset);
  BodyReader reader(in, header.format);
  std::vector<double> items;
  for (const Element& element : header.elements) {
    const bool wanted_element = element.name == element_name;
    // Where each property's value goes in `scalars` (-1: not asked for).
    std::vector<int> slot(element.properties.size(), -1);
    if (wanted_element && on_scalars) {
      for (size_t p = 0; p < element.properties.size(); ++p)
        for (size_t k = 0; k < scalar_names.size(); ++k)
          if (!element.properties[p].is_list && element.properties[p].name == scalar_names[k])
            slot[p] = static_cast<int>(k);
    }
    std::vector<double> scalars(scalar_names.size(), 0.0);
    for (int64_t entry = 0; entry < element.count; ++entry) {
      for (size_t p = 0; p < element.properties.size(); ++p) {
        const Property& property = element.properties[p];
        auto where = [&] {
          return path.string() + ": element '" + element.name + "' entry " + std::to_string(entry) + " of " +
                 std::to_string(element.count) + ", property '" + property.name + "'";
        };
        double value = 0;
        if (!property.is_list) {
          if (!reader.Read(property.type, &value)) return InvalidInput(where() + ": file truncated or value malformed");
          if (slot[p] >= 0) scalars[slot[p]] = value;
          continue;
        }
        if (!reader.Read(property.count_type, &value)) {
          return InvalidInput(where() + ": file truncated or list count malformed");
        }
        if (value < 0 || value != static_cast<int64_t>(value)) {
          return InvalidInput(where() + ": list count " + std::to_string(value) + " is not a non-negative integer");
        }
        const auto n = static_cast<int64_t>(value);
        // No list can be longer than the file (an ASCII count of 31222222222222 asked for that many
        // values; found by tests/fuzz).
        if (n > kMaxListItems) {
          return InvalidInput(where() + ": list count " + std::to_string(n) + " is larger than " +
                              std::to_string(kMaxListItems));
        }
        const bool wanted = wanted_element && property.name == list_name;
        if (wanted) items.resize(n);
        for (int64_t i = 0; i < n; ++i) {
          if (!reader.Read(property.type, &value)) {
            return InvalidInput(where() + ": file truncated inside a list (item " + std::to_string(i) + " of " +
                                std::to_string(n) + ")");
          }
          if (wanted) items[i] = value;
        }
        if (wanted) M23_RETURN_IF_ERROR(on_list(items));
      }
      if (wanted_element && on_scalars) M23_RETURN_IF_ERROR(on_scalars(scalars));
    }
  }
  return Status::Ok();
}

}  // namespace

const Element* Header::Find(const std::string& name) const {
  for (const auto& element : elements)
    if (element.name == name) return &element;
  return nullptr;
}

StatusOr<Header> ReadHeader(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound(path.string() + ": cannot open for reading");
  Header header;
  std::string line;
  int line_number = 0;
  bool seen_format = false;
  auto error = [&](const std::string& what) {
    return InvalidInput(path.string() + ": PLY header line " + std::to_string(line_number) + ": " + what);
  };
  while (true) {
    if (!std::getline(in, line)) return error("file ends before 'end_header'");
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    // The header is text: a control character (a NUL in "element face\0 2") ends a word for
    // Open3D's rply but not for this parser, which then checked no 'face' element while rply
    // read one and crashed in its ear clipping (found by fuzz/mesh_ply). Tabs separate words.
    if (const size_t at = FindControlCharacter(line, "\t"); at != std::string::npos) {
      return error("byte " + std::to_string(at) + " of the line is a control character (" +
                   std::to_string(static_cast<unsigned char>(line[at])) + "): a header is text");
    }
    if (line_number == 1) {
      if (line != "ply") return InvalidInput(path.string() + ": not a PLY file (it does not start with 'ply')");
      continue;
    }
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword.empty() || keyword == "comment" || keyword == "obj_info") continue;
    // Nothing may follow a line's words: a reader that takes the line differently (Open3D's rply
    // accepts "end_header junk" and starts the body elsewhere) would then read other values than
    // the ones checked here (found by tests/fuzz).
    const auto nothing_more = [&words] {
      std::string extra;
      return !(words >> extra);
    };
    if (keyword == "end_header") {
      if (!nothing_more()) return error("'end_header' must stand alone on its line");
      // The body starts after its line break: without one, the position of the body is unknown
      // (tellg fails at the end of the stream) and Open3D's rply asserts (found by fuzz/mesh_ply).
      if (in.eof()) return error("the file ends at 'end_header' without a line break (no body follows)");
      break;
    }
    if (keyword == "format") {
      std::string format, version;
      words >> format >> version;
      if (format == "ascii")
        header.format = Format::kAscii;
      else if (format == "binary_little_endian")
        header.format = Format::kBinaryLittleEndian;
      else if (format == "binary_big_endian")
        header.format = Format::kBinaryBigEndian;
      else
        return error("unknown format '" + format + "' (expected ascii, binary_little_endian or binary_big_endian)");
      if (version.empty() || !nothing_more()) return error("expected 'format <format> <version>'");
      seen_format = true;
    } else if (keyword == "element") {
      Element element;
      std::string count;
      if (!(words >> element.name >> count) || !nothing_more()) {
        return error("expected 'element <name> <count>'");
      }
      char* end = nullptr;
      element.count = std::strtoll(count.c_str(), &end, 10);
      if (!end || *end != '\0' || element.count < 0)
        return error("element count '" + count + "' is not a non-negative integer");
      header.elements.push_back(element);
    } else if (keyword == "property") {
      if (header.elements.empty()) return error("'property' before any 'element'");
      Property property;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string count_type, item_type;
        words >> count_type >> item_type >> property.name;
        property.is_list = true;
        if (!ParseType(count_type, &property.count_type) || !IsInteger(property.count_type)) {
          return error("list count type '" + count_type + "' is not an integer type");
        }
        if (!ParseType(item_type, &property.type)) return error("unknown list item type '" + item_type + "'");
      } else {
        words >> property.name;
        if (!ParseType(type, &property.type)) return error("unknown property type '" + type + "'");
      }
      if (property.name.empty()) return error("property without a name");
      if (!nothing_more()) return error("unexpected words after property '" + property.name + "'");
      header.elements.back().properties.push_back(property);
    } else {
      return error("unknown keyword '" + keyword + "'");
    }
  }
  if (!seen_format) return InvalidInput(path.string() + ": PLY header has no 'format' line");
  header.body_offset = static_cast<int64_t>(in.tellg());
  if (header.body_offset < 0) return InvalidInput(path.string() + ": cannot find where the PLY body starts");
  // The counts must fit in the body: Open3D allocates what the header claims before reading (a
  // few bytes claiming 800 million vertices took 20 GB; found by tests/fuzz). An entry takes at
  // least its scalars' and list counts' sizes in binary, two characters each in ASCII.
  std::error_code ec;
  const auto file_size = static_cast<int64_t>(std::filesystem::file_size(path, ec));
  if (ec) return IoError(path.string() + ": cannot read its size: " + ec.message());
  const int64_t body = file_size - header.body_offset;
  for (const Element& element : header.elements) {
    // An entry of no properties takes no bytes, so no body bounds its count: walking a claimed
    // 900000000000000 of them took hours (found by fuzz/mesh_ply in CI).
    if (element.count > 0 && element.properties.empty()) {
      return InvalidInput(path.string() + ": element '" + element.name + "' declares " + std::to_string(element.count) +
                          " entries but no properties");
    }
    int64_t least = 0;
    for (const Property& p : element.properties) {
      least += header.format == Format::kAscii ? 2 : TypeSize(p.is_list ? p.count_type : p.type);
    }
    if (element.count > 0 && least > 0 && element.count > body / least) {
      return InvalidInput(path.string() + ": the header declares " + std::to_string(element.count) + " " +
                          element.name + " entries but the body (" + std::to_string(body) +
                          " bytes) can hold at most " + std::to_string(body / least));
    }
  }
  return header;
}

Status CheckBody(const std::filesystem::path& path, const Header& header) {
  return WalkBody(path, header, "", "", nullptr);
}

Status CheckFaceLists(const std::filesystem::path& path, const Header& header) {
  const Element* face = header.Find("face");
  if (!face) return Status::Ok();
  const Element* vertex = header.Find("vertex");
  const int64_t vertices = vertex ? vertex->count : 0;
  const Property* list = nullptr;
  for (const auto& p : face->properties)
    if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) list = &p;
  if (!list) {
    if (face->count == 0) return Status::Ok();
    return InvalidInput(path.string() + ": element 'face' has no 'vertex_indices' list");
  }
  if (!IsInteger(list->type)) {
    return InvalidInput(path.string() + ": face property '" + list->name + "' must be a list of an integer type");
  }
  int64_t entry = 0;
  return WalkBody(path, header, "face", list->name, [&](const std::vector<double>& indices) -> Status {
    const std::string where = path.string() + ": face " + std::to_string(entry) + " ";
    if (indices.size() < 3) {
      return InvalidInput(where + "has " + std::to_string(indices.size()) +
                          " vertex indices (a face needs at least 3)");
    }
    for (double index : indices) {
      if (!(index >= 0 && index < static_cast<double>(vertices)) || index != std::floor(index)) {
        return InvalidInput(where + "refers to vertex " + std::to_string(static_cast<int64_t>(index)) +
                            " but there are " + std::to_string(vertices) + " vertices");
      }
    }
    ++entry;
    return Status::Ok();
  });
}

std::vector<Eigen::Vector3i> TrianglesFromStrips(const std::vector<int64_t>& strip) {
  std::vector<Eigen::Vector3i> triangles;
  size_t start = 0;
  while (start < strip.size()) {
    size_t end = start;
    while (end < strip.size() && strip[end] >= 0) ++end;
    for (size_t i = start; i + 2 < end; ++i) {
      const int a = static_cast<int>(strip[i]), b = static_cast<int>(strip[i + 1]), c = static_cast<int>(strip[i + 2]);
      if (a == b || b == c || a == c) continue;  // joins strips; parity still advances
      if ((i - start) % 2 == 0)
        triangles.emplace_back(a, b, c);
      else
        triangles.emplace_back(b, a, c);
    }
    start = end + 1;
  }
  return triangles;
}

StatusOr<std::vector<Eigen::Vector3i>> ReadTristrips(const std::filesystem::path& path, const Header& header) {
  const Element* strips = header.Find("tristrips");
  if (!strips) return InvalidInput(path.string() + ": no 'tristrips' element");
  const Property* list = nullptr;
  for (const auto& p : strips->properties)
    if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) list = &p;
  if (!list) return InvalidInput(path.string() + ": element 'tristrips' has no 'vertex_indices' list");
  if (!IsInteger(list->type)) return InvalidInput(path.string() + ": tristrips indices must be of an integer type");
  std::vector<Eigen::Vector3i> triangles;
  int64_t strip_entry = 0;
  M23_RETURN_IF_ERROR(WalkBody(path, header, "tristrips", list->name, [&](const std::vector<double>& values) -> Status {
    std::vector<int64_t> indices(values.size());
    for (size_t i = 0; i < values.size(); ++i) {
      indices[i] = static_cast<int64_t>(values[i]);
      if (indices[i] < -1) {
        return InvalidInput(path.string() + ": tristrips entry " + std::to_string(strip_entry) + " holds index " +
                            std::to_string(indices[i]) + " (only -1 may be negative: it restarts a strip)");
      }
    }
    const auto more = TrianglesFromStrips(indices);
    triangles.insert(triangles.end(), more.begin(), more.end());
    ++strip_entry;
    return Status::Ok();
  }));
  return triangles;
}

StatusOr<std::vector<std::vector<double>>> ReadScalarProperties(const std::filesystem::path& path, const Header& header,
                                                                const std::string& element_name,
                                                                const std::vector<std::string>& names) {
  const Element* element = header.Find(element_name);
  if (!element) return InvalidInput(path.string() + ": no '" + element_name + "' element");
  for (const std::string& name : names) {
    bool found = false;
    for (const Property& p : element->properties) found |= !p.is_list && p.name == name;
    if (!found)
      return InvalidInput(path.string() + ": element '" + element_name + "' has no scalar property '" + name + "'");
  }
  std::vector<std::vector<double>> values;
  values.reserve(static_cast<size_t>(element->count));
  M23_RETURN_IF_ERROR(WalkBody(path, header, element_name, "", nullptr, names, [&](const std::vector<double>& v) {
    values.push_back(v);
    return Status::Ok();
  }));
  return values;
}

}  // namespace m23::ply
