#include "sim/internal/view_caster.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace exo::sim::internal {
namespace {

constexpr double kMinT = 1e-6;  // As Raycaster::Cast's default.
constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

ViewCaster::ViewCaster(const Raycaster& raycaster, const core::SE3& T_world_camera,
                       double max_range_m)
    : raycaster_(raycaster),
      R_world_camera_(T_world_camera.RotationMatrix()),
      origin_world_(T_world_camera.translation()),
      max_range_m_(max_range_m) {
  const std::vector<SolidBox>& boxes = raycaster.geometry().boxes;
  boxes_.resize(boxes.size());
  for (size_t b = 0; b < boxes.size(); ++b) {
    const SolidBox& box = boxes[b];
    const Eigen::Matrix3d R_box_camera = box.R_world_box.transpose() * R_world_camera_;
    const Eigen::Vector3d o_box = box.R_world_box.transpose() * (origin_world_ - box.center_m);
    BoxInView& v = boxes_[b];
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) v.m[i][j] = R_box_camera(i, j);
      v.lower[i] = -box.half_size_m[i] - o_box[i];
      v.upper[i] = box.half_size_m[i] - o_box[i];
      v.origin_axes[i] = box.R_world_box.col(i).dot(origin_world_);
    }
    v.min_distance_m = (o_box.cwiseAbs() - box.half_size_m).cwiseMax(0.0).norm();
  }
}

void ViewCaster::TileCandidates(const TileCone& cone, std::vector<Candidate>* candidates) const {
  candidates->clear();
  if (!cone.any_valid) return;
  Eigen::Vector3d normals_world[4];
  for (int k = 0; k < 4; ++k) normals_world[k] = R_world_camera_ * cone.normals[k];
  std::vector<int> boxes;
  raycaster_.BoxesInCone(origin_world_, normals_world, 4, &boxes);
  for (const int b : boxes) {
    const BoxInView& v = boxes_[b];
    // Beyond the distance to the box, a ray must reach each slab the camera is outside of: at
    // least (distance to the slab) / (largest cosine between the slab's inward normal and the
    // tile's bearings). A tile looking along the floor is far from reaching it.
    double min_t = v.min_distance_m;
    bool reachable = true;
    for (int i = 0; i < 3 && reachable; ++i) {
      if (v.lower[i] <= 0.0 && v.upper[i] >= 0.0) continue;  // Inside the slab.
      const double cos_to_axis =
          v.m[i][0] * cone.axis.x() + v.m[i][1] * cone.axis.y() + v.m[i][2] * cone.axis.z();
      const bool plus_side = v.lower[i] > 0.0;  // The slab lies along +axis i from the camera.
      const double max_cos = cone.MaxCosine(plus_side ? cos_to_axis : -cos_to_axis);
      reachable = max_cos > 0.0;
      min_t = std::max(min_t, (plus_side ? v.lower[i] : -v.upper[i]) / max_cos);
    }
    // Relative slack for the float bearings' rounding (not quite unit, not quite in the cone).
    min_t *= 1.0 - 1e-6;
    if (reachable && min_t <= max_range_m_) candidates->push_back({b, min_t});
  }
  std::sort(candidates->begin(), candidates->end(), [](const Candidate& a, const Candidate& b) {
    return a.min_t_m < b.min_t_m || (a.min_t_m == b.min_t_m && a.box < b.box);
  });
}

// Inlined into Cast, its only caller, which runs per pixel.
[[gnu::always_inline]] inline bool ViewCaster::HitBox(int box, const Eigen::Vector3d& bearing_cam,
                                                      double best_t, Crossing* crossing) const {
  const BoxInView& v = boxes_[box];
  double* db = crossing->direction_axes;
  double t_near = -kInf, t_far = kInf;
  int near_axis = 0, far_axis = 0;
  // A ray outside a slab and moving away from it gets a negative t_far, so no hit; TileCandidates
  // has already left out the boxes that no ray of the tile moves towards.
  for (int i = 0; i < 3; ++i) {
    db[i] = v.m[i][0] * bearing_cam.x() + v.m[i][1] * bearing_cam.y() + v.m[i][2] * bearing_cam.z();
    if (db[i] == 0.0) {  // Parallel: inside the slab throughout, or never.
      if (v.lower[i] > 0.0 || v.upper[i] < 0.0) return false;
      continue;
    }
    const double inv = 1.0 / db[i];
    double a = v.lower[i] * inv;
    double b = v.upper[i] * inv;
    if (a > b) std::swap(a, b);
    if (a > t_near) t_near = a, near_axis = i;
    if (b < t_far) t_far = b, far_axis = i;
    if (t_near > best_t) return false;  // Enters after the best hit so far.
  }
  if (!(t_near <= t_far)) return false;
  // As Raycaster: the first face crossed after min_t, its normal against the ray.
  if (t_near > kMinT) {
    crossing->t_m = t_near, crossing->axis = near_axis;
  } else if (t_far > kMinT) {
    crossing->t_m = t_far, crossing->axis = far_axis;
  } else {
    return false;
  }
  return true;
}

bool ViewCaster::Cast(const Eigen::Vector3d& bearing_cam, const std::vector<Candidate>& candidates,
                      int hint_box, ViewHit* hit) const {
  // The best crossing so far and a scratch one; each test writes the scratch and swaps on a win.
  Crossing crossings[2];
  Crossing* best = &crossings[0];
  Crossing* next = &crossings[1];
  best->t_m = max_range_m_;
  int best_box = -1;
  const auto consider = [&](int b) {
    if (!HitBox(b, bearing_cam, best->t_m, next)) return;
    const double t = next->t_m;
    if (best_box < 0 ? t <= best->t_m : (t < best->t_m || (t == best->t_m && b < best_box))) {
      std::swap(best, next);
      best_box = b;
    }
  };
  if (hint_box >= 0) consider(hint_box);
  for (const Candidate& c : candidates) {
    if (c.min_t_m > best->t_m) break;  // Sorted: no later box can be nearer.
    if (c.box != hint_box) consider(c.box);
  }
  if (best_box < 0) return false;
  const double* db = best->direction_axes;
  hit->face.t_m = best->t_m;
  hit->face.box = best_box;
  hit->face.axis = best->axis;
  hit->face.sign = db[best->axis] > 0.0 ? -1 : 1;
  const BoxInView& v = boxes_[best_box];
  for (int i = 0; i < 3; ++i) hit->p_axes[i] = v.origin_axes[i] + best->t_m * db[i];
  hit->cos_incidence = std::abs(db[best->axis]);
  return true;
}

}  // namespace exo::sim::internal
