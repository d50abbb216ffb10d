#include "sim/internal/pixel_rays.h"

#include <algorithm>
#include <deque>
#include <limits>
#include <mutex>

namespace exo::sim::internal {
namespace {

constexpr size_t kCacheEntries = 8;
constexpr double kInf = std::numeric_limits<double>::infinity();

bool SameIntrinsics(const core::CameraIntrinsics& a, const core::CameraIntrinsics& b) {
  return a.model == b.model && a.width == b.width && a.height == b.height && a.fx == b.fx &&
         a.fy == b.fy && a.cx == b.cx && a.cy == b.cy && a.distortion == b.distortion;
}

// Bounds each tile's bearings by four planes through the camera centre: in the gnomonic chart
// around the tile's mean bearing c (coordinates x = b.e1 / b.c, y = b.e2 / b.c), the bearings'
// bounding rectangle [x0, x1] x [y0, y1] is the cone e1 - x0 c, x1 c - e1, e2 - y0 c, y1 c - e2.
// Also by the round cone around c through the bearing farthest from it.
void ComputeTileCones(PixelRays* out) {
  const int width = out->intrinsics.width, height = out->intrinsics.height;
  out->tiles_x = (width + kTileSize - 1) / kTileSize;
  out->tiles_y = (height + kTileSize - 1) / kTileSize;
  out->tiles.assign(static_cast<size_t>(out->tiles_x) * out->tiles_y, TileCone{});
  std::vector<Eigen::Vector3d> bearings;
  for (int ty = 0; ty < out->tiles_y; ++ty) {
    for (int tx = 0; tx < out->tiles_x; ++tx) {
      bearings.clear();
      for (int v = ty * kTileSize; v < std::min(height, (ty + 1) * kTileSize); ++v) {
        for (int u = tx * kTileSize; u < std::min(width, (tx + 1) * kTileSize); ++u) {
          const PixelRay& ray = out->rays[static_cast<size_t>(v) * width + u];
          if (ray.valid()) bearings.emplace_back(ray.x, ray.y, ray.z);
        }
      }
      TileCone& cone = out->tiles[static_cast<size_t>(ty) * out->tiles_x + tx];
      if (bearings.empty()) continue;
      cone.any_valid = true;
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (const Eigen::Vector3d& b : bearings) c += b;
      c.normalize();
      const Eigen::Vector3d e1 =
          c.cross(std::abs(c.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY())
              .normalized();
      const Eigen::Vector3d e2 = c.cross(e1);
      double x0 = kInf, x1 = -kInf, y0 = kInf, y1 = -kInf;
      bool narrow = true;
      for (const Eigen::Vector3d& b : bearings) {
        const double w = b.dot(c);
        if (w < 0.1) narrow = false;  // Wider than ~84 degrees: leave it unbounded.
        const double x = b.dot(e1) / w, y = b.dot(e2) / w;
        x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
      }
      if (!narrow) continue;
      constexpr double kMargin = 1e-6;  // Against rounding of the bearings on the boundary.
      double min_cos = 1.0;
      for (const Eigen::Vector3d& b : bearings) min_cos = std::min(min_cos, b.normalized().dot(c));
      cone.axis = c;
      cone.cos_half_angle = std::max(-1.0, min_cos - kMargin);
      cone.sin_half_angle = std::sqrt(1.0 - cone.cos_half_angle * cone.cos_half_angle);
      x0 -= kMargin, x1 += kMargin, y0 -= kMargin, y1 += kMargin;
      cone.normals[0] = e1 - x0 * c;
      cone.normals[1] = x1 * c - e1;
      cone.normals[2] = e2 - y0 * c;
      cone.normals[3] = y1 * c - e2;
    }
  }
}

}  // namespace

std::shared_ptr<const PixelRays> ComputePixelRays(const core::CameraModel& camera) {
  auto out = std::make_shared<PixelRays>();
  out->intrinsics = camera.intrinsics();
  const int width = camera.width(), height = camera.height();
  std::vector<Eigen::Vector3d> bearings(static_cast<size_t>(width) * height);
  std::vector<bool> ok(bearings.size());
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const size_t i = static_cast<size_t>(v) * width + u;
      ok[i] = camera.Unproject(Eigen::Vector2d(u, v), &bearings[i]);
    }
  }
  // A pixel's angular size: the larger angle to its right (or left) and lower (or upper)
  // neighbour; 1 / focal length where no neighbour is valid.
  const double fallback = 1.0 / std::max(camera.intrinsics().fx, camera.intrinsics().fy);
  const auto angle = [&](size_t i, int du, int dv, int u, int v) {
    int un = u + du, vn = v + dv;
    if (un >= width) un = u - 1;
    if (vn >= height) vn = v - 1;
    if (un < 0 || vn < 0) return fallback;
    const size_t j = static_cast<size_t>(vn) * width + un;
    return ok[j] ? (bearings[i] - bearings[j]).norm() : fallback;
  };
  out->rays.resize(bearings.size());
  constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const size_t i = static_cast<size_t>(v) * width + u;
      PixelRay& ray = out->rays[i];
      if (!ok[i]) {
        ray = {kNaN, kNaN, kNaN, 0.0f};
        continue;
      }
      ray.x = static_cast<float>(bearings[i].x());
      ray.y = static_cast<float>(bearings[i].y());
      ray.z = static_cast<float>(bearings[i].z());
      ray.angle_rad = static_cast<float>(std::max(angle(i, 1, 0, u, v), angle(i, 0, 1, u, v)));
    }
  }
  ComputeTileCones(out.get());
  return out;
}

std::shared_ptr<const PixelRays> CachedPixelRays(const core::CameraModel& camera) {
  static std::mutex mutex;
  static std::deque<std::shared_ptr<const PixelRays>> cache;  // Most recently added last.
  std::lock_guard<std::mutex> lock(mutex);
  for (const auto& entry : cache) {
    if (SameIntrinsics(entry->intrinsics, camera.intrinsics())) return entry;
  }
  std::shared_ptr<const PixelRays> rays = ComputePixelRays(camera);
  cache.push_back(rays);
  if (cache.size() > kCacheEntries) cache.pop_front();
  return rays;
}

}  // namespace exo::sim::internal
