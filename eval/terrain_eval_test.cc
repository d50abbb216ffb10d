// Terrain and traversability evaluation on hand-built grids and scans whose errors are known in
// closed form.
#include "eval/terrain_eval.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "eval/point_index.h"
#include "eval/yaw_alignment.h"

namespace exo::eval {
namespace {

using ::testing::HasSubstr;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Points on the axis-aligned rectangle spanned from `corner` by `u` and `v`, every `spacing_m`.
void AddRectangle(const Eigen::Vector3f& corner, const Eigen::Vector3f& u, const Eigen::Vector3f& v,
                  float spacing_m, std::vector<Eigen::Vector3f>* points) {
  const int nu = static_cast<int>(std::lround(u.norm() / spacing_m));
  const int nv = static_cast<int>(std::lround(v.norm() / spacing_m));
  for (int a = 0; a <= nu; ++a) {
    for (int b = 0; b <= nv; ++b) {
      points->push_back(corner + u * (static_cast<float>(a) / nu) +
                        v * (static_cast<float>(b) / nv));
    }
  }
}

TEST(PointIndexTest, MatchesBruteForceAndStopsAtTheSearchRadius) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  std::vector<Eigen::Vector3f> points(5000);
  for (Eigen::Vector3f& p : points) p = {unit(rng), unit(rng), 0.2f * unit(rng)};
  points.push_back({kNaN, 0, 0});  // Dropped.
  const PointIndex index(points, 0.05);
  EXPECT_EQ(index.size(), 5000u);
  for (int q = 0; q < 300; ++q) {
    const Eigen::Vector3f query(1.3f * unit(rng), 1.3f * unit(rng), 0.5f * unit(rng));
    double brute = std::numeric_limits<double>::infinity();
    for (size_t k = 0; k < 5000; ++k) brute = std::min(brute, double((points[k] - query).norm()));
    EXPECT_NEAR(index.NearestDistance(query, 2.0), brute, 1e-6) << q;
  }
  // The only point 0.3 m away: found within 0.5 m, not within 0.2 m.
  const PointIndex one({Eigen::Vector3f(0.3f, 0, 0)}, 0.05);
  EXPECT_NEAR(one.NearestDistance(Eigen::Vector3f::Zero(), 0.5), 0.3, 1e-6);
  EXPECT_TRUE(std::isinf(one.NearestDistance(Eigen::Vector3f::Zero(), 0.2)));
  EXPECT_TRUE(std::isinf(PointIndex({}).NearestDistance(Eigen::Vector3f::Zero(), 1.0)));
}

TEST(YawAlignmentTest, RecoversYawAndTranslation) {
  YawTransform truth;
  truth.yaw_rad = 2.5;
  truth.translation_m = {1.0, -2.0, 0.3};
  std::vector<Eigen::Vector3d> source, target;
  for (int k = 0; k < 20; ++k) {
    source.emplace_back(0.3 * k, std::sin(0.5 * k), 0.1 * (k % 3));
    target.push_back(truth * source.back());
  }
  const StatusOr<YawAlignment> aligned = AlignYawTranslation(source, target);
  EXO_ASSERT_OK(aligned);
  EXPECT_NEAR(aligned->T_target_source.yaw_rad, 2.5, 1e-9);
  EXPECT_TRUE(aligned->T_target_source.translation_m.isApprox(truth.translation_m, 1e-9));
  EXPECT_LT(aligned->rmse_m, 1e-9);
  const Eigen::Vector3d p(0.7, -0.2, 1.0);
  EXPECT_TRUE((truth.Inverse() * (truth * p)).isApprox(p, 1e-12));
  // All source points on one vertical line: yaw undetermined.
  const std::vector<Eigen::Vector3d> line = {{1, 1, 0}, {1, 1, 1}};
  EXPECT_THAT(AlignYawTranslation(line, line).status().message(), HasSubstr("undetermined"));
  EXPECT_FALSE(AlignYawTranslation(line, {line[0]}).ok());
}

TEST(TerrainEvalTest, FlatGridAboveAFlatScanIsOffByTheHeightDifference) {
  // 11 x 11 cells of 10 cm: the centres span 1 m x 1 m, so 10,000 samples at the default density.
  core::GridMap grid(0.1, 11, 11, Eigen::Vector2d::Zero());
  grid.AddLayer("elevation", 0.0f);
  std::vector<Eigen::Vector3f> scan;
  AddRectangle({-0.1f, -0.1f, 0.1f}, {1.3f, 0, 0}, {0, 1.3f, 0}, 0.01f, &scan);
  const StatusOr<TerrainEvalResult> result =
      EvaluateTerrain(grid, "elevation", PointIndex(scan, 0.05));
  EXO_ASSERT_OK(result);
  EXPECT_NEAR(result->mesh_area_m2, 1.0, 1e-6);
  EXPECT_EQ(result->all.count, 10000u);
  EXPECT_EQ(result->horizontal.count, 10000u);
  EXPECT_EQ(result->vertical.count, 0u);
  // sqrt(0.1^2 + d^2) with d <= 0.5 cm * sqrt(2) the horizontal offset to the nearest scan point.
  EXPECT_NEAR(result->all.mean_m, 0.1, 2.5e-4);
  EXPECT_GE(result->all.max_m, result->all.p90_m);
  EXPECT_LE(result->all.max_m, std::sqrt(0.01 + 0.00005) + 1e-6);
  EXPECT_EQ(result->beyond_search, 0u);

  // Cropped to x in [0, 0.5] (centres 0.05 .. 0.45 span 0.4 m), y in [0, 1] (0.05 .. 0.95).
  const StatusOr<TerrainEvalResult> cropped =
      EvaluateTerrain(grid, "elevation", PointIndex(scan, 0.05), {},
                      Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(0.5, 1.0)));
  EXO_ASSERT_OK(cropped);
  EXPECT_EQ(cropped->all.count, 3600u);
}

