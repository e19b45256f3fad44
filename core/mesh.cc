#include "core/mesh.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <list>
#include <map>
#include <opencv2/core/utility.hpp>
#include <random>

#include "core/check.h"

namespace m23 {

Status ValidateMesh(const Mesh& mesh, const std::string& context) {
  if (mesh.vertices.empty()) return InvalidInput(context + ": the mesh has no vertices");
  if (mesh.faces.empty()) return InvalidInput(context + ": the mesh has no faces");
  if (!mesh.normals.empty() && mesh.normals.size() != mesh.vertices.size()) {
    return InvalidInput(context + ": " + std::to_string(mesh.normals.size()) + " normals for " +
                        std::to_string(mesh.vertices.size()) + " vertices");
  }
  if (!mesh.colors.empty() && mesh.colors.size() != mesh.vertices.size()) {
    return InvalidInput(context + ": " + std::to_string(mesh.colors.size()) + " colours for " +
                        std::to_string(mesh.vertices.size()) + " vertices");
  }
  if (!mesh.face_normals.empty() && mesh.face_normals.size() != mesh.faces.size()) {
    return InvalidInput(context + ": " + std::to_string(mesh.face_normals.size()) + " face normals for " +
                        std::to_string(mesh.faces.size()) + " faces");
  }
  for (size_t f = 0; f < mesh.face_normals.size(); ++f) {
    if (!mesh.face_normals[f].allFinite()) {
      return InvalidInput(context + ": the normal of face " + std::to_string(f) + " is NaN or infinite");
    }
  }
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    if (!mesh.vertices[i].allFinite()) {
      return InvalidInput(context + ": vertex " + std::to_string(i) + " has a NaN or infinite coordinate");
    }
  }
  for (size_t i = 0; i < mesh.normals.size(); ++i) {
    if (!mesh.normals[i].allFinite()) {
      return InvalidInput(context + ": the normal of vertex " + std::to_string(i) + " is NaN or infinite");
    }
  }
  const int n = static_cast<int>(mesh.vertices.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int index = mesh.faces[f][k];
      if (index < 0 || index >= n) {
        return InvalidInput(context + ": face " + std::to_string(f) + " refers to vertex " + std::to_string(index) +
                            " but there are " + std::to_string(n) + " vertices");
      }
    }
  }
  return Status::Ok();
}

Status CheckMeshScale(const Mesh& mesh, const std::string& context) {
  if (mesh.vertices.empty()) return Status::Ok();  // ValidateMesh reports an empty mesh
  // The mesh's middle (the median of each coordinate) and its size (the median distance of the
  // vertices from there): robust to the stray vertices this is looking for.
  const size_t n = mesh.vertices.size(), mid = n / 2;
  std::vector<double> values(n);
  Eigen::Vector3d middle;
  for (int k = 0; k < 3; ++k) {
    for (size_t i = 0; i < n; ++i) values[i] = mesh.vertices[i][k];
    std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid), values.end());
    middle[k] = values[mid];
  }
  for (size_t i = 0; i < n; ++i) values[i] = (mesh.vertices[i] - middle).norm();
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid), values.end());
  const double size = values[mid];
  if (!(size > 0) || !std::isfinite(size)) {
    return InvalidInput(context + ": most vertices coincide (a degenerate mesh)");
  }
  for (size_t i = 0; i < n; ++i) {
    const double distance = (mesh.vertices[i] - middle).norm();
    if (!(distance <= kMaxMeshScale * size)) {
      char text[320];
      std::snprintf(text, sizeof(text),
                    "vertex %zu at (%.6g, %.6g, %.6g) lies %.3g mesh sizes (%.3g, the median distance of the "
                    "vertices from their middle) from the others; at most %.0e are allowed (a stray vertex?)",
                    i, mesh.vertices[i].x(), mesh.vertices[i].y(), mesh.vertices[i].z(), distance / size, size,
                    kMaxMeshScale);
      return InvalidInput(context + ": " + text);
    }
  }
  return Status::Ok();
}

