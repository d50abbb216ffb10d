// Terrain renders decoded back from PNG: colours at known cells, the y-up flip, legend and scale
// bar, against the colour maps' published end points.
#include "eval/terrain_render.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::eval {
namespace {

using ::testing::HasSubstr;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

cv::Mat Decode(const std::string& png) {
  const std::vector<uchar> bytes(png.begin(), png.end());
  return cv::imdecode(bytes, cv::IMREAD_COLOR);
}

// RGB at (column, row) of a BGR image.
Rgb PixelAt(const cv::Mat& image, int col, int row) {
  const cv::Vec3b bgr = image.at<cv::Vec3b>(row, col);
  return {bgr[2], bgr[1], bgr[0]};
}
Rgb PixelAt(const cv::Mat& image, const Eigen::Vector2i& pixel) {
  return PixelAt(image, pixel.x(), pixel.y());
}

MATCHER_P2(NearRgb, expected, tolerance, "") {
  return std::abs(arg.r - expected.r) <= tolerance && std::abs(arg.g - expected.g) <= tolerance &&
         std::abs(arg.b - expected.b) <= tolerance;
}

TEST(TerrainRenderTest, TraversabilityRunsFromPaperRedThroughLightToBlue) {
  core::GridMap grid(0.1, 3, 2, Eigen::Vector2d::Zero());
  grid.AddLayer("traversability");
  grid.layer("traversability") << 0.0f, 0.25f,  // i = 0: j = 0, 1.
      0.5f, kNaN,                               // i = 1.
      1.0f, 7.0f;                               // i = 2 (7 clamps to 1).
  TerrainRenderOptions options;
  options.colouring = TerrainColouring::kTraversability;
  options.pixels_per_cell = 5;
  const StatusOr<std::string> png = RenderGridPng(grid, "traversability", options);
  EXO_ASSERT_OK(png);
  const cv::Mat image = Decode(*png);
  const TerrainRenderLayout layout = ComputeTerrainRenderLayout(grid, options);
  ASSERT_EQ(image.cols, layout.width_px);
  ASSERT_EQ(image.rows, layout.height_px);
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(0, 0)), NearRgb(Rgb{192, 26, 38}, 0));
  // Halfway from red to (255, 255, 191): (223.5, 140.5, 114.5) rounded half away from zero.
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(0, 1)), NearRgb(Rgb{224, 141, 115}, 0));
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(1, 0)), NearRgb(Rgb{255, 255, 191}, 0));
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(1, 1)), NearRgb(kUnknownCellRgb, 0));
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(2, 0)), NearRgb(Rgb{49, 54, 149}, 0));
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(2, 1)), NearRgb(Rgb{49, 54, 149}, 0));
  // y up: the map's bottom-left pixel is cell (0, 0), its top-left pixel cell (0, 1).
  const int map_bottom = layout.map_top_px + 2 * 5 - 1;
  EXPECT_THAT(PixelAt(image, layout.map_left_px, map_bottom), NearRgb(Rgb{192, 26, 38}, 0));
  EXPECT_THAT(PixelAt(image, layout.map_left_px, layout.map_top_px),
              NearRgb(Rgb{224, 141, 115}, 0));
  // Legend: the colour bar's top is blue (t = 1), its bottom red; it starts 20 px right of the map.
  const int bar_col = layout.map_left_px + 3 * 5 + 20 + 8;
  EXPECT_THAT(PixelAt(image, bar_col, layout.map_top_px), NearRgb(Rgb{49, 54, 149}, 2));
  EXPECT_THAT(PixelAt(image, bar_col, layout.map_top_px + 99), NearRgb(Rgb{192, 26, 38}, 2));
}

