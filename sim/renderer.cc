#include "sim/renderer.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <thread>

#include <opencv2/imgproc.hpp>

#include "sim/internal/pixel_rays.h"
#include "sim/internal/shading.h"
#include "sim/internal/view_caster.h"

namespace exo::sim {
namespace {

constexpr int kLeafSize = 3;  // Boxes per BVH leaf.
constexpr double kInf = std::numeric_limits<double>::infinity();

// Entry distance of a ray into an axis-aligned box, or +inf when it misses [min_t, max_t].
inline double AabbEntry(const double lo[3], const double hi[3], const double o[3],
                        const double inv[3], double min_t, double max_t) {
  double t0 = min_t, t1 = max_t;
  for (int i = 0; i < 3; ++i) {
    double a = (lo[i] - o[i]) * inv[i];
    double b = (hi[i] - o[i]) * inv[i];
    if (a > b) std::swap(a, b);
    t0 = a > t0 ? a : t0;
    t1 = b < t1 ? b : t1;
  }
  return t0 <= t1 ? t0 : kInf;
}

}  // namespace

struct Raycaster::Node {
  double lo[3];
  double hi[3];
  int first = 0;  // Leaf: first index into order_; inner: left child (the right is first + 1).
  int count = 0;  // Leaf: number of boxes; inner: 0.
};

struct Raycaster::BoxFrame {
  double r[3][3];  // R_world_box^T: row i is box axis i in world coordinates.
  double c[3];     // Centre [m].
  double h[3];     // Half size [m].
  double lo[3];    // World AABB [m].
  double hi[3];
};

Raycaster::Raycaster(const SceneGeometry& geometry) : geometry_(geometry) {
  const int n = static_cast<int>(geometry.boxes.size());
  frames_.resize(n);
  for (int b = 0; b < n; ++b) {
    const SolidBox& box = geometry.boxes[b];
    BoxFrame& f = frames_[b];
    for (int j = 0; j < 3; ++j) {
      double extent = 0.0;
      for (int i = 0; i < 3; ++i) {
        f.r[i][j] = box.R_world_box(j, i);
        extent += std::abs(box.R_world_box(j, i)) * box.half_size_m[i];
      }
      f.c[j] = box.center_m[j];
      f.h[j] = box.half_size_m[j];
      f.lo[j] = box.center_m[j] - extent;
      f.hi[j] = box.center_m[j] + extent;
    }
  }
  order_.resize(n);
  for (int b = 0; b < n; ++b) order_[b] = b;
  if (n == 0) return;
  nodes_.reserve(2 * n);
  nodes_.emplace_back();
  Build(0, 0, n);
}

Raycaster::~Raycaster() = default;

void Raycaster::Build(int node, int begin, int end) {
  double lo[3] = {kInf, kInf, kInf}, hi[3] = {-kInf, -kInf, -kInf};
  double clo[3] = {kInf, kInf, kInf}, chi[3] = {-kInf, -kInf, -kInf};
  for (int k = begin; k < end; ++k) {
    const BoxFrame& f = frames_[order_[k]];
    for (int i = 0; i < 3; ++i) {
      lo[i] = std::min(lo[i], f.lo[i]);
      hi[i] = std::max(hi[i], f.hi[i]);
      clo[i] = std::min(clo[i], f.c[i]);
      chi[i] = std::max(chi[i], f.c[i]);
    }
  }
  for (int i = 0; i < 3; ++i) {
    nodes_[node].lo[i] = lo[i];
    nodes_[node].hi[i] = hi[i];
  }
  if (end - begin <= kLeafSize) {
    nodes_[node].first = begin;
    nodes_[node].count = end - begin;
    return;
  }
  // Median split along the longest extent of the centres; ties by index keep it deterministic.
  int axis = 0;
  for (int i = 1; i < 3; ++i) {
    if (chi[i] - clo[i] > chi[axis] - clo[axis]) axis = i;
  }
  const int mid = (begin + end) / 2;
  std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
                   [&](int a, int b) {
                     const double ca = frames_[a].c[axis], cb = frames_[b].c[axis];
                     return ca < cb || (ca == cb && a < b);
                   });
  const int left = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  nodes_.emplace_back();
  nodes_[node].first = left;
  nodes_[node].count = 0;
  Build(left, begin, mid);
  Build(left + 1, mid, end);
}