TEST(TerrainEvalTest, StepRiserBridgedByTheGridDominatesTheError) {
  // A 0.5 m step at x = 0.4 m: cells i = 0..3 at z = 0, i = 4..7 at z = 0.5 (10 cm cells, y over
  // 1 m). The mesh bridges the riser with a 0.1 m x 0.5 m slope (78.7 deg: near-vertical) from
  // x = 0.35 to 0.45. A point at fraction s along it is min(|0.1 s - 0.05|, 0.5 s) from the true
  // surface for s < 1/2 (symmetric above): mean 1/48 m, max 0.5 / 12 m at s = 1/12.
  core::GridMap grid(0.1, 8, 11, Eigen::Vector2d::Zero());
  grid.AddLayer("elevation", 0.0f);
  grid.layer("elevation").bottomRows(4).setConstant(0.5f);
  std::vector<Eigen::Vector3f> scan;
  const float s = 0.0025f;
  AddRectangle({-0.1f, -0.1f, 0}, {0.5f, 0, 0}, {0, 1.3f, 0}, s, &scan);    // Floor.
  AddRectangle({0.4f, -0.1f, 0}, {0, 0, 0.5f}, {0, 1.3f, 0}, s, &scan);     // Riser.
  AddRectangle({0.4f, -0.1f, 0.5f}, {0.5f, 0, 0}, {0, 1.3f, 0}, s, &scan);  // Top.
  TerrainEvalOptions options;
  options.error_grid = true;
  const StatusOr<TerrainEvalResult> result =
      EvaluateTerrain(grid, "elevation", PointIndex(scan, 0.05), options);
  EXO_ASSERT_OK(result);
  const double slope_area = std::sqrt(0.01 + 0.25) * 1.0, flat_area = 2 * 0.3 * 1.0;
  EXPECT_NEAR(result->mesh_area_m2, slope_area + flat_area, 1e-5);
  EXPECT_EQ(result->all.count, static_cast<size_t>(std::llround(1e4 * (slope_area + flat_area))));
  EXPECT_EQ(result->horizontal.count + result->vertical.count, result->all.count);
  // Binomial share of the slope: 7,183 expected, sigma 47.
  EXPECT_NEAR(static_cast<double>(result->vertical.count), 1e4 * slope_area, 200);
  EXPECT_NEAR(result->vertical.mean_m, 1.0 / 48, 1e-3);
  EXPECT_NEAR(result->vertical.max_m, 0.5 / 12, 1e-3);
  EXPECT_LT(result->horizontal.mean_m, 1.5e-3);  // 0.38 x 2.5 mm on average.
  EXPECT_GT(result->all.mean_m, result->horizontal.mean_m);
  ASSERT_TRUE(result->error_grid.has_value());
  const core::GridMap::Layer& errors = result->error_grid->layer(kErrorLayer);
  EXPECT_LT(errors(0, 5), 2e-3f);
  EXPECT_GT(errors(3, 5), 5e-3f);  // Holds the slope's lower half.
  // The mesh spans centre to centre, so the corner cells hold a quarter-cell of it each.
  EXPECT_LT(errors(7, 10), 2e-3f);
  EXPECT_EQ(result->error_grid->size_x(), 8);
}