TEST(TerrainRenderTest, ElevationUsesViridisOverTheKnownRange) {
  core::GridMap grid(0.05, 4, 4, Eigen::Vector2d(-1, 2));
  grid.AddLayer("elevation", 0.3f);
  grid.layer("elevation")(0, 0) = -0.2f;  // Automatic minimum.
  grid.layer("elevation")(3, 3) = 0.8f;   // Automatic maximum.
  grid.layer("elevation")(2, 1) = kNaN;
  TerrainRenderOptions options;
  options.legend = false;
  options.scale_bar = false;
  const cv::Mat image = Decode(*RenderGridPng(grid, "elevation", options));
  const TerrainRenderLayout layout = ComputeTerrainRenderLayout(grid, options);
  EXPECT_EQ(layout.width_px, 4 * 4 + 20);
  // matplotlib's viridis: (68, 1, 84) at 0, (33, 145, 140) at 0.5, (253, 231, 37) at 1.
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(0, 0)), NearRgb(Rgb{68, 1, 84}, 3));
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(3, 3)), NearRgb(Rgb{253, 231, 37}, 3));
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(1, 1)), NearRgb(Rgb{33, 145, 140}, 3));
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(2, 1)), NearRgb(kUnknownCellRgb, 0));

  // A given range: 0.3 is now the top of [-0.2, 0.3].
  options.min_value = -0.2;
  options.max_value = 0.3;
  const cv::Mat fixed = Decode(*RenderGridPng(grid, "elevation", options));
  EXPECT_THAT(PixelAt(fixed, layout.CellCentrePixel(1, 1)), NearRgb(Rgb{253, 231, 37}, 3));
}

TEST(TerrainRenderTest, ErrorMapStartsAtZeroAndHasAScaleBar) {
  core::GridMap grid(0.1, 40, 10, Eigen::Vector2d::Zero());  // 4 m wide: a 1 m scale bar.
  grid.AddLayer("error", 0.0f);
  grid.layer("error")(5, 5) = 0.2f;  // Above e_max: clamps.
  TerrainRenderOptions options;
  options.colouring = TerrainColouring::kError;
  options.max_value = 0.1;
  options.pixels_per_cell = 2;
  const cv::Mat image = Decode(*RenderGridPng(grid, "error", options));
  const TerrainRenderLayout layout = ComputeTerrainRenderLayout(grid, options);
  // matplotlib's inferno: (0, 0, 4) at 0, (252, 255, 164) at 1.
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(0, 0)), NearRgb(Rgb{0, 0, 4}, 3));
  EXPECT_THAT(PixelAt(image, layout.CellCentrePixel(5, 5)), NearRgb(Rgb{252, 255, 164}, 3));
  // The scale bar: 1 m = 20 px, 14 px below the colour bar's 100 px (taller than the 20 px map).
  const int row = layout.map_top_px + 100 + 14;
  EXPECT_THAT(PixelAt(image, layout.map_left_px + 19, row), NearRgb(Rgb{40, 40, 40}, 0));
  EXPECT_THAT(PixelAt(image, layout.map_left_px + 21, row), NearRgb(Rgb{255, 255, 255}, 0));
}

TEST(TerrainRenderTest, WritesTheSameBytesAndRejectsBadInput) {
  core::GridMap grid(0.1, 2, 2, Eigen::Vector2d::Zero());
  grid.AddLayer("elevation", 1.0f);  // Degenerate range: still renders.
  const StatusOr<std::string> png = RenderGridPng(grid, "elevation");
  EXO_ASSERT_OK(png);
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("exo_terrain_render_" + std::to_string(::getpid()) + ".png"))
                               .string();
  EXO_ASSERT_OK(WriteGridPng(path, grid, "elevation"));
  std::ifstream in(path, std::ios::binary);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), *png);
  std::filesystem::remove(path);

  TerrainRenderOptions options;
  options.pixels_per_cell = 0;
  EXPECT_THAT(RenderGridPng(grid, "elevation", options).status().message(),
              HasSubstr("pixels_per_cell"));
  EXPECT_THAT(RenderGridPng(grid, "height").status().message(), HasSubstr("'height'"));
  EXPECT_THAT(WriteGridPng("/nonexistent/dir/x.png", grid, "elevation").message(),
              HasSubstr("/nonexistent/dir/x.png"));
}

}  // namespace
}  // namespace exo::eval