namespace {

// Runs body(i) for i in [0, n), side by side when n is large enough to pay for the threads. Each
// i must write only its own outputs: the result is the same either way.
template <typename Body>
void ForEachIndex(size_t n, const Body& body) {
  constexpr size_t kSerialBelow = 1 << 16;
  if (n < kSerialBelow) {
    for (size_t i = 0; i < n; ++i) body(i);
    return;
  }
  cv::parallel_for_(cv::Range(0, static_cast<int>(n)), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) body(static_cast<size_t>(i));
  });
}

}  // namespace

std::vector<Eigen::Vector3d> FaceNormals(const Mesh& mesh) {
  std::vector<Eigen::Vector3d> normals(mesh.faces.size());
  ForEachIndex(mesh.faces.size(), [&](size_t f) {
    const auto& face = mesh.faces[f];
    const Eigen::Vector3d n =
        (mesh.vertices[face[1]] - mesh.vertices[face[0]]).cross(mesh.vertices[face[2]] - mesh.vertices[face[0]]);
    const double len = n.norm();
    normals[f] = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::Zero();
  });
  return normals;
}

std::vector<double> FaceAreas(const Mesh& mesh) {
  std::vector<double> areas(mesh.faces.size());
  ForEachIndex(mesh.faces.size(), [&](size_t f) {
    const auto& face = mesh.faces[f];
    areas[f] =
        0.5 *
        (mesh.vertices[face[1]] - mesh.vertices[face[0]]).cross(mesh.vertices[face[2]] - mesh.vertices[face[0]]).norm();
  });
  return areas;
}

double SurfaceArea(const Mesh& mesh) {
  double total = 0;
  for (double a : FaceAreas(mesh)) total += a;
  return total;
}

std::vector<Eigen::Vector3d> VertexNormalsFromFaceNormals(const Mesh& mesh,
                                                          const std::vector<Eigen::Vector3d>& face_normals) {
  // The corners' angles side by side (the atan2s are most of the time), then the sums in face
  // order, as one loop would make them.
  const size_t nf = mesh.faces.size();
  std::vector<double> angles(3 * nf);
  ForEachIndex(nf, [&](size_t f) {
    const auto& face = mesh.faces[f];
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d a = mesh.vertices[face[(k + 1) % 3]] - mesh.vertices[face[k]];
      const Eigen::Vector3d b = mesh.vertices[face[(k + 2) % 3]] - mesh.vertices[face[k]];
      angles[3 * f + k] = std::atan2(a.cross(b).norm(), a.dot(b));
    }
  });
  std::vector<Eigen::Vector3d> sum(mesh.vertices.size(), Eigen::Vector3d::Zero());
  for (size_t f = 0; f < nf; ++f) {
    const auto& face = mesh.faces[f];
    for (int k = 0; k < 3; ++k) sum[face[k]] += angles[3 * f + k] * face_normals[f];
  }
  ForEachIndex(sum.size(), [&](size_t i) {
    Eigen::Vector3d& n = sum[i];
    const double len = n.norm();
    n = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::UnitZ();
  });
  return sum;
}

void ComputeVertexNormals(Mesh* mesh) {
  mesh->normals = VertexNormalsFromFaceNormals(*mesh, FaceNormals(*mesh));
}

namespace {

// (smaller vertex, larger vertex, face) of every face edge, in lexicographic order. A counting
// sort by the smaller vertex and a small sort per vertex: at a million vertices a global sort of
// the six million half-edges cost about a second, and MeanEdgeLength runs several times a step.
std::vector<std::array<int, 3>> SortedHalfEdges(const Mesh& mesh) {
  int largest = -1;  // the faces' own range, so that an invalid mesh cannot write out of bounds
  for (const auto& face : mesh.faces) {
    M23_CHECK(face.minCoeff() >= 0) << "a face refers to a negative vertex index";
    largest = std::max(largest, face.maxCoeff());
  }
  const auto nv = static_cast<size_t>(largest + 1);
  std::vector<size_t> start(nv + 2, 0);
  for (const auto& face : mesh.faces)
    for (int k = 0; k < 3; ++k) ++start[std::min(face[k], face[(k + 1) % 3]) + 2];
  for (size_t i = 2; i < start.size(); ++i) start[i] += start[i - 1];
  std::vector<std::array<int, 3>> half_edges(mesh.faces.size() * 3);
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& face = mesh.faces[f];
    for (int k = 0; k < 3; ++k) {
      const int a = face[k], b = face[(k + 1) % 3];
      half_edges[start[std::min(a, b) + 1]++] = {std::min(a, b), std::max(a, b), static_cast<int>(f)};
    }
  }
  for (size_t i = 0; i < nv; ++i) std::sort(half_edges.begin() + start[i], half_edges.begin() + start[i + 1]);
  return half_edges;
}

}  // namespace

