#include "reconstruct/snapping.h"

#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <opencv2/core.hpp>

#include "core/logging.h"
#include "core/raycaster.h"

namespace m23 {

Status SnappingOptions::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this));
  if (min_step_edges > step_edges) return InvalidInput("min_step_edges: must be at most step_edges");
  return Status::Ok();
}

Json SnappingResult::ToJson() const {
  return {{"moved_vertices", moved_vertices},
          {"considered_vertices", considered_vertices},
          {"energy_before", energy_before},
          {"energy_after", energy_after},
          {"seconds", seconds}};
}

namespace {

// Greedy colouring: no two vertices joined by an edge share a colour.
std::vector<std::vector<int>> ColourVertices(const std::vector<std::vector<int>>& neighbors) {
  std::vector<int> colour(neighbors.size(), -1);
  std::vector<std::vector<int>> classes;
  std::vector<char> used;
  for (size_t i = 0; i < neighbors.size(); ++i) {
    used.assign(classes.size() + 1, 0);
    for (int j : neighbors[i])
      if (colour[j] >= 0) used[colour[j]] = 1;
    int c = 0;
    while (used[c]) ++c;
    if (c == static_cast<int>(classes.size())) classes.emplace_back();
    colour[i] = c;
    classes[c].push_back(static_cast<int>(i));
  }
  return classes;
}

double Cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// What one view contributes to the vertices: its pixels per face, and its camera.
struct ViewPixels {
  FacePixels pixels;
  const AlignedView* view = nullptr;
};

// Bit v of a face's mask: view v (< kMaskedViews) sees the face turned toward it with pixels on it.
// One word read per fan face instead of every view's arrays, which are far apart in memory.
constexpr size_t kMaskedViews = 64;

std::vector<uint64_t> FaceViewMasks(const std::vector<ViewPixels>& views, size_t faces, double min_cosine) {
  std::vector<uint64_t> masks(faces, 0);
  for (size_t v = 0; v < std::min(views.size(), kMaskedViews); ++v) {
    const FacePixels& p = views[v].pixels;
    for (size_t f = 0; f < faces; ++f) {
      if (p.face_cosine[f] >= min_cosine && p.offsets[f + 1] > p.offsets[f]) masks[f] |= uint64_t{1} << v;
    }
  }
  return masks;
}

class VertexSnapper {
 public:
  VertexSnapper(Mesh* mesh, double mean_edge_length, const std::vector<ViewPixels>& views,
                const std::vector<std::vector<int>>& vertex_faces, const BlendingOptions& blending,
                const SnappingOptions& options)
      : mesh_(*mesh),
        views_(views),
        vertex_faces_(vertex_faces),
        face_views_(FaceViewMasks(views, mesh->faces.size(), blending.min_cosine)),
        min_cosine_(blending.min_cosine),
        options_(options),
        edge_(mean_edge_length),
        s_(1 - std::cos(options.sigma_deg * M_PI / 180)) {}

