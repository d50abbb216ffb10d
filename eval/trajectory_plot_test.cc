#include "eval/trajectory_plot.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::eval {
namespace {

namespace fs = std::filesystem;

class TrajectoryPlotTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("exo_plot_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  fs::path dir_;
};

int ColourDistance(const cv::Vec3b& bgr, Rgb c) {
  return std::abs(bgr[2] - c.r) + std::abs(bgr[1] - c.g) + std::abs(bgr[0] - c.b);
}

// Whether a pixel of colour `c` (within a small tolerance) lies within 1 px of `pixel`.
bool ColourNear(const cv::Mat& image, const Eigen::Vector2d& pixel, Rgb c, int tolerance = 30) {
  const int col = static_cast<int>(std::lround(pixel.x()));
  const int row = static_cast<int>(std::lround(pixel.y()));
  for (int dr = -1; dr <= 1; ++dr) {
    for (int dc = -1; dc <= 1; ++dc) {
      const int r = row + dr, k = col + dc;
      if (r < 0 || k < 0 || r >= image.rows || k >= image.cols) continue;
      if (ColourDistance(image.at<cv::Vec3b>(r, k), c) <= tolerance) return true;
    }
  }
  return false;
}

// Ground truth along y = 0 from x = 0 to 10 m, the estimate 1 m to the left of it.
TrajectoryPlotInput TwoParallelLines() {
  TrajectoryPlotInput input;
  for (int k = 0; k <= 100; ++k) {
    input.groundtruth_m.emplace_back(0.1 * k, 0.0, 0.0);
    input.estimate_m.emplace_back(0.1 * k, 1.0, 0.0);
  }
  return input;
}

TEST_F(TrajectoryPlotTest, StraightLinesAreDrawnWhereTheLayoutPutsThem) {
  const TrajectoryPlotInput input = TwoParallelLines();
  TrajectoryPlotOptions options;
  options.width_px = 640;
  options.height_px = 480;
  options.title = "straight line";
  EXO_ASSERT_OK(WriteTrajectoryPlot(Path("plot.png"), input, options));

  const cv::Mat image = cv::imread(Path("plot.png"), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 640);
  EXPECT_EQ(image.rows, 480);

  const PlotLayout layout = ComputePlotLayout(input, options);
  // Equal axis scale, the 10 m extent filling the data area's width less 5% each side.
  EXPECT_NEAR(layout.pixels_per_metre(), (layout.right_px() - layout.left_px()) / 11.0, 1e-9);
  EXPECT_LT(layout.ToPixel({0, 1}).y(), layout.ToPixel({0, 0}).y());  // y points up.
  // Sample the inner part of both lines (the ends carry the start and end markers).
  int gt_hits = 0, est_hits = 0, samples = 0;
  for (double x = 0.5; x <= 9.5; x += 0.25, ++samples) {
    gt_hits += ColourNear(image, layout.ToPixel({x, 0.0}), kPlotGroundTruthRgb);
    est_hits += ColourNear(image, layout.ToPixel({x, 1.0}), kPlotEstimateRgb);
    // Half-way between the lines there is neither.
    EXPECT_FALSE(ColourNear(image, layout.ToPixel({x, 0.5}), kPlotGroundTruthRgb, 60)) << x;
    EXPECT_FALSE(ColourNear(image, layout.ToPixel({x, 0.5}), kPlotEstimateRgb, 60)) << x;
  }
  EXPECT_EQ(gt_hits, samples);
  EXPECT_EQ(est_hits, samples);
  // Start markers (circles of radius 6 px) sit on the first points: their rim is in the line's
  // colour 6 px to the left of the start, where no line runs.
  EXPECT_TRUE(
      ColourNear(image, layout.ToPixel({0, 0}) - Eigen::Vector2d(6, 0), kPlotGroundTruthRgb, 60));
  EXPECT_TRUE(
      ColourNear(image, layout.ToPixel({0, 1}) - Eigen::Vector2d(6, 0), kPlotEstimateRgb, 60));
  // Far from both lines and off the 2 m grid, the background shows.
  const Eigen::Vector2d empty = layout.ToPixel({3.0, -2.5});
  EXPECT_EQ(
      ColourDistance(image.at<cv::Vec3b>(static_cast<int>(empty.y()), static_cast<int>(empty.x())),
                     kPlotBackgroundRgb),
      0);
}

TEST_F(TrajectoryPlotTest, MarkersAreOrangeTrianglesAndWidenTheLayout) {
  TrajectoryPlotInput input = TwoParallelLines();
  input.markers_m = {{5.0, 3.0, 0.0}};  // Above both lines: the layout must reach y = 3.
  EXO_ASSERT_OK(WriteTrajectoryPlot(Path("markers.png"), input));
  const cv::Mat image = cv::imread(Path("markers.png"), cv::IMREAD_COLOR);
  const PlotLayout layout = ComputePlotLayout(input);
  const Eigen::Vector2d at = layout.ToPixel({5.0, 3.0});
  EXPECT_GT(at.y(), layout.top_px());
  EXPECT_TRUE(ColourNear(image, at, Rgb{255, 127, 14}));
  EXPECT_FALSE(ColourNear(image, layout.ToPixel({5.0, 2.0}), Rgb{255, 127, 14}, 60));
}

TEST_F(TrajectoryPlotTest, ColourByErrorRampsAlongTheEstimate) {
  TrajectoryPlotInput input = TwoParallelLines();
  for (size_t k = 0; k < input.estimate_m.size(); ++k) input.estimate_error_m.push_back(0.01 * k);
  TrajectoryPlotOptions options;
  EXO_ASSERT_OK(WriteTrajectoryPlot(Path("errors.png"), input, options));
  const cv::Mat image = cv::imread(Path("errors.png"), cv::IMREAD_COLOR);
  ASSERT_EQ(image.cols, options.width_px);
  ASSERT_EQ(image.rows, options.height_px);
  const PlotLayout layout = ComputePlotLayout(input, options);
  // Low error near the start is blue, high error near the end red.
  EXPECT_TRUE(ColourNear(image, layout.ToPixel({0.5, 1.0}), ErrorColour(0.05), 40));
  EXPECT_TRUE(ColourNear(image, layout.ToPixel({9.5, 1.0}), ErrorColour(0.95), 40));
  EXPECT_GT(ErrorColour(1.0).r, 200);
  EXPECT_GT(ErrorColour(0.0).b, 200);
  // The colour bar to the right of the data area spans the ramp: red at its top.
  EXPECT_TRUE(ColourNear(image, Eigen::Vector2d(layout.right_px() + 30, layout.top_px() + 2),
                         ErrorColour(1.0), 40));
}

TEST_F(TrajectoryPlotTest, BadInputsAreInvalidArguments) {
  TrajectoryPlotInput input = TwoParallelLines();
  input.estimate_error_m = {1.0, 2.0};  // Not one per pose.
  EXPECT_EQ(WriteTrajectoryPlot(Path("a.png"), input).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(WriteTrajectoryPlot(Path("b.png"), TrajectoryPlotInput{}).code(),
            StatusCode::kInvalidArgument);
  TrajectoryPlotOptions tiny;
  tiny.width_px = 10;
  EXPECT_EQ(WriteTrajectoryPlot(Path("c.png"), TwoParallelLines(), tiny).code(),
            StatusCode::kInvalidArgument);
  const Status unwritable = WriteTrajectoryPlot(Path("no/such/dir/d.png"), TwoParallelLines());
  EXPECT_EQ(unwritable.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(unwritable.message().find("no/such/dir/d.png"), std::string::npos);
  EXPECT_FALSE(fs::exists(Path("a.png")));
}

TEST_F(TrajectoryPlotTest, OnePointStillGivesAPlot) {
  TrajectoryPlotInput input;
  input.groundtruth_m.emplace_back(3.0, 4.0, 0.0);
  EXO_ASSERT_OK(WriteTrajectoryPlot(Path("point.png"), input));
  const PlotLayout layout = ComputePlotLayout(input);
  EXPECT_TRUE(std::isfinite(layout.pixels_per_metre()));
  EXPECT_GT(layout.pixels_per_metre(), 10.0);
}

}  // namespace
}  // namespace exo::eval
