// Tristrips: the part of PLY reading that is ours, tested hardest.
#include "core/internal/ply.h"

#include <gtest/gtest.h>

#include <bit>
#include <cstring>
#include <fstream>

#include "core/mesh.h"
#include "core/mesh_io.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;
using Tri = Eigen::Vector3i;

TEST(Tristrips, AlternatingOrderKeepsOrientation) {
  const auto t = ply::TrianglesFromStrips({0, 1, 2, 3, 4});
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t[0], Tri(0, 1, 2));
  EXPECT_EQ(t[1], Tri(2, 1, 3));
  EXPECT_EQ(t[2], Tri(2, 3, 4));
}

TEST(Tristrips, MinusOneRestartsAndResetsParity) {
  const auto t = ply::TrianglesFromStrips({0, 1, 2, 3, -1, 4, 5, 6, -1, 7, 8, -1});
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t[0], Tri(0, 1, 2));
  EXPECT_EQ(t[1], Tri(2, 1, 3));
  EXPECT_EQ(t[2], Tri(4, 5, 6));  // a new strip starts even again; "7 8" alone makes nothing
}

TEST(Tristrips, DegenerateJoinsAreDroppedButCountForParity) {
  // 0 1 2 | 2 2 3 3 joins to the strip 3 4 5: the triangle (3,4,5) sits at odd position 5.
  const auto t = ply::TrianglesFromStrips({0, 1, 2, 2, 3, 3, 4, 5});
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0], Tri(0, 1, 2));
  EXPECT_EQ(t[1], Tri(4, 3, 5));
  EXPECT_TRUE(ply::TrianglesFromStrips({}).empty());
  EXPECT_TRUE(ply::TrianglesFromStrips({-1, -1, 3}).empty());
}

TEST(Tristrips, ZigzagOverAGridFacesOneWay) {
  // Two rows of a planar grid, zigzagging: every triangle must face +z.
  Mesh mesh;
  std::vector<int64_t> strip;
  for (int i = 0; i < 10; ++i) {
    mesh.vertices.emplace_back(i, 1, 0);
    mesh.vertices.emplace_back(i, 0, 0);
    strip.push_back(2 * i);
    strip.push_back(2 * i + 1);
  }
  mesh.faces = ply::TrianglesFromStrips(strip);
  ASSERT_EQ(mesh.faces.size(), 18u);
  for (const auto& n : FaceNormals(mesh)) EXPECT_NEAR(n.z(), 1.0, 1e-12) << "strip winding must be consistent";
}

// Writes a PLY with vertices (x y z, nx ny nz, red green blue) and a tristrips element.
enum class Encoding { kAscii, kLittle, kBig };

template <typename T>
void Put(std::ofstream& out, T value, bool big) {
  unsigned char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if (big == (std::endian::native == std::endian::little)) std::reverse(bytes, bytes + sizeof(T));
  out.write(reinterpret_cast<const char*>(bytes), sizeof(T));
}

struct StripFile {
  std::vector<Eigen::Vector3f> positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {2, 0, 0}, {2, 1, 0}};
  std::vector<int32_t> strip = {0, 1, 2, 3, -1, 1, 4, 3, 5};
  int64_t declared_strip_items = -1;  // when >= 0, claim this many items (to truncate)
  bool truncate_body = false;
};

fs::path WriteStripPly(const fs::path& path, Encoding encoding, const StripFile& f) {
  std::ofstream out(path, std::ios::binary);
  const char* format = encoding == Encoding::kAscii    ? "ascii"
                       : encoding == Encoding::kLittle ? "binary_little_endian"
                                                       : "binary_big_endian";
  out << "ply\nformat " << format << " 1.0\ncomment written by the test\n"
      << "element vertex " << f.positions.size() << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property float nx\nproperty float ny\nproperty float nz\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      << "element tristrips 1\nproperty list int int vertex_indices\nend_header\n";
  const int64_t items = f.declared_strip_items >= 0 ? f.declared_strip_items : static_cast<int64_t>(f.strip.size());
  const bool big = encoding == Encoding::kBig;
  for (size_t i = 0; i < f.positions.size(); ++i) {
    const auto& p = f.positions[i];
    if (encoding == Encoding::kAscii) {
      out << p.x() << " " << p.y() << " " << p.z() << " 0 0 1 " << 10 * i << " 20 30\n";
    } else {
      for (float v : {p.x(), p.y(), p.z(), 0.f, 0.f, 1.f}) Put(out, v, big);
      for (uint8_t c : {static_cast<uint8_t>(10 * i), uint8_t{20}, uint8_t{30}}) Put(out, c, big);
    }
  }
  if (f.truncate_body) return path;
  if (encoding == Encoding::kAscii) {
    out << items;
    for (int32_t s : f.strip) out << " " << s;
    out << "\n";
  } else {
    Put(out, static_cast<int32_t>(items), big);
    for (int32_t s : f.strip) Put(out, s, big);
  }
  return path;
}