bool Raycaster::HitBox(int box, const double origin[3], const double direction[3], double min_t,
                       double* t, int* axis, int* sign) const {
  const BoxFrame& f = frames_[box];
  const double d0 = origin[0] - f.c[0], d1 = origin[1] - f.c[1], d2 = origin[2] - f.c[2];
  double t_near = -kInf, t_far = kInf, db_near = 0.0, db_far = 0.0;
  int near_axis = 0, far_axis = 0;
  for (int i = 0; i < 3; ++i) {
    const double* r = f.r[i];
    const double ob = r[0] * d0 + r[1] * d1 + r[2] * d2;
    const double db = r[0] * direction[0] + r[1] * direction[1] + r[2] * direction[2];
    if (db == 0.0) {
      if (std::abs(ob) > f.h[i]) return false;
      continue;
    }
    const double inv = 1.0 / db;
    double a = (-f.h[i] - ob) * inv;
    double b = (f.h[i] - ob) * inv;
    if (a > b) std::swap(a, b);
    if (a > t_near) t_near = a, near_axis = i, db_near = db;
    if (b < t_far) t_far = b, far_axis = i, db_far = db;
  }
  if (!(t_near <= t_far)) return false;
  // The face crossed first after min_t: the entry face, or the exit face from inside the box.
  // Either way the normal returned points against the direction, i.e. towards the origin.
  if (t_near > min_t) {
    *t = t_near, *axis = near_axis, *sign = db_near > 0.0 ? -1 : 1;
  } else if (t_far > min_t) {
    *t = t_far, *axis = far_axis, *sign = db_far > 0.0 ? -1 : 1;
  } else {
    return false;
  }
  return true;
}

bool Raycaster::CastFace(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                         double max_t, double min_t, int hint_box, FaceHit* hit) const {
  if (nodes_.empty()) return false;
  const double o[3] = {origin.x(), origin.y(), origin.z()};
  const double d[3] = {direction.x(), direction.y(), direction.z()};
  double inv[3];
  for (int i = 0; i < 3; ++i) {
    // 1/0 = inf works in the slab test except for 0 * inf; a huge finite value avoids it.
    inv[i] = d[i] != 0.0 ? 1.0 / d[i] : std::copysign(1e300, d[i]);
  }
  double best_t = max_t;
  int best_box = -1, best_axis = 0, best_sign = 1;
  const auto consider = [&](int b) {
    double t;
    int axis, sign;
    if (!HitBox(b, o, d, min_t, &t, &axis, &sign)) return;
    if (best_box < 0 ? t <= best_t : (t < best_t || (t == best_t && b < best_box))) {
      best_t = t, best_box = b, best_axis = axis, best_sign = sign;
    }
  };
  if (hint_box >= 0 && hint_box < static_cast<int>(frames_.size())) consider(hint_box);

  struct Entry {
    int node;
    double t;
  };
  Entry stack[64];
  int size = 0;
  const double root_t = AabbEntry(nodes_[0].lo, nodes_[0].hi, o, inv, min_t, best_t);
  if (root_t != kInf) stack[size++] = {0, root_t};
  while (size > 0) {
    const Entry e = stack[--size];
    if (e.t > best_t) continue;  // A nearer hit was found since it was pushed.
    const Node& n = nodes_[e.node];
    if (n.count > 0) {
      for (int k = n.first; k < n.first + n.count; ++k) {
        if (order_[k] != hint_box) consider(order_[k]);
      }
      continue;
    }
    const Node& a = nodes_[n.first];
    const Node& b = nodes_[n.first + 1];
    const double ta = AabbEntry(a.lo, a.hi, o, inv, min_t, best_t);
    const double tb = AabbEntry(b.lo, b.hi, o, inv, min_t, best_t);
    // Push the farther child first so the nearer one is visited next.
    if (ta <= tb) {
      if (tb != kInf) stack[size++] = {n.first + 1, tb};
      if (ta != kInf) stack[size++] = {n.first, ta};
    } else {
      if (ta != kInf) stack[size++] = {n.first, ta};
      stack[size++] = {n.first + 1, tb};
    }
  }
  if (best_box < 0) return false;
  hit->t_m = best_t;
  hit->box = best_box;
  hit->axis = best_axis;
  hit->sign = best_sign;
  return true;
}

