// Primary rays of one view, for the renderer: every ray starts at the camera centre, so what a
// box's slab test needs from the origin is computed once per view, and each tile of pixels tests
// only the boxes inside its cone (found through the Raycaster's BVH) that its rays can reach,
// nearest possible first.
#ifndef EXO_SIM_INTERNAL_VIEW_CASTER_H_
#define EXO_SIM_INTERNAL_VIEW_CASTER_H_

#include <vector>

#include <Eigen/Core>

#include "core/se3.h"
#include "sim/internal/pixel_rays.h"
#include "sim/renderer.h"

namespace exo::sim::internal {

// A hit with what shading needs, in the hit box's frame.
struct ViewHit {
  Raycaster::FaceHit face;
  Eigen::Vector3d p_axes;  // The hit point along the box's axes from the world origin,
                           // R_world_box^T p_world (textures.h's FaceCoordinates input).
  double cos_incidence;    // |cos| of the angle between the ray and the face normal.
};

class ViewCaster {
 public:
  // Rays beyond max_range_m find nothing. `raycaster` must outlive this.
  ViewCaster(const Raycaster& raycaster, const core::SE3& T_world_camera, double max_range_m);

  // A box that rays of a tile may hit, and a lower bound of the distance along any of them to
  // its first face crossing [m].
  struct Candidate {
    int box;
    double min_t_m;
  };
  // Replaces `candidates` by the boxes the tile's rays may hit, by increasing min_t_m (then
  // index).
  void TileCandidates(const TileCone& cone, std::vector<Candidate>* candidates) const;

  // Nearest hit of the ray along `bearing_cam` (unit, camera frame) among `candidates` (from
  // TileCandidates of a cone holding the bearing), testing `hint_box` first if it is >= 0.
  // The same hit as Raycaster::CastFace with min_t = 1e-6, up to rounding of the last bits of t.
  bool Cast(const Eigen::Vector3d& bearing_cam, const std::vector<Candidate>& candidates,
            int hint_box, ViewHit* hit) const;

  const Eigen::Vector3d& origin_world() const { return origin_world_; }
  const Eigen::Matrix3d& R_world_camera() const { return R_world_camera_; }

 private:
  // A box seen from the camera centre: rows of R_box_camera = R_world_box^T R_world_camera, and
  // the slab bounds -h - o_box and h - o_box with o_box the camera centre in the box frame.
  struct BoxInView {
    double m[3][3];
    double lower[3];
    double upper[3];
    double origin_axes[3];  // R_world_box^T * camera centre.
    double min_distance_m;  // From the camera centre to the box; 0 inside.
  };
  // A ray's first face crossing of a box after min_t.
  struct Crossing {
    double t_m;
    int axis;
    double direction_axes[3];  // The ray's direction in the box frame (R_box_camera bearing).
  };
  // The box's crossing, or false; also false when it cannot be nearer than best_t (a tie still
  // can, for the lower-index rule).
  bool HitBox(int box, const Eigen::Vector3d& bearing_cam, double best_t, Crossing* crossing) const;

  const Raycaster& raycaster_;
  Eigen::Matrix3d R_world_camera_;
  Eigen::Vector3d origin_world_;
  double max_range_m_;
  std::vector<BoxInView> boxes_;
};

}  // namespace exo::sim::internal

#endif  // EXO_SIM_INTERNAL_VIEW_CASTER_H_
