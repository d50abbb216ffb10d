// The renderer's shading model: per box face a pattern (textures.h) and a light level (ambient
// plus a fixed directional light from above), a mild fall-off with range, and 8-bit sRGB encoding.
#ifndef EXO_SIM_INTERNAL_SHADING_H_
#define EXO_SIM_INTERNAL_SHADING_H_

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "sim/geometry.h"
#include "sim/internal/view_caster.h"
#include "sim/textures.h"

namespace exo::sim::internal {

// Range fall-off 1 / (1 + k t^2), like a lamp beside the camera: rooms are not flat.
inline constexpr float kFalloffPerM2 = 0.03f;

// How one box face looks: its pattern and its light level.
struct FaceLook {
  SurfacePattern pattern;
  float light = 0.0f;
};

// Six per box, indexed by FaceIndex, from the geometry's current materials (a box with an
// out-of-range material index gets the default Material).
std::vector<FaceLook> FaceLooks(const SceneGeometry& geometry);

// 6 * box + 2 * axis + (sign > 0).
inline int FaceIndex(const Raycaster::FaceHit& face) {
  return 6 * face.box + 2 * face.axis + (face.sign > 0 ? 1 : 0);
}

// A hit's reflected linear radiance (before exposure) is the colour of its face's pattern at
// PatternSample times LightFactor; the two are apart so that the renderer can look up the colours
// of many pixels on one face at once (SurfacePattern::Colors).

// Where the pattern is looked up for a hit of a ray whose pixel spans pixel_angle_rad.
inline SurfaceSample PatternSample(const ViewHit& hit, float pixel_angle_rad) {
  const Eigen::Vector2d uv = FaceCoordinates(hit.p_axes, hit.face.axis);
  // The pixel's footprint on the face: range x angular size / cos(incidence), grazing capped.
  const double inv_footprint = std::max(hit.cos_incidence, 0.2) / (hit.face.t_m * pixel_angle_rad);
  return {uv.x(), uv.y(), inv_footprint};
}

// Radiance per unit of pattern colour of a hit on the face at range t_m.
inline float LightFactor(const FaceLook& look, double t_m) {
  const auto t = static_cast<float>(t_m);
  return look.light / (1.0f + kFalloffPerM2 * t * t);
}

// 8-bit sRGB encoding of linear radiance in [0, 1] (clipped), tabulated finely enough that
// neighbouring entries differ by less than one output level.
class SrgbTable {
 public:
  static constexpr int kSize = 4096;
  SrgbTable();
  uint8_t operator()(float linear) const {
    const float x = std::clamp(linear, 0.0f, 1.0f) * (kSize - 1) + 0.5f;
    return table_[static_cast<int>(x)];
  }

 private:
  std::array<uint8_t, kSize> table_;
};

const SrgbTable& Srgb();  // Built on first use; thread-safe.

}  // namespace exo::sim::internal

#endif  // EXO_SIM_INTERNAL_SHADING_H_