  // Moves vertex i if that lowers its energy; returns whether it was considered, and adds its
  // energies before and after.
  bool Snap(int i, double* before, double* after, bool* moved) {
    const std::vector<int>& fan = vertex_faces_[i];
    *moved = false;
    if (fan.empty()) return false;
    // What a vertex needs, kept per thread so that a million vertices allocate nothing.
    thread_local Scratch scratch;
    Scratch& sc = scratch;
    const size_t nk = fan.size();
    // The pixels of the fan, per view.
    std::vector<Obs>& obs = sc.obs;
    obs.clear();
    size_t used_views = 0;
    uint64_t fan_mask = 0;
    for (int f : fan) fan_mask |= face_views_[f];
    for (size_t v = 0; v < views_.size(); ++v) {
      if (v < kMaskedViews && !((fan_mask >> v) & 1)) continue;
      const FacePixels& p = views_[v].pixels;
      const size_t begin = obs.size();
      for (int f : fan) {
        if (v < kMaskedViews ? !((face_views_[f] >> v) & 1) : !(p.face_cosine[f] >= min_cosine_)) continue;
        for (size_t k = p.offsets[f]; k < p.offsets[f + 1]; ++k) {
          obs.push_back({p.pixel[k].cast<double>(), p.normal[k].cast<double>(), p.weight[k]});
        }
      }
      if (obs.size() == begin) continue;
      const AlignedView& view = *views_[v].view;
      if (sc.fan_views.size() <= used_views) sc.fan_views.emplace_back();
      FanView& fan_view = sc.fan_views[used_views++];
      fan_view.view = &view;
      fan_view.rotation = view.cam_from_world.RotationMatrix();
      fan_view.begin = begin;
      fan_view.end = obs.size();
      fan_view.camera.resize(nk);
      fan_view.projected.resize(nk);
      for (size_t k = 0; k < nk; ++k) {
        const auto& face = mesh_.faces[fan[k]];
        for (int c = 0; c < 3; ++c) {
          if (face[c] == i) continue;
          fan_view.camera[k][c] = view.cam_from_world * mesh_.vertices[face[c]];
          fan_view.projected[k][c] = view.intrinsics.Project(fan_view.camera[k][c]);
        }
      }
    }
    if (static_cast<int>(obs.size()) < options_.min_pixels) return false;
    const Eigen::Vector3d x0 = mesh_.vertices[i];
    sc.old_normals.resize(nk);
    sc.old_areas.resize(nk);
    for (size_t k = 0; k < nk; ++k) {
      const Eigen::Vector3d c = Corner(fan[k], i, x0, 1).cross(Corner(fan[k], i, x0, 2));
      sc.old_areas[k] = c.norm();
      sc.old_normals[k] = sc.old_areas[k] > 0 ? Eigen::Vector3d(c / sc.old_areas[k]) : Eigen::Vector3d::Zero();
    }
    sc.normals.resize(nk);
    sc.triangles.resize(nk);
    // E_i(y), or a negative value where y is refused.
    auto energy = [&](const Eigen::Vector3d& y) -> double {
      for (size_t k = 0; k < nk; ++k) {
        const Eigen::Vector3d c = Corner(fan[k], i, y, 1).cross(Corner(fan[k], i, y, 2));
        const double area = c.norm();
        if (!(area > 0.1 * sc.old_areas[k])) return -1;
        sc.normals[k] = c / area;
        if (sc.normals[k].dot(sc.old_normals[k]) < 0.5) return -1;
      }
      double e = 0;
      for (size_t u = 0; u < used_views; ++u) {
        const FanView& fan_view = sc.fan_views[u];
        const Eigen::Vector3d moved = fan_view.view->cam_from_world * y;
        const Eigen::Vector2d moved_projected = fan_view.view->intrinsics.Project(moved);
        size_t facing = 0;  // the fan faces that can take a pixel, first in sc.triangles
        for (size_t k = 0; k < nk; ++k) {
          const auto& face = mesh_.faces[fan[k]];
          std::array<Eigen::Vector2d, 3> t;
          Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
          for (int c = 0; c < 3; ++c) {
            const bool at_i = face[c] == i;
            t[c] = at_i ? moved_projected : fan_view.projected[k][c];
            centroid += (at_i ? moved : fan_view.camera[k][c]) / 3;
          }
          // A face turned away from this view projects over the faces it hides: it takes no pixel.
          if (!((fan_view.rotation * sc.normals[k]).dot(centroid) < 0)) continue;
          const Eigen::Vector2d u1 = t[1] - t[0], u2 = t[2] - t[0];
          const double image_area = Cross2(u1, u2);
          if (std::abs(image_area) < 1e-12) continue;
          sc.triangles[facing++] = {static_cast<int>(k), t[0], u1 / image_area, u2 / image_area};
        }
        if (facing == 0) continue;
        for (size_t j = fan_view.begin; j < fan_view.end; ++j) {
          const Obs& o = obs[j];
          // The fan face whose projection contains the pixel (or comes closest to it): the
          // largest smallest barycentric coordinate.
          int best = -1;
          double best_inside = -1e300;
          for (size_t k = 0; k < facing; ++k) {
            const ImageTriangle& tri = sc.triangles[k];
            const Eigen::Vector2d q = o.pixel - tri.corner;
            const double l1 = Cross2(q, tri.edge2), l2 = Cross2(tri.edge1, q);
            const double inside = std::min({1 - l1 - l2, l1, l2});
            if (inside > best_inside) {
              best_inside = inside;
              best = tri.face;
            }
          }
          if (best < 0) continue;
          const double d = 1 - sc.normals[best].dot(o.normal);
          e += o.weight * d / (d + s_);
        }
      }
      return e + options_.proximity_weight * static_cast<double>(obs.size()) * (y - x0).squaredNorm() / (edge_ * edge_);
    };
    const double e0 = energy(x0);
    if (e0 < 0) return false;
    const Eigen::Vector3d n = mesh_.normals[i];
    const Eigen::Vector3d t1 = n.unitOrthogonal(), t2 = n.cross(t1);
    const std::array<Eigen::Vector3d, 4> directions = {t1, -t1, t2, -t2};
    Eigen::Vector3d best = x0;
    double best_energy = e0;
    for (double step = options_.step_edges; step >= options_.min_step_edges * (1 - 1e-9); step *= 0.5) {
      int came_by = -1;  // the direction of the last move: going back along it returns where it came from
      bool improved = true;
      while (improved) {
        improved = false;
        for (int k = 0; k < 4; ++k) {
          if (came_by >= 0 && k == (came_by ^ 1)) continue;
          const Eigen::Vector3d y = best + step * edge_ * directions[k];
          const double e = energy(y);
          if (e >= 0 && e < best_energy - 1e-12) {
            best_energy = e;
            best = y;
            improved = true;
            came_by = k;
          }
        }
      }
    }
    *before += e0;
    *after += best_energy;
    if (best != x0) {
      mesh_.vertices[i] = best;
      *moved = true;
    }
    return true;
  }

