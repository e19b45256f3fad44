#include "core/mesh_io.h"

#include <gtest/gtest.h>

#include <fstream>

#include "core/shapes.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

fs::path WriteText(const fs::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

const char* kQuadHeader =
    "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
    "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n";

TEST(MeshIo, BinaryPlyRoundTripKeepsGeometryAndNormals) {
  const fs::path dir = testing::MakeTempDir("meshio");
  Mesh mesh = MakeSphere(3);
  mesh.colors.assign(mesh.vertices.size(), Eigen::Vector3f(0.2f, 0.4f, 0.6f));
  ASSERT_TRUE(WriteMeshPly(dir / "s.ply", mesh).ok());
  auto back = ReadMesh(dir / "s.ply");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->vertices.size(), mesh.vertices.size());
  EXPECT_EQ(back->faces, mesh.faces);
  ASSERT_TRUE(back->has_normals());
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    EXPECT_LT((back->vertices[i] - mesh.vertices[i]).norm(), 1e-6);
    EXPECT_LT((back->normals[i] - mesh.normals[i]).norm(), 1e-6);
  }
  EXPECT_NEAR(back->colors[0].y(), 0.4f, 1.0 / 255);
}

// Face normals (data such as the blend's targets) go out as face properties and come back; a
// file without them reads none, and a face property of the wrong count is refused.
TEST(MeshIo, FaceNormalsRoundTrip) {
  const fs::path dir = testing::MakeTempDir("meshio_faces");
  Mesh mesh = MakeSphere(2);
  mesh.face_normals = FaceNormals(mesh);
  for (auto& n : mesh.face_normals) n = (n + Eigen::Vector3d(0.1, 0, 0)).normalized();  // not the geometry's
  ASSERT_TRUE(WriteMeshPly(dir / "f.ply", mesh).ok());
  auto back = ReadMesh(dir / "f.ply");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->face_normals.size(), mesh.faces.size());
  double worst = 0;
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    EXPECT_EQ(back->faces[f], mesh.faces[f]);
    worst = std::max(worst, (back->face_normals[f] - mesh.face_normals[f]).norm());
  }
  EXPECT_LT(worst, 1e-6);  // stored as float
  Mesh plain = MakeSphere(2);
  ASSERT_TRUE(WriteMeshPly(dir / "p.ply", plain).ok());
  auto read = ReadMesh(dir / "p.ply");
  ASSERT_TRUE(read.ok());
  EXPECT_FALSE(read->has_face_normals());
  Mesh wrong = MakeSphere(2);
  wrong.face_normals.resize(3, Eigen::Vector3d::UnitZ());
  EXPECT_EQ(WriteMeshPly(dir / "w.ply", wrong).message(),
            (dir / "w.ply").string() + ": 3 face normals for " + std::to_string(wrong.faces.size()) + " faces");
}