std::vector<std::pair<int, int>> AdjacentFacePairs(const Mesh& mesh) {
  // The faces of an edge are adjacent.
  const std::vector<std::array<int, 3>> half_edges = SortedHalfEdges(mesh);
  std::vector<std::pair<int, int>> pairs;
  pairs.reserve(half_edges.size() / 2);
  for (size_t i = 0; i < half_edges.size();) {
    size_t j = i + 1;
    while (j < half_edges.size() && half_edges[j][0] == half_edges[i][0] && half_edges[j][1] == half_edges[i][1]) ++j;
    if (j - i == 2 && half_edges[i][2] != half_edges[i + 1][2])
      pairs.emplace_back(half_edges[i][2], half_edges[i + 1][2]);
    i = j;
  }
  return pairs;
}

std::vector<std::pair<int, int>> UniqueEdges(const Mesh& mesh) {
  std::vector<std::pair<int, int>> edges;
  edges.reserve(mesh.faces.size() * 3 / 2 + 1);
  for (const auto& e : SortedHalfEdges(mesh)) {
    if (edges.empty() || edges.back() != std::pair<int, int>(e[0], e[1])) edges.emplace_back(e[0], e[1]);
  }
  return edges;
}

double MeanEdgeLength(const Mesh& mesh) {
  const auto edges = UniqueEdges(mesh);
  if (edges.empty()) return 0;
  double total = 0;
  for (const auto& [a, b] : edges) total += (mesh.vertices[a] - mesh.vertices[b]).norm();
  return total / static_cast<double>(edges.size());
}

std::vector<std::vector<int>> VertexNeighbors(const Mesh& mesh) {
  std::vector<std::vector<int>> neighbors(mesh.vertices.size());
  for (const auto& [a, b] : UniqueEdges(mesh)) {
    neighbors[a].push_back(b);
    neighbors[b].push_back(a);
  }
  return neighbors;
}

std::vector<std::vector<int>> VertexFaces(const Mesh& mesh) {
  std::vector<std::vector<int>> result(mesh.vertices.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f)
    for (int k = 0; k < 3; ++k) result[mesh.faces[f][k]].push_back(static_cast<int>(f));
  return result;
}

int RemoveDegenerateFaces(Mesh* mesh, double min_area) {
  const std::vector<double> areas = FaceAreas(*mesh);
  size_t kept = 0;
  for (size_t f = 0; f < mesh->faces.size(); ++f) {
    const auto& face = mesh->faces[f];
    const bool repeated = face[0] == face[1] || face[1] == face[2] || face[0] == face[2];
    if (repeated || !(areas[f] > min_area)) continue;
    if (mesh->has_face_normals()) mesh->face_normals[kept] = mesh->face_normals[f];
    mesh->faces[kept++] = face;
  }
  const int removed = static_cast<int>(mesh->faces.size() - kept);
  mesh->faces.resize(kept);
  if (mesh->has_face_normals()) mesh->face_normals.resize(kept);
  return removed;
}

