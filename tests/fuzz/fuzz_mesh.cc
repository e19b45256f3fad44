// ReadMesh on arbitrary bytes, as a .ply (M23_FUZZ_MESH_EXT ".ply") or an .obj file: no crash, no
// out-of-bounds read (ASan), and a mesh it accepts is valid and within the scale limit.
#include <cstddef>
#include <cstdint>

#include "core/mesh.h"
#include "core/mesh_io.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = m23::fuzz::WriteScratch(std::string("input") + M23_FUZZ_MESH_EXT,
                                            std::string(reinterpret_cast<const char*>(data), size));
  const m23::StatusOr<m23::Mesh> mesh = m23::ReadMesh(path);
  if (mesh.ok()) {
    if (const m23::Status s = m23::ValidateMesh(*mesh, "fuzz"); !s.ok()) m23::fuzz::Fail(s.message());
    if (const m23::Status s = m23::CheckMeshScale(*mesh, "fuzz"); !s.ok()) m23::fuzz::Fail(s.message());
  } else if (mesh.status().message().find(path.string()) == std::string::npos) {
    m23::fuzz::Fail("the error does not name the file: " + mesh.status().message());
  }
  return 0;
}
