#include "core/shapes.h"

#include <cmath>
#include <map>

namespace m23 {
namespace {

Mesh Icosahedron() {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  Mesh mesh;
  mesh.vertices = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                   {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (auto& v : mesh.vertices) v.normalize();
  mesh.faces = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  return mesh;
}

}  // namespace

Mesh MakeSphere(int levels) {
  Mesh mesh = Icosahedron();
  for (int i = 0; i < levels; ++i) {
    mesh = SubdivideMidpoint(mesh);
    for (auto& v : mesh.vertices) v.normalize();
  }
  mesh.normals = mesh.vertices;
  return mesh;
}

Mesh MakeCube(int cells) {
  Mesh mesh;
  std::map<std::tuple<int, int, int>, int> index;  // integer lattice coordinates -> vertex
  auto vertex = [&](int i, int j, int k) {
    const auto key = std::make_tuple(i, j, k);
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    const int id = static_cast<int>(mesh.vertices.size());
    mesh.vertices.emplace_back(2.0 * i / cells - 1, 2.0 * j / cells - 1, 2.0 * k / cells - 1);
    index.emplace(key, id);
    return id;
  };
  // Each face: a fixed axis at 0 or `cells`, two free axes; ordered so the normal points out.
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      const int u_axis = (axis + 1) % 3, v_axis = (axis + 2) % 3;
      for (int a = 0; a < cells; ++a) {
        for (int b = 0; b < cells; ++b) {
          int corner[4];
          const int offsets[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
          for (int c = 0; c < 4; ++c) {
            int p[3];
            p[axis] = side * cells;
            p[u_axis] = a + offsets[c][0];
            p[v_axis] = b + offsets[c][1];
            corner[c] = vertex(p[0], p[1], p[2]);
          }
          // (u, v, axis) is right-handed, so counter-clockwise in (u, v) faces +axis.
          if (side == 1) {
            mesh.faces.emplace_back(corner[0], corner[1], corner[2]);
            mesh.faces.emplace_back(corner[0], corner[2], corner[3]);
          } else {
            mesh.faces.emplace_back(corner[0], corner[2], corner[1]);
            mesh.faces.emplace_back(corner[0], corner[3], corner[2]);
          }
        }
      }
    }
  }
  return mesh;
}

Mesh MakeBumpy(int levels) {
  Mesh mesh = MakeSphere(levels);
  const Eigen::Vector3d axes(1.3, 0.9, 0.6);
  for (auto& v : mesh.vertices) {
    const Eigen::Vector3d p = v;  // on the unit sphere
    // Relief in the sphere's parametrisation: a grid of bumps, grooves across the "wing cases",
    // and a ridge along the back; all smooth, amplitudes about 1% of the size.
    const double bumps = 0.010 * std::sin(23 * p.x() + 1.0) * std::sin(21 * p.y() + 0.5) * std::sin(19 * p.z());
    const double grooves = -0.012 * std::exp(-std::pow(std::sin(14 * std::atan2(p.y(), p.x())) / 0.35, 2));
    const double ridge = 0.015 * std::exp(-std::pow(p.y() / 0.06, 2)) * (p.z() > 0 ? 1.0 : 0.0) * p.z();
    const Eigen::Vector3d ellipsoid = p.cwiseProduct(axes);
    // Outward normal of the ellipsoid at that point.
    const Eigen::Vector3d normal = p.cwiseQuotient(axes).normalized();
    v = ellipsoid + (bumps + grooves + ridge) * normal;
  }
  mesh.normals.clear();
  ComputeVertexNormals(&mesh);
  return mesh;
}

}  // namespace m23