int RemoveUnusedVertices(Mesh* mesh) {
  std::vector<int> remap(mesh->vertices.size(), -1);
  for (const auto& face : mesh->faces)
    for (int k = 0; k < 3; ++k) remap[face[k]] = 0;
  int next = 0;
  for (size_t i = 0; i < remap.size(); ++i) {
    if (remap[i] < 0) continue;
    remap[i] = next;
    mesh->vertices[next] = mesh->vertices[i];
    if (!mesh->normals.empty()) mesh->normals[next] = mesh->normals[i];
    if (!mesh->colors.empty()) mesh->colors[next] = mesh->colors[i];
    ++next;
  }
  const int removed = static_cast<int>(mesh->vertices.size()) - next;
  mesh->vertices.resize(next);
  if (!mesh->normals.empty()) mesh->normals.resize(next);
  if (!mesh->colors.empty()) mesh->colors.resize(next);
  for (auto& face : mesh->faces)
    for (int k = 0; k < 3; ++k) face[k] = remap[face[k]];
  return removed;
}

int CountBoundaryEdges(const Mesh& mesh) {
  std::map<std::pair<int, int>, int> uses;
  for (const auto& face : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      const int a = face[k], b = face[(k + 1) % 3];
      ++uses[{std::min(a, b), std::max(a, b)}];
    }
  }
  int boundary = 0;
  for (const auto& [edge, count] : uses) boundary += count == 1;
  return boundary;
}

namespace {

// The smallest sphere through all of `support` (1 to 4 points), with the points on its surface.
Sphere SphereThrough(const std::vector<Eigen::Vector3d>& support) {
  Sphere s;
  if (support.empty()) return s;
  const Eigen::Vector3d& p0 = support[0];
  const int k = static_cast<int>(support.size()) - 1;
  if (k == 0) {
    s.center = p0;
    return s;
  }
  // Centre c = p0 + sum_j lambda_j v_j in the affine hull, equidistant from all points:
  // 2 v_i . (c - p0) = |v_i|^2.
  Eigen::MatrixXd gram(k, k);
  Eigen::VectorXd rhs(k);
  for (int i = 0; i < k; ++i) {
    const Eigen::Vector3d vi = support[i + 1] - p0;
    rhs(i) = vi.squaredNorm();
    for (int j = 0; j < k; ++j) gram(i, j) = 2 * vi.dot(support[j + 1] - p0);
  }
  const Eigen::VectorXd lambda = gram.fullPivLu().solve(rhs);
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  for (int i = 0; i < k; ++i) offset += lambda(i) * (support[i + 1] - p0);
  s.center = p0 + offset;
  s.radius = offset.norm();
  for (const auto& p : support) s.radius = std::max(s.radius, (p - s.center).norm());
  return s;
}

bool Contains(const Sphere& s, const Eigen::Vector3d& p) {
  return (p - s.center).norm() <= s.radius * (1 + 1e-12) + 1e-300;
}

// Gärtner's move-to-front variant of Welzl's algorithm: recursion depth is bounded by the support
// size (at most 4), so it handles millions of points.
Sphere MoveToFront(std::list<Eigen::Vector3d>& points, std::list<Eigen::Vector3d>::iterator end,
                   std::vector<Eigen::Vector3d>& support) {
  Sphere ball = SphereThrough(support);
  if (support.size() == 4) return ball;
  for (auto it = points.begin(); it != end;) {
    auto next = std::next(it);
    if (!Contains(ball, *it)) {
      support.push_back(*it);
      ball = MoveToFront(points, it, support);
      support.pop_back();
      points.splice(points.begin(), points, it);
    }
    it = next;
  }
  return ball;
}

}  // namespace

Sphere BoundingSphere(const std::vector<Eigen::Vector3d>& input) {
  if (input.empty()) return {};
  std::vector<Eigen::Vector3d> shuffled = input;
  std::mt19937_64 rng(12345);  // fixed: the result must not depend on a run
  std::shuffle(shuffled.begin(), shuffled.end(), rng);
  std::list<Eigen::Vector3d> points(shuffled.begin(), shuffled.end());
  std::vector<Eigen::Vector3d> support;
  // Seed with the support of the first pass; repeat until every point is inside (one or two
  // passes in practice; the loop guards against round-off).
  Sphere ball;
  for (int pass = 0; pass < 4; ++pass) {
    ball = MoveToFront(points, points.end(), support);
    bool all_inside = true;
    for (const auto& p : input) {
      if ((p - ball.center).norm() > ball.radius * (1 + 1e-9)) {
        all_inside = false;
        break;
      }
    }
    if (all_inside) break;
  }
  return ball;
}