TEST(PlyTristrips, AllThreeEncodingsGiveTheSameMesh) {
  const fs::path dir = testing::MakeTempDir("ply");
  std::vector<Mesh> meshes;
  for (Encoding e : {Encoding::kAscii, Encoding::kLittle, Encoding::kBig}) {
    const fs::path path = WriteStripPly(dir / ("strip" + std::to_string(static_cast<int>(e)) + ".ply"), e, StripFile{});
    auto mesh = ReadMesh(path);
    ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
    meshes.push_back(*mesh);
  }
  const Mesh& m = meshes[0];
  ASSERT_EQ(m.vertices.size(), 6u);
  ASSERT_EQ(m.faces.size(), 4u);
  EXPECT_EQ(m.faces[0], Tri(0, 1, 2));
  EXPECT_EQ(m.faces[1], Tri(2, 1, 3));
  EXPECT_EQ(m.faces[2], Tri(1, 4, 3));
  EXPECT_EQ(m.faces[3], Tri(3, 4, 5));
  ASSERT_EQ(m.normals.size(), 6u);
  EXPECT_NEAR(m.normals[4].z(), 1.0, 1e-6);
  ASSERT_EQ(m.colors.size(), 6u);
  EXPECT_NEAR(m.colors[3].x(), 30 / 255.0, 1e-6);
  for (size_t k = 1; k < meshes.size(); ++k) {
    EXPECT_EQ(meshes[k].faces, m.faces) << "encoding " << k;
    for (size_t i = 0; i < m.vertices.size(); ++i) EXPECT_LT((meshes[k].vertices[i] - m.vertices[i]).norm(), 1e-6);
    EXPECT_NEAR(meshes[k].colors[5].x(), 50 / 255.0, 1e-6);
  }
}

TEST(PlyTristrips, TruncatedStripDataNamesTheElement) {
  const fs::path dir = testing::MakeTempDir("ply");
  for (Encoding e : {Encoding::kAscii, Encoding::kLittle, Encoding::kBig}) {
    StripFile f;
    f.declared_strip_items = 12;  // more than the 9 written
    const auto mesh = ReadMesh(WriteStripPly(dir / "short.ply", e, f));
    ASSERT_FALSE(mesh.ok());
    EXPECT_EQ(mesh.status().code(), StatusCode::kInvalidInput);
    EXPECT_NE(mesh.status().message().find("element 'tristrips' entry 0 of 1"), std::string::npos)
        << mesh.status().message();
    EXPECT_NE(mesh.status().message().find("truncated inside a list (item 9 of 12)"), std::string::npos)
        << mesh.status().message();
  }
}

TEST(PlyTristrips, IndexOutOfRangeAndBadNegativeAreRejected) {
  const fs::path dir = testing::MakeTempDir("ply");
  StripFile f;
  f.strip = {0, 1, 2, 9};
  auto mesh = ReadMesh(WriteStripPly(dir / "range.ply", Encoding::kLittle, f));
  EXPECT_NE(mesh.status().message().find("refers to vertex 9 but there are 6 vertices"), std::string::npos)
      << mesh.status().message();
  f.strip = {0, 1, -2, 3};
  mesh = ReadMesh(WriteStripPly(dir / "neg.ply", Encoding::kBig, f));
  EXPECT_NE(mesh.status().message().find("holds index -2 (only -1 may be negative"), std::string::npos)
      << mesh.status().message();
}

TEST(PlyTristrips, MissingStripsElementIsTruncation) {
  const fs::path dir = testing::MakeTempDir("ply");
  StripFile f;
  f.truncate_body = true;
  const auto mesh = ReadMesh(WriteStripPly(dir / "nostrip.ply", Encoding::kLittle, f));
  EXPECT_NE(mesh.status().message().find("element 'tristrips' entry 0 of 1, property 'vertex_indices': file truncated"),
            std::string::npos)
      << mesh.status().message();
}

TEST(PlyHeader, ParsesElementsAndRejectsNonsense) {
  const fs::path dir = testing::MakeTempDir("ply");
  const fs::path path = WriteStripPly(dir / "h.ply", Encoding::kBig, StripFile{});
  const auto header = ply::ReadHeader(path);
  ASSERT_TRUE(header.ok());
  EXPECT_EQ(header->format, ply::Format::kBinaryBigEndian);
  ASSERT_EQ(header->elements.size(), 2u);
  EXPECT_EQ(header->elements[0].properties.size(), 9u);
  EXPECT_TRUE(header->elements[1].properties[0].is_list);

  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir / name) << text;
    return dir / name;
  };
  EXPECT_NE(ply::ReadHeader(write("a.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n"))
                .status()
                .message()
                .find("line 2: unknown format 'binary_middle_endian'"),
            std::string::npos);
  EXPECT_NE(ply::ReadHeader(write("b.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty quad x\nend_header\n"))
                .status()
                .message()
                .find("line 4: unknown property type 'quad'"),
            std::string::npos);
  EXPECT_NE(ply::ReadHeader(write("c.ply", "ply\nformat ascii 1.0\nelement vertex 3\n"))
                .status()
                .message()
                .find("file ends before 'end_header'"),
            std::string::npos);
  EXPECT_NE(ply::ReadHeader(write("d.ply", "PLY?\n")).status().message().find("not a PLY file"), std::string::npos);
  EXPECT_NE(ply::ReadHeader(write("e.ply", "ply\nformat ascii 1.0\nelement vertex -3\nend_header\n"))
                .status()
                .message()
                .find("element count '-3'"),
            std::string::npos);
}

}  // namespace
}  // namespace m23
