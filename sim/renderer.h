// Ray-cast rendering of SceneGeometry through any core::CameraModel (pinhole radial-tangential or
// equidistant fisheye): colour, grey and exact depth, with optional exposure change and motion
// blur. Deterministic: the same inputs give byte-identical images.
#ifndef EXO_SIM_RENDERER_H_
#define EXO_SIM_RENDERER_H_

#include <memory>
#include <optional>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "core/camera_model.h"
#include "core/se3.h"
#include "sim/geometry.h"

namespace exo::sim {

struct RayHit {
  double t_m = 0.0;  // Distance along the (unit) ray.
  Eigen::Vector3d point_world;
  Eigen::Vector3d normal_world;  // Unit, facing the ray origin.
  int box = -1;                  // Index into SceneGeometry::boxes.
};

// Bounding-volume hierarchy over the boxes of one SceneGeometry, built once; thread-safe queries.
class Raycaster {
 public:
  explicit Raycaster(const SceneGeometry& geometry);
  ~Raycaster();
  Raycaster(const Raycaster&) = delete;
  Raycaster& operator=(const Raycaster&) = delete;

  // Nearest hit with t in (min_t, max_t]; `direction` must be unit length. A ray that starts
  // inside a box hits that box's exit face (the normal still faces the origin). Equal distances
  // go to the lower box index, so the result does not depend on the tree.
  std::optional<RayHit> Cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                             double max_t = 1e3, double min_t = 1e-6) const;

  // The renderer's inner loop: the nearest hit as box-frame facts, without building a RayHit.
  struct FaceHit {
    double t_m = 0.0;
    int box = -1;  // Index into SceneGeometry::boxes.
    int axis = 0;  // Box-frame axis of the face's normal (0 x, 1 y, 2 z)...
    int sign = 1;  // ...and its direction, +1 or -1, facing the ray origin.
  };
  // Same result as Cast. `hint_box` (-1 for none) is tested first to bound the search: passing
  // the previous pixel's box makes coherent rays cheaper.
  bool CastFace(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double max_t,
                double min_t, int hint_box, FaceHit* hit) const;

  // Conservative culling for a packet of rays from one apex: appends to `boxes`, in ascending
  // index order, every box that may intersect the convex cone {x : n . (x - apex) >= 0 for each
  // of the `count` normals n}, leaving out the boxes wholly outside one of those half-spaces.
  void BoxesInCone(const Eigen::Vector3d& apex, const Eigen::Vector3d* normals, int count,
                   std::vector<int>* boxes) const;

  const SceneGeometry& geometry() const { return geometry_; }

 private:
  struct Node;
  struct BoxFrame;  // A box's world-to-box rotation, centre and half size, ready for slab tests.
  void Build(int node, int begin, int end);  // Fills nodes_[node] over order_[begin, end).
  bool HitBox(int box, const double origin[3], const double direction[3], double min_t, double* t,
              int* axis, int* sign) const;

  const SceneGeometry& geometry_;  // Not owned; must outlive the Raycaster.
  std::vector<Node> nodes_;
  std::vector<int> order_;        // Box indices in leaf order.
  std::vector<BoxFrame> frames_;  // One per box, by box index.
};

struct RenderOptions {
  double max_range_m = 20.0;  // Rays beyond this find nothing (depth NaN, colour black).
  double exposure = 1.0;      // Multiplies radiance before tone mapping (0.3 dark .. 3 bright).
  // Motion blur: poses spread over the exposure time, rendered and averaged (colour only; depth is
  // from T_world_camera, which should be the middle pose). Empty = no blur.
  std::vector<core::SE3> blur_T_world_camera;
  // Tiles of 16 x 16 pixels are shared among this many threads (the calling one included); the
  // output does not depend on the count. Default: 2 (the machine's cores).
  int threads = 2;
};

struct RenderedView {
  cv::Mat color;    // CV_8UC3 BGR.
  cv::Mat depth_m;  // CV_32FC1: z in the camera frame [m] (depth-image convention); NaN = no hit.
  cv::Mat range_m;  // CV_32FC1: distance along the ray [m]; NaN = no hit.
};

// Renders the view of `camera` at T_world_camera. Pixels whose bearing the camera cannot
// unproject (outside a fisheye's valid angle) are black with NaN depth. Bearings are computed once
// per distinct intrinsics and cached (thread-safe, a few entries), so the first view of a camera
// costs one Unproject per pixel and later views none.
//
// Shading: albedo x the material's pattern (textures.h) at the face's surface coordinates, lit by
// ambient light plus a fixed directional light from above, dimmed mildly with range, times
// `exposure`, then sRGB-encoded to 8 bits. With motion blur, the linear radiance of the blur poses
// is averaged before encoding; depth and range are from T_world_camera (pass the middle pose).
// Materials are read from raycaster.geometry() on every call.
//
// Cost: primary rays skip the BVH walk: per view, each box's slab bounds from the camera centre
// are precomputed and each tile tests only the boxes in its cone (BoxesInCone) that its rays can
// reach, nearest possible first (sim/internal/view_caster.h), with the same hits as Cast. A tile's
// rays are cast first and its patterns looked up after, a run of pixels on one face at a time
// (SurfacePattern::Colors). With N blur poses a pixel costs N casts and shadings (one more cast
// when no blur pose equals T_world_camera).
RenderedView Render(const Raycaster& raycaster, const core::CameraModel& camera,
                    const core::SE3& T_world_camera, const RenderOptions& options = {});

// Grey (CV_8UC1) from a rendered colour image, as a monochrome global-shutter camera sees it.
cv::Mat ToGrey(const cv::Mat& color);

}  // namespace exo::sim

#endif  // EXO_SIM_RENDERER_H_