 private:
  struct Obs {
    Eigen::Vector2d pixel;
    Eigen::Vector3d normal;
    double weight;
  };
  // What each view that sees the fan keeps over every position tried: its rotation, its pixels
  // (a range of obs), and the fan's corners other than vertex i in its camera frame and image.
  struct FanView {
    const AlignedView* view = nullptr;
    Eigen::Matrix3d rotation;
    size_t begin = 0, end = 0;
    std::vector<std::array<Eigen::Vector3d, 3>> camera;
    std::vector<std::array<Eigen::Vector2d, 3>> projected;
  };
  // A fan face's projection at one trial position: pixel p has barycentric coordinates
  // l1 = (p - corner) x edge2 and l2 = edge1 x (p - corner) (the edges divided by its signed
  // area), l0 = 1 - l1 - l2.
  struct ImageTriangle {
    int face;
    Eigen::Vector2d corner, edge1, edge2;
  };
  struct Scratch {
    std::vector<Obs> obs;
    std::vector<FanView> fan_views;
    std::vector<Eigen::Vector3d> old_normals, normals;
    std::vector<double> old_areas;
    std::vector<ImageTriangle> triangles;
  };

  // Corner c (1 or 2, following vertex i in the face's order) minus vertex i, with i at y.
  Eigen::Vector3d Corner(int f, int i, const Eigen::Vector3d& y, int c) const {
    const auto& face = mesh_.faces[f];
    int at = 0;
    while (face[at] != i) ++at;
    return mesh_.vertices[face[(at + c) % 3]] - y;
  }

  Mesh& mesh_;
  const std::vector<ViewPixels>& views_;
  const std::vector<std::vector<int>>& vertex_faces_;
  const std::vector<uint64_t> face_views_;
  double min_cosine_;
  const SnappingOptions& options_;
  double edge_;
  double s_;
};

}  // namespace

StatusOr<SnappingResult> SnapToMaps(Mesh* mesh, const std::vector<AlignedView>& views, const BlendingOptions& blending,
                                    const SnappingOptions& options, SnappingTopology* topology) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(blending.Check());
  M23_RETURN_IF_ERROR(ValidateMesh(*mesh, "snapping"));
  const auto start = std::chrono::steady_clock::now();
  if (!mesh->has_normals()) ComputeVertexNormals(mesh);
  std::vector<ViewPixels> pixels(views.size());
  double mean_edge_length = 0;  // the caster's, of the same positions (computed once)
  BlendingOptions visibility = blending;
  visibility.occlusion_margin_px = options.occlusion_margin_px;
  {
    M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(*mesh));
    mean_edge_length = caster->mean_edge_length();
    for (size_t v = 0; v < views.size(); ++v) {
      M23_ASSIGN_OR_RETURN(pixels[v].pixels,
                           CollectFacePixels(*caster, views[v], visibility, options.max_pixels_per_face));
      pixels[v].view = &views[v];
    }
  }
  SnappingTopology local;
  SnappingTopology& kept = topology ? *topology : local;
  if (kept.faces != mesh->faces || kept.vertex_faces.size() != mesh->vertices.size()) {
    kept.faces = mesh->faces;
    kept.vertex_faces = VertexFaces(*mesh);
    kept.classes = ColourVertices(VertexNeighbors(*mesh));
  }
  const auto& vertex_faces = kept.vertex_faces;
  const auto& classes = kept.classes;
  VertexSnapper snapper(mesh, mean_edge_length, pixels, vertex_faces, blending, options);
  SnappingResult result;
  for (const std::vector<int>& members : classes) {
    // Vertices of one colour share no face, so they move independently.
    std::vector<double> before(members.size(), 0), after(members.size(), 0);
    std::vector<char> considered(members.size(), 0), moved(members.size(), 0);
    cv::parallel_for_(cv::Range(0, static_cast<int>(members.size())), [&](const cv::Range& range) {
      for (int k = range.start; k < range.end; ++k) {
        bool m = false;
        considered[k] = snapper.Snap(members[k], &before[k], &after[k], &m);
        moved[k] = m;
      }
    });
    for (size_t k = 0; k < members.size(); ++k) {
      result.considered_vertices += considered[k];
      result.moved_vertices += moved[k];
      result.energy_before += before[k];
      result.energy_after += after[k];
    }
  }
  mesh->normals.clear();
  ComputeVertexNormals(mesh);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  GetLogger("reconstruct")
      ->info("snap: moved {} of {} vertices, energy {:.4g} -> {:.4g}, {:.1f} s", result.moved_vertices,
             result.considered_vertices, result.energy_before, result.energy_after, result.seconds);
  return result;
}

}  // namespace m23
