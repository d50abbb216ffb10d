#include "eval/terrain_eval.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "core/grid_mesh.h"

namespace exo::eval {
namespace {

bool Positive(double v) { return std::isfinite(v) && v > 0; }

// Uniform double in [0, 1) from the top 53 bits: the same sequence on every standard library.
class UnitRandom {
 public:
  explicit UnitRandom(uint64_t seed) : state_(seed) {}
  double Next() { return static_cast<double>(SplitMix() >> 11) * 0x1.0p-53; }

 private:
  uint64_t SplitMix() {  // Steele et al.'s splitmix64.
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  uint64_t state_;
};

void Ratios(ClassificationAtThreshold* c) {
  const double tp = static_cast<double>(c->true_positive);
  c->precision = c->true_positive + c->false_positive > 0
                     ? tp / static_cast<double>(c->true_positive + c->false_positive)
                     : 0.0;
  c->recall = c->true_positive + c->false_negative > 0
                  ? tp / static_cast<double>(c->true_positive + c->false_negative)
                  : 0.0;
  c->f_score = c->precision + c->recall > 0
                   ? 2 * c->precision * c->recall / (c->precision + c->recall)
                   : 0.0;
}

}  // namespace

Status TerrainEvalOptions::Validate() const {
  if (!Positive(samples_per_m2)) return InvalidArgumentError("samples_per_m2 must be > 0");
  if (!Positive(max_distance_m)) return InvalidArgumentError("max_distance_m must be > 0");
  if (!(horizontal_max_deg >= 0 && horizontal_max_deg <= 90)) {
    return InvalidArgumentError("horizontal_max_deg must be in [0, 90]");
  }
  if (!(vertical_min_deg >= 0 && vertical_min_deg <= 90)) {
    return InvalidArgumentError("vertical_min_deg must be in [0, 90]");
  }
  if (horizontal_max_deg > vertical_min_deg) {
    return InvalidArgumentError("horizontal_max_deg must not exceed vertical_min_deg");
  }
  return Status::Ok();
}

Status TraversabilityEvalOptions::Validate() const {
  if (thresholds.empty()) return InvalidArgumentError("thresholds must not be empty");
  for (double t : thresholds) {
    if (!(t >= 0 && t < 1)) {
      return InvalidArgumentError("thresholds must be in [0, 1), got " + std::to_string(t));
    }
  }
  return Status::Ok();
}

void TerrainSamples::Append(const TerrainSamples& other) {
  all_m.insert(all_m.end(), other.all_m.begin(), other.all_m.end());
  horizontal_m.insert(horizontal_m.end(), other.horizontal_m.begin(), other.horizontal_m.end());
  vertical_m.insert(vertical_m.end(), other.vertical_m.begin(), other.vertical_m.end());
}

DistanceStats SummariseDistances(std::vector<float> distances_m) {
  DistanceStats stats;
  stats.count = distances_m.size();
  if (distances_m.empty()) return stats;
  std::sort(distances_m.begin(), distances_m.end());
  double sum = 0;
  for (float d : distances_m) sum += d;
  stats.mean_m = sum / static_cast<double>(distances_m.size());
  stats.max_m = distances_m.back();
  const double rank = 0.9 * static_cast<double>(distances_m.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(rank));
  const size_t hi = std::min(lo + 1, distances_m.size() - 1);
  stats.p90_m = distances_m[lo] + (rank - static_cast<double>(lo)) *
                                      (static_cast<double>(distances_m[hi]) - distances_m[lo]);
  return stats;
}

TerrainEvalResult SummariseSamples(TerrainSamples samples) {
  TerrainEvalResult result;
  result.all = SummariseDistances(samples.all_m);
  result.horizontal = SummariseDistances(samples.horizontal_m);
  result.vertical = SummariseDistances(samples.vertical_m);
  result.samples = std::move(samples);
  return result;
}

StatusOr<TerrainEvalResult> EvaluateTerrain(const core::GridMap& grid, const std::string& layer,
                                            const PointIndex& groundtruth,
                                            const TerrainEvalOptions& options,
                                            const std::optional<Eigen::AlignedBox2d>& crop_m) {
  EXO_RETURN_IF_ERROR(options.Validate());
  if (!grid.HasLayer(layer)) {
    return InvalidArgumentError("terrain evaluation: the grid has no layer '" + layer + "'");
  }
  const core::TriangleMesh mesh = core::GridToMesh(grid, layer, crop_m);

  // Area and class of each triangle; cumulative areas for area-weighted sampling.
  enum FaceClass : uint8_t { kHorizontal, kVertical, kOblique };
  const double cos_horizontal = std::cos(options.horizontal_max_deg * std::numbers::pi / 180);
  const double cos_vertical = std::cos(options.vertical_min_deg * std::numbers::pi / 180);
  std::vector<double> cumulative_area;
  std::vector<FaceClass> face_class;
  cumulative_area.reserve(mesh.triangles.size());
  face_class.reserve(mesh.triangles.size());
  double area = 0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const Eigen::Vector3d a = mesh.vertices[t.x()].cast<double>();
    const Eigen::Vector3d n =
        (mesh.vertices[t.y()].cast<double>() - a).cross(mesh.vertices[t.z()].cast<double>() - a);
    const double twice_area = n.norm();
    area += 0.5 * twice_area;
    cumulative_area.push_back(area);
    const double cos_from_vertical = twice_area > 0 ? std::abs(n.z()) / twice_area : 1.0;
    face_class.push_back(cos_from_vertical >= cos_horizontal ? kHorizontal
                         : cos_from_vertical < cos_vertical  ? kVertical
                                                             : kOblique);
  }