TEST(TerrainEvalTest, SamplesFarFromTheScanCountAsTheSearchLimit) {
  core::GridMap grid(0.1, 3, 3, Eigen::Vector2d::Zero());
  grid.AddLayer("elevation", 0.0f);
  TerrainEvalOptions options;
  options.max_distance_m = 0.2;
  const StatusOr<TerrainEvalResult> result =
      EvaluateTerrain(grid, "elevation", PointIndex({Eigen::Vector3f(0, 0, 5)}), options);
  EXO_ASSERT_OK(result);
  EXPECT_EQ(result->all.count, 400u);
  EXPECT_EQ(result->beyond_search, 400u);
  EXPECT_NEAR(result->all.mean_m, 0.2, 1e-6);
  options.samples_per_m2 = 0;
  EXPECT_THAT(EvaluateTerrain(grid, "elevation", PointIndex({}), options).status().message(),
              HasSubstr("samples_per_m2"));
  EXPECT_THAT(EvaluateTerrain(grid, "height", PointIndex({})).status().message(),
              HasSubstr("'height'"));
}

TEST(TerrainEvalTest, PercentileInterpolatesBetweenOrderStatistics) {
  // numpy.percentile([0, 1, ..., 10], 90) = 9; of [0, 1, 2, 3]: 2.7.
  std::vector<float> values;
  for (int k = 10; k >= 0; --k) values.push_back(static_cast<float>(k));
  const DistanceStats stats = SummariseDistances(values);
  EXPECT_EQ(stats.count, 11u);
  EXPECT_NEAR(stats.p90_m, 9.0, 1e-6);
  EXPECT_NEAR(stats.mean_m, 5.0, 1e-6);
  EXPECT_EQ(stats.max_m, 10.0);
  EXPECT_NEAR(SummariseDistances({0, 1, 2, 3}).p90_m, 2.7, 1e-6);
  EXPECT_EQ(SummariseDistances({}).count, 0u);
}

// Prediction: 3 x 3 cells of 1 m in its own frame; ground truth: 6 x 6 cells of 0.5 m over
// [0, 3] m^2, traversable for x < 1.5 m. T_gt_pred turns by 90 degrees and shifts by (3.1, 0.1),
// so predicted cell (i, j) is looked up at (2.6 - j, 0.6 + i): column j = 0, 1 on untraversable
// ground, j = 2 on traversable ground, except cell (2, 2) whose ground-truth cell has no surface.
class TraversabilityEvalTest : public ::testing::Test {
 protected:
  void SetUp() override {
    prediction_ = core::GridMap(1.0, 3, 3, Eigen::Vector2d::Zero());
    prediction_.AddLayer("traversability");
    core::GridMap::Layer& t = prediction_.layer("traversability");
    t << 0.05f, kNaN, 0.25f,  //
        0.35f, 0.15f, 0.75f,  //
        0.95f, 0.55f, 0.99f;
    groundtruth_ = core::GridMap(0.5, 6, 6, Eigen::Vector2d::Zero());
    groundtruth_.AddLayer("traversable", 0.0f);
    groundtruth_.layer("traversable").topRows(3).setConstant(1.0f);
    groundtruth_.layer("traversable")(1, 5) = kNaN;  // Contains (0.6, 2.6).
    T_gt_pred_.yaw_rad = std::numbers::pi / 2;
    T_gt_pred_.translation_m = {3.1, 0.1, 0.7};
  }
  core::GridMap prediction_, groundtruth_;
  YawTransform T_gt_pred_;
};

