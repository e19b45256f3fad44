// What no PLY library in Debian does for us: the header as data, a structural walk of the body
// that says exactly where a file is truncated or inconsistent, `tristrips` elements (strips
// of triangles with -1 restarts, as in the Stanford scans), and per-face properties such as face
// normals (Open3D 0.16 neither reads nor writes them). Values of ordinary files are read by
// Open3D (core/mesh_io.cc); this is used for tristrips and to diagnose files Open3D rejects.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/status.h"

namespace m23::ply {

enum class Format { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

/// Scalar types of PLY, with both spellings accepted (char/int8, uchar/uint8, ...).
enum class Type { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64 };

struct Property {
  std::string name;
  Type type = Type::kFloat32;  ///< Value type (of the items, for a list).
  bool is_list = false;
  Type count_type = Type::kUInt8;  ///< Type of the item count of a list.
};

struct Element {
  std::string name;
  int64_t count = 0;
  std::vector<Property> properties;
};

struct Header {
  Format format = Format::kAscii;
  std::vector<Element> elements;
  int64_t body_offset = 0;  ///< Byte offset of the first byte after "end_header\n".

  /// The element called `name`, or nullptr.
  const Element* Find(const std::string& name) const;
};

/// Parses the header; errors name the file and the header line.
StatusOr<Header> ReadHeader(const std::filesystem::path& path);

/// Walks every element of the body without keeping values, checking that each entry is
/// complete, list counts are non-negative and nothing is missing; the error names the element
/// and entry where the file goes wrong.
Status CheckBody(const std::filesystem::path& path, const Header& header);

/// Checks the `face` element's index lists before another reader sees them: every list has at
/// least 3 integer indices, each in [0, vertex count). Open3D's reader does not check and reads
/// out of bounds on a list of 2; the error names the face and what is wrong.
Status CheckFaceLists(const std::filesystem::path& path, const Header& header);

/// Triangles of the `tristrips` element's `vertex_indices` list: triangle i of a strip
/// (s[i], s[i+1], s[i+2]) keeps that order for even i and swaps its first two vertices for odd
/// i, so all have the strip's orientation; -1 restarts a strip; triangles that repeat a vertex
/// (used to join strips) are dropped but still count for the parity.
StatusOr<std::vector<Eigen::Vector3i>> ReadTristrips(const std::filesystem::path& path, const Header& header);

/// Converts strips (a flat index list with -1 restarts) to triangles, as ReadTristrips does.
std::vector<Eigen::Vector3i> TrianglesFromStrips(const std::vector<int64_t>& strip_indices);

/// The values of the scalar properties `names` (in that order) of every entry of element
/// `element_name`, e.g. a face element's `nx`, `ny`, `nz`. Errors name the file and say which
/// element or property is missing, or where the body goes wrong.
StatusOr<std::vector<std::vector<double>>> ReadScalarProperties(const std::filesystem::path& path, const Header& header,
                                                                const std::string& element_name,
                                                                const std::vector<std::string>& names);

}  // namespace m23::ply