void Raycaster::BoxesInCone(const Eigen::Vector3d& apex, const Eigen::Vector3d* normals, int count,
                            std::vector<int>* boxes) const {
  if (nodes_.empty()) return;
  const size_t first_out = boxes->size();
  // A convex set lies wholly outside {x : n . (x - apex) >= 0} when its support in -n does:
  // for a box of centre c and half extents e_i along unit axes a_i, n . (c - apex) +
  // sum_i e_i |n . a_i| < 0.
  const auto outside = [&](const double c[3], const double(*axes)[3], const double e[3]) {
    for (int k = 0; k < count; ++k) {
      const Eigen::Vector3d& n = normals[k];
      double support =
          n.x() * (c[0] - apex.x()) + n.y() * (c[1] - apex.y()) + n.z() * (c[2] - apex.z());
      for (int i = 0; i < 3; ++i) {
        const double* a = axes[i];
        support += e[i] * std::abs(n.x() * a[0] + n.y() * a[1] + n.z() * a[2]);
      }
      if (support < 0.0) return true;
    }
    return false;
  };
  static constexpr double kWorldAxes[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  int stack[64];
  int size = 0;
  stack[size++] = 0;
  while (size > 0) {
    const Node& n = nodes_[stack[--size]];
    double c[3], e[3];
    for (int i = 0; i < 3; ++i) {
      c[i] = 0.5 * (n.lo[i] + n.hi[i]);
      e[i] = 0.5 * (n.hi[i] - n.lo[i]);
    }
    if (outside(c, kWorldAxes, e)) continue;
    if (n.count == 0) {
      stack[size++] = n.first;
      stack[size++] = n.first + 1;
      continue;
    }
    for (int k = n.first; k < n.first + n.count; ++k) {
      const BoxFrame& f = frames_[order_[k]];
      if (!outside(f.c, f.r, f.h)) boxes->push_back(order_[k]);
    }
  }
  std::sort(boxes->begin() + first_out, boxes->end());
}

std::optional<RayHit> Raycaster::Cast(const Eigen::Vector3d& origin,
                                      const Eigen::Vector3d& direction, double max_t,
                                      double min_t) const {
  FaceHit face;
  if (!CastFace(origin, direction, max_t, min_t, -1, &face)) return std::nullopt;
  RayHit hit;
  hit.t_m = face.t_m;
  hit.point_world = origin + face.t_m * direction;
  hit.normal_world = face.sign * geometry_.boxes[face.box].R_world_box.col(face.axis);
  hit.box = face.box;
  return hit;
}

RenderedView Render(const Raycaster& raycaster, const core::CameraModel& camera,
                    const core::SE3& T_world_camera, const RenderOptions& options) {
  const std::shared_ptr<const internal::PixelRays> rays = internal::CachedPixelRays(camera);
  const int width = camera.width(), height = camera.height();
  RenderedView view;
  view.color.create(height, width, CV_8UC3);
  view.depth_m.create(height, width, CV_32FC1);
  view.range_m.create(height, width, CV_32FC1);

  // One caster per colour pose; depth comes from the pose equal to T_world_camera or, when no
  // blur pose is, from one more caster that is not shaded.
  std::vector<internal::ViewCaster> casters;
  for (const core::SE3& pose : options.blur_T_world_camera) {
    casters.emplace_back(raycaster, pose, options.max_range_m);
  }
  if (casters.empty()) casters.emplace_back(raycaster, T_world_camera, options.max_range_m);
  const int num_colour = static_cast<int>(casters.size());
  int depth_caster = 0;
  if (!options.blur_T_world_camera.empty()) {
    const int middle = num_colour / 2;
    if (options.blur_T_world_camera[middle].IsApprox(T_world_camera, 1e-12)) {
      depth_caster = middle;
    } else {
      depth_caster = num_colour;
      casters.emplace_back(raycaster, T_world_camera, options.max_range_m);
    }
  }
  const int num_casters = static_cast<int>(casters.size());

  const std::vector<internal::FaceLook> looks = internal::FaceLooks(raycaster.geometry());
  const float scale = static_cast<float>(options.exposure) / static_cast<float>(num_colour);
  const internal::SrgbTable& srgb = internal::Srgb();
  constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

  // One tile, caster by caster: first every pixel's ray is cast (with that caster's candidates
  // and hint at hand), then the patterns of the hits are looked up a run of pixels on one face at
  // a time, then the tile is encoded. Short passes over independent pixels overlap in the CPU far
  // better than one long chain per pixel. Radiance sums the colour casters in caster order.
  constexpr int kTilePixels = internal::kTileSize * internal::kTileSize;
  struct TileScratch {
    std::vector<internal::ViewCaster::Candidate> candidates;
    // Per pixel of the tile, row by row: the face hit (FaceIndex, -1 for none), where its pattern
    // is looked up and the light factor, the pattern's colour there, the summed radiance.
    std::array<int, kTilePixels> face;
    std::array<SurfaceSample, kTilePixels> samples;
    std::array<float, kTilePixels> light;
    std::array<Eigen::Vector3f, kTilePixels> colors;
    std::array<Eigen::Vector3f, kTilePixels> radiance;
  };
  const auto render_tile = [&](int tile, TileScratch& scratch) {
    const int tx = tile % rays->tiles_x, ty = tile / rays->tiles_x;
    const int u0 = tx * internal::kTileSize, u1 = std::min(width, u0 + internal::kTileSize);
    const int v0 = ty * internal::kTileSize, v1 = std::min(height, v0 + internal::kTileSize);
    const int tile_width = u1 - u0, count = tile_width * (v1 - v0);
    const auto at = [&](int u, int v) { return (v - v0) * tile_width + (u - u0); };
    for (int v = v0; v < v1; ++v) {
      std::fill(view.depth_m.ptr<float>(v) + u0, view.depth_m.ptr<float>(v) + u1, kNaN);
      std::fill(view.range_m.ptr<float>(v) + u0, view.range_m.ptr<float>(v) + u1, kNaN);
    }
    std::fill_n(scratch.radiance.begin(), count, Eigen::Vector3f::Zero());
    for (int c = 0; c < num_casters; ++c) {
      const internal::ViewCaster& caster = casters[c];
      caster.TileCandidates(rays->tiles[tile], &scratch.candidates);
      const bool colour = c < num_colour;
      // The hint restarts on every tile, so a tile's output does not depend on which thread
      // drew it.
      int hint = -1;
      for (int v = v0; v < v1; ++v) {
        const internal::PixelRay* row = &rays->rays[static_cast<size_t>(v) * width];
        for (int u = u0; u < u1; ++u) {
          const int k = at(u, v);
          scratch.face[k] = -1;
          const internal::PixelRay& ray = row[u];
          if (!ray.valid()) continue;
          const Eigen::Vector3d bearing(ray.x, ray.y, ray.z);
          internal::ViewHit hit;
          if (!caster.Cast(bearing, scratch.candidates, hint, &hit)) continue;
          hint = hit.face.box;
          if (c == depth_caster) {
            view.depth_m.ptr<float>(v)[u] = static_cast<float>(hit.face.t_m * bearing.z());
            view.range_m.ptr<float>(v)[u] = static_cast<float>(hit.face.t_m);
          }
          if (!colour) continue;
          const int face = internal::FaceIndex(hit.face);
          scratch.face[k] = face;
          scratch.samples[k] = internal::PatternSample(hit, ray.angle_rad);
          scratch.light[k] = internal::LightFactor(looks[face], hit.face.t_m);
        }
      }
      if (!colour) continue;
      for (int k = 0; k < count;) {
        const int face = scratch.face[k];
        int end = k + 1;
        while (end < count && scratch.face[end] == face) ++end;
        if (face >= 0) {
          looks[face].pattern.Colors({&scratch.samples[k], static_cast<size_t>(end - k)},
                                     &scratch.colors[k]);
          for (int i = k; i < end; ++i) scratch.radiance[i] += scratch.colors[i] * scratch.light[i];
        }
        k = end;
      }
    }
    for (int v = v0; v < v1; ++v) {
      uint8_t* bgr = view.color.ptr<uint8_t>(v);
      for (int u = u0; u < u1; ++u) {
        // Pixels without a hit have no radiance: black.
        const Eigen::Vector3f& radiance = scratch.radiance[at(u, v)];
        bgr[3 * u] = srgb(radiance.z() * scale);
        bgr[3 * u + 1] = srgb(radiance.y() * scale);
        bgr[3 * u + 2] = srgb(radiance.x() * scale);
      }
    }
  };

  const int num_tiles = rays->tiles_x * rays->tiles_y;
  const int num_threads = std::clamp(options.threads, 1, std::max(1, num_tiles));
  std::atomic<int> next_tile{0};
  const auto worker = [&] {
    TileScratch scratch;
    for (int t = next_tile.fetch_add(1); t < num_tiles; t = next_tile.fetch_add(1)) {
      render_tile(t, scratch);
    }
  };
  std::vector<std::thread> threads;
  for (int i = 1; i < num_threads; ++i) threads.emplace_back(worker);
  worker();
  for (std::thread& thread : threads) thread.join();
  return view;
}

cv::Mat ToGrey(const cv::Mat& color) {
  cv::Mat grey;
  cv::cvtColor(color, grey, cv::COLOR_BGR2GRAY);
  return grey;
}

}  // namespace exo::sim