  TerrainEvalResult result;
  const size_t count = static_cast<size_t>(std::llround(options.samples_per_m2 * area));
  core::GridMap::Layer error_sum, error_count;
  if (options.error_grid) {
    error_sum = core::GridMap::Layer::Zero(grid.size_x(), grid.size_y());
    error_count = core::GridMap::Layer::Zero(grid.size_x(), grid.size_y());
  }
  TerrainSamples samples;
  samples.all_m.reserve(count);
  size_t beyond = 0;
  UnitRandom random(options.seed);
  for (size_t k = 0; k < count && area > 0; ++k) {
    const double pick = random.Next() * area;
    const size_t f =
        std::min<size_t>(std::upper_bound(cumulative_area.begin(), cumulative_area.end(), pick) -
                             cumulative_area.begin(),
                         mesh.triangles.size() - 1);
    // Uniform on the triangle: barycentric (1 - sqrt(u), sqrt(u) (1 - v), sqrt(u) v).
    const double su = std::sqrt(random.Next()), v = random.Next();
    const Eigen::Vector3i& t = mesh.triangles[f];
    const Eigen::Vector3f p = static_cast<float>(1 - su) * mesh.vertices[t.x()] +
                              static_cast<float>(su * (1 - v)) * mesh.vertices[t.y()] +
                              static_cast<float>(su * v) * mesh.vertices[t.z()];
    double d = groundtruth.NearestDistance(p, options.max_distance_m);
    if (!std::isfinite(d)) {
      d = options.max_distance_m;
      ++beyond;
    }
    const float df = static_cast<float>(d);
    samples.all_m.push_back(df);
    if (face_class[f] == kHorizontal) samples.horizontal_m.push_back(df);
    if (face_class[f] == kVertical) samples.vertical_m.push_back(df);
    if (options.error_grid) {
      if (const auto cell = grid.CellAt(p.head<2>().cast<double>())) {
        error_sum(cell->x(), cell->y()) += df;
        error_count(cell->x(), cell->y()) += 1;
      }
    }
  }
  result = SummariseSamples(std::move(samples));
  result.vertices = mesh.vertices.size();
  result.triangles = mesh.triangles.size();
  result.mesh_area_m2 = area;
  result.beyond_search = beyond;
  if (options.error_grid) {
    core::GridMap errors(grid.resolution_m(), grid.size_x(), grid.size_y(), grid.origin_m());
    const float nan = std::numeric_limits<float>::quiet_NaN();
    EXO_RETURN_IF_ERROR(errors.SetLayer(
        kErrorLayer,
        (error_count.array() > 0).select(error_sum.array() / error_count.array(), nan)));
    result.error_grid = std::move(errors);
  }
  return result;
}

void TraversabilityEvalResult::Append(const TraversabilityEvalResult& other) {
  if (thresholds.empty()) {
    thresholds = other.thresholds;
  } else {
    for (size_t k = 0; k < thresholds.size() && k < other.thresholds.size(); ++k) {
      ClassificationAtThreshold& c = thresholds[k];
      const ClassificationAtThreshold& o = other.thresholds[k];
      c.true_positive += o.true_positive;
      c.false_positive += o.false_positive;
      c.false_negative += o.false_negative;
      c.true_negative += o.true_negative;
      Ratios(&c);
    }
  }
  evaluated_cells += other.evaluated_cells;
  unlabelled_cells += other.unlabelled_cells;
  groundtruth_surface_cells += other.groundtruth_surface_cells;
  covered_cells += other.covered_cells;
  coverage = groundtruth_surface_cells > 0 ? static_cast<double>(covered_cells) /
                                                 static_cast<double>(groundtruth_surface_cells)
                                           : 0.0;
}

namespace {

Status CheckLayers(const core::GridMap& prediction, const std::string& pred_layer,
                   const core::GridMap& groundtruth, const std::string& gt_layer) {
  if (!prediction.HasLayer(pred_layer)) {
    return InvalidArgumentError("traversability evaluation: the prediction has no layer '" +
                                pred_layer + "'");
  }
  if (!groundtruth.HasLayer(gt_layer)) {
    return InvalidArgumentError("traversability evaluation: the ground truth has no layer '" +
                                gt_layer + "'");
  }
  return Status::Ok();
}

// Calls labelled(i, j, t, traversable) for every known predicted cell in the region with a
// ground-truth label at its centre, and unlabelled() for the known ones without.
template <typename Labelled, typename Unlabelled>
void ForEachPredictedCell(const core::GridMap& prediction, const std::string& pred_layer,
                          const core::GridMap& groundtruth, const std::string& gt_layer,
                          const YawTransform& T_gt_pred, const RegionXy& region,
                          Labelled&& labelled, Unlabelled&& unlabelled) {
  const core::GridMap::Layer& pred = prediction.layer(pred_layer);
  for (int i = 0; i < prediction.size_x(); ++i) {
    for (int j = 0; j < prediction.size_y(); ++j) {
      const float t = pred(i, j);
      if (!std::isfinite(t)) continue;
      const Eigen::Vector2d xy_gt = T_gt_pred.ApplyXy(prediction.CellCenter({i, j}));
      if (region && !region(xy_gt)) continue;
      const float label = groundtruth.ValueAt(gt_layer, xy_gt);
      if (std::isfinite(label)) {
        labelled(i, j, t, label >= 0.5f);
      } else {
        unlabelled();
      }
    }
  }
}

}  // namespace

StatusOr<TraversabilityEvalResult> EvaluateTraversability(
    const core::GridMap& prediction, const std::string& pred_layer,
    const core::GridMap& groundtruth, const std::string& gt_layer, const YawTransform& T_gt_pred,
    const RegionXy& region, const TraversabilityEvalOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_RETURN_IF_ERROR(CheckLayers(prediction, pred_layer, groundtruth, gt_layer));
  TraversabilityEvalResult result;
  for (double t : options.thresholds) result.thresholds.push_back({.threshold = t});
  ForEachPredictedCell(
      prediction, pred_layer, groundtruth, gt_layer, T_gt_pred, region,
      [&](int, int, float t, bool traversable) {
        ++result.evaluated_cells;
        for (ClassificationAtThreshold& c : result.thresholds) {
          const bool predicted = t > c.threshold;
          if (predicted && traversable) ++c.true_positive;
          if (predicted && !traversable) ++c.false_positive;
          if (!predicted && traversable) ++c.false_negative;
          if (!predicted && !traversable) ++c.true_negative;
        }
      },
      [&] { ++result.unlabelled_cells; });
  for (ClassificationAtThreshold& c : result.thresholds) Ratios(&c);

  const Coverage coverage =
      ComputeCoverage({&prediction}, pred_layer, groundtruth, gt_layer, T_gt_pred, region);
  result.groundtruth_surface_cells = coverage.groundtruth_surface_cells;
  result.covered_cells = coverage.covered_cells;
  result.coverage = coverage.fraction;
  return result;
}

StatusOr<core::GridMap> TraversabilityOutcomeMap(const core::GridMap& prediction,
                                                 const std::string& pred_layer,
                                                 const core::GridMap& groundtruth,
                                                 const std::string& gt_layer,
                                                 const YawTransform& T_gt_pred, double threshold,
                                                 const RegionXy& region) {
  EXO_RETURN_IF_ERROR(TraversabilityEvalOptions{.thresholds = {threshold}}.Validate());
  EXO_RETURN_IF_ERROR(CheckLayers(prediction, pred_layer, groundtruth, gt_layer));
  core::GridMap outcome(prediction.resolution_m(), prediction.size_x(), prediction.size_y(),
                        prediction.origin_m());
  outcome.AddLayer(kOutcomeLayer);
  core::GridMap::Layer& out = outcome.layer(kOutcomeLayer);
  ForEachPredictedCell(
      prediction, pred_layer, groundtruth, gt_layer, T_gt_pred, region,
      [&](int i, int j, float t, bool traversable) {
        const bool predicted = t > threshold;
        const CellOutcome o =
            predicted ? (traversable ? CellOutcome::kTruePositive : CellOutcome::kFalsePositive)
                      : (traversable ? CellOutcome::kFalseNegative : CellOutcome::kTrueNegative);
        out(i, j) = static_cast<float>(o);
      },
      [] {});
  return outcome;
}

Coverage ComputeCoverage(const std::vector<const core::GridMap*>& predictions,
                         const std::string& pred_layer, const core::GridMap& groundtruth,
                         const std::string& gt_layer, const YawTransform& T_gt_pred,
                         const RegionXy& region) {
  Coverage coverage;
  if (!groundtruth.HasLayer(gt_layer)) return coverage;
  const YawTransform T_pred_gt = T_gt_pred.Inverse();
  const core::GridMap::Layer& labels = groundtruth.layer(gt_layer);
  for (int i = 0; i < groundtruth.size_x(); ++i) {
    for (int j = 0; j < groundtruth.size_y(); ++j) {
      if (!std::isfinite(labels(i, j))) continue;
      const Eigen::Vector2d xy_gt = groundtruth.CellCenter({i, j});
      if (region && !region(xy_gt)) continue;
      ++coverage.groundtruth_surface_cells;
      const Eigen::Vector2d xy_pred = T_pred_gt.ApplyXy(xy_gt);
      for (const core::GridMap* prediction : predictions) {
        if (prediction->HasLayer(pred_layer) &&
            std::isfinite(prediction->ValueAt(pred_layer, xy_pred))) {
          ++coverage.covered_cells;
          break;
        }
      }
    }
  }
  coverage.fraction = coverage.groundtruth_surface_cells > 0
                          ? static_cast<double>(coverage.covered_cells) /
                                static_cast<double>(coverage.groundtruth_surface_cells)
                          : 0.0;
  return coverage;
}

}  // namespace exo::eval
