#include "sim/internal/shading.h"

#include <cmath>

namespace exo::sim::internal {
namespace {

// Ambient plus a directional light from above: a ceiling light, slightly off vertical so that the
// four wall orientations differ. Floors get ~1, ceilings and walls facing away 0.5.
constexpr float kAmbient = 0.5f;
constexpr float kDiffuse = 0.5f;

}  // namespace

std::vector<FaceLook> FaceLooks(const SceneGeometry& geometry) {
  static const Material kDefaultMaterial;
  const Eigen::Vector3d to_light = Eigen::Vector3d(0.3, 0.2, 1.0).normalized();
  std::vector<FaceLook> looks(6 * geometry.boxes.size());
  for (size_t b = 0; b < geometry.boxes.size(); ++b) {
    const SolidBox& box = geometry.boxes[b];
    const Material& material =
        box.material >= 0 && box.material < static_cast<int>(geometry.materials.size())
            ? geometry.materials[box.material]
            : kDefaultMaterial;
    for (int face = 0; face < 6; ++face) {
      const int axis = face / 2, sign = face % 2 == 1 ? 1 : -1;
      const double n_dot_l = sign * box.R_world_box.col(axis).dot(to_light);
      // The face's plane, along the box axis, in the coordinates FaceCoordinates uses (measured
      // from the world origin): coplanar faces continue each other's pattern, and parallel faces
      // of one material on different planes (the two end walls of a room, a wall and the one
      // behind it in the next room) do not repeat it. Repeating it made the relocaliser place
      // a camera 5 m from where it was, facing a copy of the wall it saw (BENCHMARKS.md,
      // issue 7).
      const double plane_m =
          box.R_world_box.col(axis).dot(box.center_m) + sign * box.half_size_m[axis];
      const auto plane_cm = static_cast<int32_t>(std::lround(plane_m * 100.0));
      const uint32_t face_seed =
          static_cast<uint32_t>(face) + 0x9e3779b9u * static_cast<uint32_t>(plane_cm);
      looks[6 * b + face].pattern = SurfacePattern(material, face_seed);
      looks[6 * b + face].light = kAmbient + kDiffuse * static_cast<float>(std::max(0.0, n_dot_l));
    }
  }
  return looks;
}

SrgbTable::SrgbTable() {
  for (int i = 0; i < kSize; ++i) {
    const double x = static_cast<double>(i) / (kSize - 1);
    const double y = x <= 0.0031308 ? 12.92 * x : 1.055 * std::pow(x, 1.0 / 2.4) - 0.055;
    table_[i] = static_cast<uint8_t>(std::lround(std::clamp(y, 0.0, 1.0) * 255.0));
  }
}

const SrgbTable& Srgb() {
  static const SrgbTable table;
  return table;
}

}  // namespace exo::sim::internal
