// Per-cell traversability of an elevation grid (paper III-E, eq. 2-3) and the surface-normals
// baseline it is compared with (Exp E).
//
// Step-height method:
//   h_max(i) = max |h_j - h_i| over known cells j within radius s* of cell i     (eq. 2)
// scored in one of two ways:
//   kProbability (ours, the default): t_i = Phi((h* - h_max(i)) / sigma), the probability that the
//       largest step within a stride is one the patient can take, given a height uncertainty
//       sigma of the map (default 1 cm, the measured p90 terrain error on treads). t = 0.5 exactly
//       where h_max = h*, so any threshold separates "can step" from "cannot" within a few sigma.
//   kMargin (the paper's eq. 3): t_i = 1 - min(h_max(i) / h*, 1), the remaining margin. A
//       threshold tau then asks whether the patient could step with a step height of only
//       (1 - tau) h*: a tread beside a 16 cm riser scores 0.2 for h* = 20 cm and is called
//       untraversable at every threshold above 0.2, though the patient can climb it.
// s* (stride) and h* (step height) are per-patient query parameters, never constants.
// Normals baseline (after Wermelinger et al. 2016's slope term): the normal of a plane fitted to
// the known cells within `normal_radius_m`, t_i = 1 - min(slope_i / critical_slope, 1).
// Both give NaN where the cell's height is unknown; unknown neighbours are ignored, except by the
// step-height method when the grid has free-space bounds (layer kHeightBound): a cell more than
// `shadow_margin_m` above the bound of an unknown cell within s* stands beside a drop whose depth
// was never seen (the floor in the shadow of a platform's edge), and scores 0; its kStepHeight
// is then the drop's lower bound.
#ifndef EXO_PIPELINE_TERRAIN_TRAVERSABILITY_H_
#define EXO_PIPELINE_TERRAIN_TRAVERSABILITY_H_

#include <string>

#include "core/grid_map.h"
#include "core/status.h"

namespace exo::pipeline::terrain {

inline constexpr char kElevation[] = "elevation";  // Height [m]; NaN = unknown.
inline constexpr char kVariance[] = "variance";    // Height variance [m^2].
// Where the height is unknown: an upper bound on it [m], the lowest height at which a depth ray
// crossed the cell without hitting anything (the floor in the shadow beyond a drop lies lower).
inline constexpr char kHeightBound[] = "height_bound";
inline constexpr char kTraversability[] = "traversability";  // 0 (no) .. 1 (yes); NaN unknown.
inline constexpr char kStepHeight[] = "step_height";         // h_max of eq. 2 [m].

enum class StepScore { kProbability, kMargin };

struct StepTraversabilityOptions {
  double stride_m = 0.20;       // s*: radius of the neighbourhood [m]. Paper default 0.20 m.
  double step_height_m = 0.20;  // h*: nominal step height [m]. Paper default 0.20 m.
  StepScore score = StepScore::kProbability;
  double height_sigma_m = 0.01;  // sigma of kProbability [m], in (0, 1]. Default 1 cm.
  // Margin of the shadow rule [m], >= 0. Default 2 cm (lab-stairs: F 0.957 at 2 cm, 0.943 at
  // 5 cm, 0.929 at 10 cm in a first, cruder form of the rule).
  double shadow_margin_m = 0.02;
  Status Validate() const;
};

// "probability" / "margin", and back (InvalidArgument naming the accepted names).
const char* StepScoreName(StepScore score);
StatusOr<StepScore> ParseStepScore(const std::string& name);

struct NormalsTraversabilityOptions {
  double normal_radius_m = 0.05;   // Plane-fit radius [m].
  double critical_slope_deg = 30;  // Slope at which t reaches 0 [deg].
  int min_cells = 5;               // Known cells needed for a plane fit; else NaN.
  Status Validate() const;
};

// Returns a grid of the same geometry with layers kTraversability and kStepHeight, computed from
// `layer` of `grid` (which must exist). Fails on invalid options or a missing layer.
StatusOr<core::GridMap> StepTraversability(const core::GridMap& grid,
                                           const StepTraversabilityOptions& options = {},
                                           const std::string& layer = kElevation);

// Returns a grid of the same geometry with layer kTraversability from the normals baseline.
StatusOr<core::GridMap> NormalsTraversability(const core::GridMap& grid,
                                              const NormalsTraversabilityOptions& options = {},
                                              const std::string& layer = kElevation);

}  // namespace exo::pipeline::terrain

#endif  // EXO_PIPELINE_TERRAIN_TRAVERSABILITY_H_
