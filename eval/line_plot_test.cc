#include "eval/line_plot.h"

#include <unistd.h>

#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "eval/room_map_plot.h"

namespace exo::eval {
namespace {

namespace fs = std::filesystem;

class PlotTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("exo_line_plot_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  fs::path dir_;
};

int Distance(const cv::Vec3b& bgr, Rgb c) {
  return std::abs(bgr[2] - c.r) + std::abs(bgr[1] - c.g) + std::abs(bgr[0] - c.b);
}

TEST_F(PlotTest, LineSitsAtItsValueAndSeriesKeepTheirColours) {
  const Rgb red{214, 39, 40}, blue{31, 119, 180};
  std::vector<LineSeries> series(2);
  series[0] = {"low", {{0.0, 0.25}, {10.0, 0.25}}, red, false};
  series[1] = {"high", {{0.0, 0.75}, {10.0, 0.75}}, blue, true};
  LinePlotOptions options;
  options.y_min = 0.0;
  options.y_max = 1.0;
  options.x_label = "t [s]";
  EXO_ASSERT_OK(WriteLinePlot(Path("p.png"), series, options));
  const cv::Mat image = cv::imread(Path("p.png"), cv::IMREAD_COLOR);
  ASSERT_EQ(image.cols, 900);
  ASSERT_EQ(image.rows, 500);
  // Data area rows 38 (below the legend band) to 444 (500 - 56): y = 0.25 at row 342.5 and
  // y = 0.75 at row 139.5.
  const int col = 450;
  auto has = [&](int row, Rgb c) {
    for (int r = row - 2; r <= row + 2; ++r) {
      for (int k = col - 6; k <= col + 6; ++k) {
        if (Distance(image.at<cv::Vec3b>(r, k), c) < 40) return true;
      }
    }
    return false;
  };
  EXPECT_TRUE(has(342, red));
  EXPECT_FALSE(has(342, blue));
  EXPECT_TRUE(has(140, blue));
  EXPECT_FALSE(has(240, red));
}

TEST_F(PlotTest, NothingToDrawOrNowhereToWriteIsAnErrorNamingIt) {
  std::vector<LineSeries> series(1);
  series[0].points = {{0.0, std::nan("")}};
  const Status empty = WriteLinePlot(Path("e.png"), series);
  EXPECT_EQ(empty.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(empty.message().find("no finite point"), std::string::npos);
  series[0].points = {{0.0, 1.0}, {1.0, 2.0}};
  const Status path = WriteLinePlot(Path("missing/dir/p.png"), series);
  EXPECT_EQ(path.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(path.message().find("missing/dir/p.png"), std::string::npos);
  LinePlotOptions tiny;
  tiny.width_px = 10;
  EXPECT_EQ(WriteLinePlot(Path("t.png"), series, tiny).code(), StatusCode::kInvalidArgument);
}

TEST_F(PlotTest, RoomMapHasAPanelPerFloorAndColoursRoomsByType) {
  core::GridMap ground(0.1, 20, 20, Eigen::Vector2d(0, 0));  // 2 m x 2 m at z = 0.
  ground.AddLayer("elevation", 0.0f);
  core::GridMap upstairs(0.1, 20, 10, Eigen::Vector2d(0, 0));  // 2 m x 1 m at z = 2.8.
  upstairs.AddLayer("elevation", 2.8f);
  std::vector<RoomMapEntry> rooms = {{&ground, "elevation", "kitchen", 0},
                                     {&upstairs, "elevation", "bedroom", 1}};
  RoomMapPlotOptions options;
  options.panel_px = 200;
  EXO_ASSERT_OK(WriteRoomMapPlot(Path("r.png"), rooms, options));
  const cv::Mat image = cv::imread(Path("r.png"), cv::IMREAD_COLOR);
  ASSERT_EQ(image.cols, 20 + 2 * (200 + 20));
  // Types take tab10 in alphabetical order: bedroom blue, kitchen orange; a level room is drawn
  // at full brightness. Panel centres: (120, 130) and (340, 130).
  EXPECT_LT(Distance(image.at<cv::Vec3b>(130, 120), Rgb{255, 127, 14}), 10);
  EXPECT_LT(Distance(image.at<cv::Vec3b>(130, 340), Rgb{31, 119, 180}), 10);
  // The upstairs room is 1 m deep: 0.75 m above the panel's centre is background.
  EXPECT_GT(Distance(image.at<cv::Vec3b>(130 - 68, 340), Rgb{31, 119, 180}), 100);

  rooms[1].layer = "height";
  const Status missing = WriteRoomMapPlot(Path("m.png"), rooms);
  EXPECT_EQ(missing.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(missing.message().find("'height'"), std::string::npos);
}

}  // namespace
}  // namespace exo::eval