void BoundingBox(const Mesh& mesh, Eigen::Vector3d* min_corner, Eigen::Vector3d* max_corner) {
  *min_corner = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  *max_corner = -*min_corner;
  for (const auto& v : mesh.vertices) {
    *min_corner = min_corner->cwiseMin(v);
    *max_corner = max_corner->cwiseMax(v);
  }
}

SurfaceSamples SampleSurface(const Mesh& mesh, int count, uint64_t seed) {
  SurfaceSamples samples;
  const std::vector<double> areas = FaceAreas(mesh);
  std::vector<double> cumulative(areas.size());
  double total = 0;
  for (size_t f = 0; f < areas.size(); ++f) cumulative[f] = (total += areas[f]);
  if (total <= 0 || count <= 0) return samples;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  samples.points.reserve(count);
  samples.face.reserve(count);
  samples.barycentric.reserve(count);
  for (int i = 0; i < count; ++i) {
    const double target = uniform(rng) * total;
    const int f = static_cast<int>(std::min<size_t>(
        std::lower_bound(cumulative.begin(), cumulative.end(), target) - cumulative.begin(), areas.size() - 1));
    // Uniform point in a triangle: (1 - sqrt(r1)) a + sqrt(r1)(1 - r2) b + sqrt(r1) r2 c.
    const double r1 = std::sqrt(uniform(rng)), r2 = uniform(rng);
    const Eigen::Vector2d bary(r1 * (1 - r2), r1 * r2);
    const auto& face = mesh.faces[f];
    samples.points.push_back((1 - bary.x() - bary.y()) * mesh.vertices[face[0]] + bary.x() * mesh.vertices[face[1]] +
                             bary.y() * mesh.vertices[face[2]]);
    samples.face.push_back(f);
    samples.barycentric.push_back(bary);
  }
  return samples;
}

Eigen::Vector3d SurfaceNormalAt(const Mesh& mesh, int face_index, const Eigen::Vector2d& bary) {
  const auto& face = mesh.faces[face_index];
  if (mesh.has_normals()) {
    const Eigen::Vector3d n = (1 - bary.x() - bary.y()) * mesh.normals[face[0]] + bary.x() * mesh.normals[face[1]] +
                              bary.y() * mesh.normals[face[2]];
    if (n.norm() > 0) return n.normalized();
  }
  const Eigen::Vector3d n =
      (mesh.vertices[face[1]] - mesh.vertices[face[0]]).cross(mesh.vertices[face[2]] - mesh.vertices[face[0]]);
  return n.norm() > 0 ? Eigen::Vector3d(n.normalized()) : Eigen::Vector3d::Zero();
}

Mesh SubdivideMidpoint(const Mesh& mesh) {
  Mesh out;
  out.vertices = mesh.vertices;
  std::map<std::pair<int, int>, int> midpoint;
  auto mid = [&](int a, int b) {
    const auto key = std::make_pair(std::min(a, b), std::max(a, b));
    auto it = midpoint.find(key);
    if (it != midpoint.end()) return it->second;
    const int index = static_cast<int>(out.vertices.size());
    out.vertices.push_back(0.5 * (mesh.vertices[a] + mesh.vertices[b]));
    midpoint.emplace(key, index);
    return index;
  };
  out.faces.reserve(mesh.faces.size() * 4);
  for (size_t i = 0; i < mesh.faces.size(); ++i) {
    const auto& f = mesh.faces[i];
    const int ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
    out.faces.emplace_back(f[0], ab, ca);
    out.faces.emplace_back(ab, f[1], bc);
    out.faces.emplace_back(ca, bc, f[2]);
    out.faces.emplace_back(ab, bc, ca);
    if (mesh.has_face_normals()) out.face_normals.insert(out.face_normals.end(), 4, mesh.face_normals[i]);
  }
  if (mesh.has_normals()) ComputeVertexNormals(&out);
  return out;
}

}  // namespace m23