TEST_F(TraversabilityEvalTest, CountsPrecisionRecallAndCoverageByHand) {
  const StatusOr<TraversabilityEvalResult> result = EvaluateTraversability(
      prediction_, "traversability", groundtruth_, "traversable", T_gt_pred_);
  EXO_ASSERT_OK(result);
  EXPECT_EQ(result->evaluated_cells, 7u);  // 9 cells, one unknown, one without ground truth.
  EXPECT_EQ(result->unlabelled_cells, 1u);
  ASSERT_EQ(result->thresholds.size(), 9u);
  // Negatives 0.05 0.35 0.95 0.15 0.55, positives 0.25 0.75.
  const ClassificationAtThreshold& t01 = result->thresholds[0];
  EXPECT_DOUBLE_EQ(t01.threshold, 0.1);
  EXPECT_EQ(t01.true_positive, 2u);
  EXPECT_EQ(t01.false_positive, 4u);
  EXPECT_EQ(t01.false_negative, 0u);
  EXPECT_EQ(t01.true_negative, 1u);
  EXPECT_NEAR(t01.precision, 1.0 / 3, 1e-12);
  EXPECT_NEAR(t01.recall, 1.0, 1e-12);
  EXPECT_NEAR(t01.f_score, 0.5, 1e-12);
  const ClassificationAtThreshold& t05 = result->thresholds[4];
  EXPECT_EQ(t05.true_positive, 1u);
  EXPECT_EQ(t05.false_positive, 2u);
  EXPECT_EQ(t05.false_negative, 1u);
  EXPECT_EQ(t05.true_negative, 3u);
  EXPECT_NEAR(t05.precision, 1.0 / 3, 1e-12);
  EXPECT_NEAR(t05.recall, 0.5, 1e-12);
  EXPECT_NEAR(t05.f_score, 0.4, 1e-12);
  const ClassificationAtThreshold& t09 = result->thresholds[8];
  EXPECT_EQ(t09.true_positive, 0u);
  EXPECT_EQ(t09.false_positive, 1u);
  EXPECT_EQ(t09.f_score, 0.0);
  // Coverage: 35 labelled ground-truth cells; the prediction's square maps onto [0.1, 3.1]^2,
  // holding all their centres, less the 4 under the unknown predicted cell (0, 1), which maps onto
  // x in [1.1, 2.1], y in [0.1, 1.1]: 31 / 35.
  EXPECT_EQ(result->groundtruth_surface_cells, 35u);
  EXPECT_EQ(result->covered_cells, 31u);
  EXPECT_NEAR(result->coverage, 31.0 / 35, 1e-12);
}

TEST_F(TraversabilityEvalTest, RegionAndPoolingAndErrors) {
  const RegionXy west = [](const Eigen::Vector2d& xy) { return xy.x() < 2.0; };
  StatusOr<TraversabilityEvalResult> result = EvaluateTraversability(
      prediction_, "traversability", groundtruth_, "traversable", T_gt_pred_, west);
  EXO_ASSERT_OK(result);
  EXPECT_EQ(result->evaluated_cells, 4u);  // Column j = 0 maps to x = 2.6.
  EXPECT_EQ(result->thresholds[4].false_positive, 1u);
  EXPECT_EQ(result->groundtruth_surface_cells, 23u);  // 4 x 6 cells with x < 2, one labelless.

  TraversabilityEvalResult pooled = *result;
  pooled.Append(*result);
  EXPECT_EQ(pooled.evaluated_cells, 8u);
  EXPECT_EQ(pooled.thresholds[4].true_positive, 2u);
  EXPECT_NEAR(pooled.thresholds[4].recall, 0.5, 1e-12);

  const Coverage both = ComputeCoverage({&prediction_, &prediction_}, "traversability",
                                        groundtruth_, "traversable", T_gt_pred_);
  EXPECT_EQ(both.covered_cells, 31u);  // Counted once.

  TraversabilityEvalOptions options;
  options.thresholds = {1.0};
  EXPECT_FALSE(EvaluateTraversability(prediction_, "traversability", groundtruth_, "traversable",
                                      T_gt_pred_, {}, options)
                   .ok());
  EXPECT_THAT(EvaluateTraversability(prediction_, "t", groundtruth_, "traversable", T_gt_pred_)
                  .status()
                  .message(),
              HasSubstr("'t'"));
}

}  // namespace
}  // namespace exo::eval