TEST(MeshIo, AsciiPlyWithQuadsIsTriangulated) {
  const fs::path dir = testing::MakeTempDir("meshio");
  const auto mesh = ReadMesh(WriteText(dir / "q.ply",
                                       "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
                                       "property double z\nelement face 1\nproperty list uchar uint vertex_indices\n"
                                       "end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  EXPECT_EQ(mesh->faces.size(), 2u);
  EXPECT_NEAR(SurfaceArea(*mesh), 1.0, 1e-12);
}

TEST(MeshIo, ObjIsRead) {
  const fs::path dir = testing::MakeTempDir("meshio");
  const auto mesh = ReadMesh(WriteText(dir / "t.obj",
                                       "# tetrahedron\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                       "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  EXPECT_EQ(mesh->vertices.size(), 4u);
  EXPECT_EQ(mesh->faces.size(), 4u);
  EXPECT_EQ(CountBoundaryEdges(*mesh), 0);
}

struct BadInput {
  std::string name;
  std::string text;
  StatusCode code;
  std::string expected;  // substring of the message
};

TEST(MeshIo, BadInputsNameTheFileAndTheProblem) {
  const fs::path dir = testing::MakeTempDir("meshio");
  const std::string header = kQuadHeader;
  const std::vector<BadInput> cases = {
      {"empty.ply", "", StatusCode::kInvalidInput, "the file is empty"},
      {"mesh.stl", "solid x\n", StatusCode::kInvalidInput, "unknown mesh format '.stl'"},
      {"index.ply", header + "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 9\n", StatusCode::kInvalidInput,
       "face 1 refers to vertex 9 but there are 4 vertices"},
      {"nan.ply", header + "0 0 0\n1 nan 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 2\n", StatusCode::kInvalidInput,
       "vertex 1 has a NaN or infinite coordinate"},
      {"two_index_face.ply", header + "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n2 1 3\n", StatusCode::kInvalidInput,
       "face 1 has 2 vertex indices (a face needs at least 3)"},
      {"negative_index.ply", header + "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 -7 2\n", StatusCode::kInvalidInput,
       "face 1 refers to vertex -7 but there are 4 vertices"},
      {"stray_vertex.ply", header + "0 0 0\n1 0 0\n0 1 0\n1 1 1e15\n3 0 1 2\n3 1 3 2\n", StatusCode::kInvalidInput,
       "vertex 3 at (1, 1, 1e+15) lies"},
      {"degenerate.ply", header + "0 0 0\n0 0 0\n0 0 0\n1 1 1\n3 0 1 2\n3 1 3 2\n", StatusCode::kInvalidInput,
       "most vertices coincide"},
      // Found by tests/fuzz: Open3D's reader starts the body elsewhere after "end_header junk".
      {"end_header_junk.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
       "element face 1\nproperty list uchar int vertex_indices\nend_header grr\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
       StatusCode::kInvalidInput, "PLY header line 9: 'end_header' must stand alone on its line"},
      // Found by tests/fuzz: a NUL inside an ASCII token ("4\0" "0") made Open3D's reader shift every
      // value after it, and its ear clipping crash on the resulting face.
      {"nul_token.ply",
       header + std::string("0 0 4\0"
                            "0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 2\n",
                            42),
       StatusCode::kInvalidInput, "element 'vertex' entry 0 of 4, property 'z': file truncated or value malformed"},
      // Found by tests/fuzz: a NUL in a header line ("element face\0 2") hid the face element
      // from the checks while Open3D's reader took it, and crashed in its ear clipping.
      {"nul_header.ply",
       std::string("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                   "property float z\nelement face\0 2\nproperty list uchar int vertex_indices\nend_header\n"
                   "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n4 1 3 2 0\n",
                   197),
       StatusCode::kInvalidInput, "PLY header line 7: byte 12 of the line is a control character (0)"},
      {"short_faces.ply", header + "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n", StatusCode::kInvalidInput,
       "element 'face' entry 1 of 2, property 'vertex_indices': file truncated"},
      {"short_vertices.ply", header + "0 0 0\n1 0 0\n", StatusCode::kInvalidInput,
       "declares 4 vertex entries but the body (12 bytes) can hold at most 2"},
      // Found by tests/fuzz: entries of no properties take no bytes, and walking them never ended.
      {"no_properties.ply", "ply\nformat ascii 1.0\nelement vertex 900000000000000\nend_header\n",
       StatusCode::kInvalidInput, "element 'vertex' declares 900000000000000 entries but no properties"},
      // Found by tests/fuzz: a header whose 'end_header' ends the file, with no line break, made
      // Open3D's rply assert.
      {"no_break.ply",
       "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty double x\nproperty double y\n"
       "property double z\nelement face 0\nproperty list uchar int vertex_indices\nend_header",
       StatusCode::kInvalidInput, "PLY header line 9: the file ends at 'end_header' without a line break"},
      {"noface.ply",
       "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
       "end_header\n0 0 0\n",
       StatusCode::kInvalidInput, "the mesh has no faces"},
      {"text.obj", "this is not an obj\n", StatusCode::kInvalidInput, "text.obj"},
      // Found by tests/fuzz: Assimp reads out of bounds on an index past the normals.
      {"normal_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//11314\n", StatusCode::kInvalidInput,
       "line 5: '3//11314' refers to normal '11314' but 1 are defined before it"},
      {"relative.obj", "v 0 0 0\nv 1 0 0\nf -1 -2 -3\n", StatusCode::kInvalidInput,
       "'-3' refers to vertex '-3' but 2 are defined before it"},
      {"two.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", StatusCode::kInvalidInput, "a face of 2 vertices"},
      {"nul.obj", std::string("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n1vn\0f 1//1 2//1 3//9\n", 54),
       StatusCode::kInvalidInput, "byte 36 is a control character (0)"},
      {"f1.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf1 3//1\n", StatusCode::kInvalidInput, "line 4: unknown statement 'f1'"},
      {"slashes.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1/1 2//1 3//1\n", StatusCode::kInvalidInput,
       "'1//1/1' is not v, v/vt, v//vn or v/vt/vn"},
      {"cr.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\rf 1 2 7\n", StatusCode::kInvalidInput, "refers to vertex '7'"},
      {"long_list.ply", header + "0 0 0\n1 0 0\n0 1 0\n1 1 0\n31222222222222 0 1 2\n3 1 3 2\n",
       StatusCode::kInvalidInput, "list count 31222222222222 is larger than 1048576"},
  };
  for (const auto& c : cases) {
    const fs::path path = WriteText(dir / c.name, c.text);
    const auto mesh = ReadMesh(path);
    ASSERT_FALSE(mesh.ok()) << c.name;
    EXPECT_EQ(mesh.status().code(), c.code) << c.name << ": " << mesh.status().ToString();
    EXPECT_NE(mesh.status().message().find(path.string()), std::string::npos) << mesh.status().message();
    EXPECT_NE(mesh.status().message().find(c.expected), std::string::npos) << c.name << ": " << mesh.status().message();
  }
  const auto missing = ReadMesh(dir / "absent.ply");
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
}

TEST(MeshIo, WriteRefusesInvalidMeshAndLeavesNothing) {
  const fs::path dir = testing::MakeTempDir("meshio");
  Mesh mesh = MakeCube(1);
  mesh.faces[0][0] = 100;
  EXPECT_EQ(WriteMeshPly(dir / "bad.ply", mesh).code(), StatusCode::kInvalidInput);
  EXPECT_TRUE(fs::is_empty(dir));
}

TEST(MeshIo, SharedRealMeshes) {
  M23_REQUIRE_SHARED_DATA(bunny_path, "meshes/stanford-bunny.obj");
  const auto bunny = ReadMesh(bunny_path);
  ASSERT_TRUE(bunny.ok()) << bunny.status().ToString();
  // 35,947 vertices in the file, 1,113 of them used by no face: Open3D's OBJ reader keeps the
  // used ones only.
  EXPECT_EQ(bunny->vertices.size(), 35947u - 1113u);
  EXPECT_EQ(bunny->faces.size(), 69451u);
  EXPECT_EQ(CountBoundaryEdges(*bunny), 223);
  M23_REQUIRE_SHARED_DATA(armadillo_path, "meshes/armadillo.obj");
  const auto armadillo = ReadMesh(armadillo_path);
  ASSERT_TRUE(armadillo.ok()) << armadillo.status().ToString();
  EXPECT_EQ(armadillo->vertices.size(), 49990u);
  EXPECT_EQ(armadillo->faces.size(), 99976u);
  EXPECT_EQ(CountBoundaryEdges(*armadillo), 0);
}

}  // namespace
}  // namespace m23
