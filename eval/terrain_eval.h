// Terrain accuracy against ground truth, after the Exosense paper's Exp D and Exp E.
//
// Geometry (Exp D): the elevation grid is meshed (core::GridToMesh), N points per square metre of
// mesh surface are sampled uniformly (area-weighted over the triangles, deterministic seed), and
// each sample's error is its point-to-point distance to the nearest ground-truth scan point
// (PointIndex). Reported as mean, 90th percentile and max over all samples and separately over
// samples on near-horizontal and near-vertical faces, since the paper notes that the vertical faces
// (step risers, bridged by the 2.5D grid) dominate the error:
//   near-horizontal: face normal at most `horizontal_max_deg` (default 30) from vertical (+-z);
//   near-vertical:   face normal more than `vertical_min_deg` (default 60) from vertical.
// Faces in between (ramps, smoothed edges) count only in "all". The error floor is set by the scan
// density: for the simulator's 2 cm grid of points on horizontal faces a sample exactly on the
// surface is on average ~0.77 cm from its nearest point (0.38 x spacing; 5 cm on vertical faces).
//
// Traversability (Exp E): a predicted layer (0..1, NaN unknown) is compared cell by cell with
// ground-truth labels (1 traversable, 0 not, NaN no surface), traversable being the positive
// class: a cell is predicted traversable iff t > threshold.
#ifndef EXO_EVAL_TERRAIN_EVAL_H_
#define EXO_EVAL_TERRAIN_EVAL_H_

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/grid_map.h"
#include "core/status.h"
#include "eval/point_index.h"
#include "eval/yaw_alignment.h"

namespace exo::eval {

// Layer of TerrainEvalResult::error_grid: mean distance [m] of the samples in the cell; NaN where
// no sample fell.
inline constexpr char kErrorLayer[] = "error";

struct TerrainEvalOptions {
  double samples_per_m2 = 10000.0;   // Of mesh surface (3D area). Default: 10,000 (paper Exp D).
  uint64_t seed = 1;                 // Sampling. Default: 1.
  double horizontal_max_deg = 30.0;  // Near-horizontal faces. Default: 30 deg.
  double vertical_min_deg = 60.0;    // Near-vertical faces. Default: 60 deg.
  // Samples farther than this from every ground-truth point count as this distance (and in
  // TerrainEvalResult::beyond_search): bounds the search time. Default: 0.5 m.
  double max_distance_m = 0.5;
  // Also fill TerrainEvalResult::error_grid. Sparse: at 10,000 samples per m^2 a 2 cm cell gets
  // 4 samples on average and e^-4 = 2% of the cells none (NaN). Default: no.
  bool error_grid = false;

  // InvalidArgument naming the field for non-positive or non-finite values or
  // horizontal_max_deg > vertical_min_deg.
  Status Validate() const;
};

struct DistanceStats {
  size_t count = 0;
  double mean_m = 0.0;  // 0 when count is 0 (as all below).
  double p90_m = 0.0;   // Linear interpolation between order statistics (numpy's default).
  double max_m = 0.0;
};

// Per-sample distances by face class, kept so that results of several rooms can be pooled.
struct TerrainSamples {
  std::vector<float> all_m, horizontal_m, vertical_m;
  void Append(const TerrainSamples& other);
};

struct TerrainEvalResult {
  DistanceStats all, horizontal, vertical;
  TerrainSamples samples;
  size_t vertices = 0, triangles = 0;
  double mesh_area_m2 = 0.0;
  size_t beyond_search = 0;                 // Samples with no ground-truth point within the limit.
  std::optional<core::GridMap> error_grid;  // Geometry of the input grid, layer kErrorLayer.
};

// Statistics of a set of distances.
DistanceStats SummariseDistances(std::vector<float> distances_m);
// Statistics of pooled samples (e.g. all rooms): SummariseDistances of each class.
TerrainEvalResult SummariseSamples(TerrainSamples samples);

// Exp D on `layer` of `grid` (cells with NaN are unknown; set cells outside a region to NaN to
// restrict it) against `groundtruth`, which must hold the scan in the grid's frame. `crop_m`
// restricts meshing to cells whose centre is in the box. The sample count of a mesh of area A is
// round(samples_per_m2 * A). Fails on invalid options or a missing layer; an empty mesh gives a
// result with count 0.
StatusOr<TerrainEvalResult> EvaluateTerrain(
    const core::GridMap& grid, const std::string& layer, const PointIndex& groundtruth,
    const TerrainEvalOptions& options = {},
    const std::optional<Eigen::AlignedBox2d>& crop_m = std::nullopt);

struct ClassificationAtThreshold {
  double threshold = 0.0;
  // Positive = traversable. Predicted positive iff t > threshold; ground truth positive iff
  // label >= 0.5.
  size_t true_positive = 0, false_positive = 0, false_negative = 0, true_negative = 0;
  double precision = 0.0;  // TP / (TP + FP); 0 when nothing is predicted traversable.
  double recall = 0.0;     // TP / (TP + FN); 0 when nothing is traversable.
  double f_score = 0.0;    // 2 P R / (P + R); 0 when P + R = 0.
};

struct TraversabilityEvalOptions {
  // Default: 0.1, 0.2, ..., 0.9.
  std::vector<double> thresholds = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9};
  Status Validate() const;  // Non-empty, each in [0, 1).
};

