// Procedural surface patterns of sim::Material (geometry.h): colour as a function of 2D surface
// coordinates in metres, so texture density is physical. Deterministic in the material's seed;
// pure functions, thread-safe.
#ifndef EXO_SIM_TEXTURES_H_
#define EXO_SIM_TEXTURES_H_

#include <cstdint>
#include <span>

#include <Eigen/Core>

#include "sim/geometry.h"

namespace exo::sim {

// Surface coordinates [m] of a point on a box face whose outward normal is box axis `axis`
// (0 x, 1 y, 2 z). `p_axes_m` is the point along the box's axes measured from the world origin,
// R_world_box^T * p_world, so coplanar boxes of one orientation continue each other's pattern.
// Axis 0 gives (y, z), 1 gives (x, z), 2 gives (x, y): v runs up the walls of upright boxes and
// floors use world (x, y).
inline Eigen::Vector2d FaceCoordinates(const Eigen::Vector3d& p_axes_m, int axis) {
  return axis == 0 ? Eigen::Vector2d(p_axes_m.y(), p_axes_m.z())
                   : Eigen::Vector2d(p_axes_m.x(), axis == 1 ? p_axes_m.z() : p_axes_m.y());
}

// A point of a face to colour: surface coordinates [m] and 1 / footprint [1/m] (0 for no
// footprint).
struct SurfaceSample {
  double u_m = 0.0;
  double v_m = 0.0;
  double inv_footprint = 0.0;
};

// A material's pattern on one face, with what does not depend on the point precomputed (seeds,
// inverse scale, noise offsets): the renderer builds one per box face and view. Copyable;
// the Color functions are const and thread-safe.
class SurfacePattern {
 public:
  explicit SurfacePattern(const Material& material = {}, uint32_t face_seed = 0);
  // SurfaceColor(material, u_m, v_m, face_seed, footprint_m), see below.
  Eigen::Vector3f Color(double u_m, double v_m, double footprint_m = 0.0) const;
  // The same with 1 / footprint_m given [1/m] (0 for no footprint): saves the renderer a division.
  Eigen::Vector3f ColorWithInverseFootprint(double u_m, double v_m, double inv_footprint) const;
  // ColorWithInverseFootprint of every sample, into colors[i] (as many as samples): the same
  // values, cheaper for a run of nearby samples (a row of pixels on the face), whose per-cell
  // values (tile shades, plank and poster draws) are computed once per cell of the run.
  void Colors(std::span<const SurfaceSample> samples, Eigen::Vector3f* colors) const;

  struct Lookup;  // One Color() call's view of the pattern; defined in textures.cc.

 private:
  Eigen::Vector3f albedo_rgb_;
  Pattern pattern_;
  float contrast_;  // Clamped to [0, 1].
  uint32_t seed_;   // Mixed from the material's seed and face_seed.
  double scale_m_, inv_scale_;
};

// Linear RGB reflectance (nominally 0..1, patterns may exceed 1 a little) of `material` at
// surface coordinates (u_m, v_m) [m]:
//  - kNoise: albedo x multi-octave value noise, main blob size pattern_scale_m, with sharp-edged
//    dark and light flecks about pattern_scale_m / 8 across (stucco, terrazzo, carpet).
//  - kTiles: square tiles of side pattern_scale_m, each its own shade, separated by dark grout.
//  - kPlanks: planks pattern_scale_m wide and 5x as long along u, staggered, with grain, knots
//    and seams.
//  - kPosters: a kNoise background with scattered framed rectangles of other colours, about
//    pattern_scale_m to 2x that in size.
//  - kChecker: squares of side pattern_scale_m with edges at multiples of it; albedo and
//    albedo x (1 - contrast).
// `contrast` scales the pattern's amplitude (0 = flat albedo). `face_seed` decorrelates the faces
// that share a material (0 for none; kChecker ignores it). `footprint_m` is the size of one pixel
// on the surface [m]: detail finer than about two footprints is replaced by its mean and edges
// are blended over one footprint (prefiltering against aliasing, and cheaper); 0 = all detail.
Eigen::Vector3f SurfaceColor(const Material& material, double u_m, double v_m,
                             uint32_t face_seed = 0, double footprint_m = 0.0);

// Smoothly interpolated lattice noise in [0, 1) with unit lattice spacing, deterministic in seed.
float ValueNoise(uint32_t seed, double x, double y);

// Sum of `octaves` (1..4) ValueNoise octaves (frequency x2, amplitude x0.5, lattice shifted 0.37
// each), with mean 0.5 and a spread of about 0.1. Octaves from index `detail` on are replaced by
// their mean (a fractional `detail` fades the last one): the prefiltered noise of a distant
// surface. Aperiodic: no two places or seeds give the same pattern.
float FractalNoise(uint32_t seed, double x, double y, int octaves, double detail);

}  // namespace exo::sim

#endif  // EXO_SIM_TEXTURES_H_