struct TraversabilityEvalResult {
  std::vector<ClassificationAtThreshold> thresholds;  // In the options' order.
  size_t evaluated_cells = 0;   // Known prediction on a ground-truth surface, in the region.
  size_t unlabelled_cells = 0;  // Known prediction where ground truth has no surface (NaN/outside).
  size_t groundtruth_surface_cells = 0;  // Ground-truth cells with a label, in the region.
  size_t covered_cells = 0;  // Of those, the ones whose centre falls on a known prediction.
  double coverage = 0.0;     // covered / surface; 0 when there is no surface.
  void Append(const TraversabilityEvalResult& other);  // Pools counts; recomputes the ratios.
};

// Region of interest in the ground-truth frame (x-y [m]); an empty function = everywhere.
using RegionXy = std::function<bool(const Eigen::Vector2d& xy_gt)>;

// Compares `pred_layer` of `prediction` with `gt_layer` of `groundtruth`. T_gt_pred maps the
// prediction's frame to the ground truth's; labels are looked up at each predicted cell's centre
// (x-y only: the z offset does not enter a 2D lookup), so the grids may differ in resolution and
// frame. A predicted cell counts when its centre maps into `region`. Coverage is counted on the
// ground-truth cells (centre in region) looked up in the prediction through the inverse transform.
StatusOr<TraversabilityEvalResult> EvaluateTraversability(
    const core::GridMap& prediction, const std::string& pred_layer,
    const core::GridMap& groundtruth, const std::string& gt_layer, const YawTransform& T_gt_pred,
    const RegionXy& region = {}, const TraversabilityEvalOptions& options = {});

// Per-cell outcome of the classification at one threshold, for error maps (values of
// kOutcomeLayer; traversable is the positive class).
enum class CellOutcome {
  kTrueNegative = 0,
  kFalsePositive = 1,
  kFalseNegative = 2,
  kTruePositive = 3
};
inline constexpr char kOutcomeLayer[] = "outcome";

// A grid of `prediction`'s geometry with the single layer kOutcomeLayer: the CellOutcome (as a
// float) at `threshold` of every cell EvaluateTraversability would count, NaN elsewhere.
// InvalidArgument for a missing layer or a threshold outside [0, 1).
StatusOr<core::GridMap> TraversabilityOutcomeMap(const core::GridMap& prediction,
                                                 const std::string& pred_layer,
                                                 const core::GridMap& groundtruth,
                                                 const std::string& gt_layer,
                                                 const YawTransform& T_gt_pred, double threshold,
                                                 const RegionXy& region = {});

struct Coverage {
  size_t groundtruth_surface_cells = 0;  // Ground-truth cells with a label, centre in the region.
  size_t covered_cells = 0;  // Of those, the ones whose centre is known in some prediction.
  double fraction = 0.0;     // covered / surface; 0 when there is no surface.
};

// The coverage of EvaluateTraversability for the union of several predictions (e.g. all rooms of
// a floor, which may overlap at doors): a ground-truth cell counts once.
Coverage ComputeCoverage(const std::vector<const core::GridMap*>& predictions,
                         const std::string& pred_layer, const core::GridMap& groundtruth,
                         const std::string& gt_layer, const YawTransform& T_gt_pred,
                         const RegionXy& region = {});

}  // namespace exo::eval

#endif  // EXO_EVAL_TERRAIN_EVAL_H_
