#include "sim/sequence_writer.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include "core/status_testing.h"

namespace exo::sim {
namespace {

namespace fs = std::filesystem;

class SequenceWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("exo_sim_writer_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  SimOptions Options(const std::string& name) const {
    SimOptions options;
    options.scene = "flat-small";
    options.duration_s = 0.5;
    options.out_dir = (dir_ / name).string();
    options.seed = 5;
    options.point_cloud = false;
    return options;
  }
  static std::string Read(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  fs::path dir_;
};

TEST_F(SequenceWriterTest, WritesTheOwnLayoutWithGroundTruth) {
  SimOptions options = Options("a");
  double last_progress = -1;
  options.progress = [&](double fraction, const std::string&) { last_progress = fraction; };
  auto result = SimulateSequence(options);
  EXO_ASSERT_OK(result);
  EXPECT_DOUBLE_EQ(last_progress, 1.0);
  EXPECT_NEAR(result->duration_s, 0.5, 1e-9);
  // 0.5 s: 11 frames per 20 Hz camera (3) and 8 per 15 Hz RGB-D camera (2); IMU at 200 Hz.
  EXPECT_EQ(result->images, 3u * 11u + 2u * 8u);
  EXPECT_EQ(result->imu_samples, 101u);

  const fs::path out(options.out_dir);
  const nlohmann::json manifest = nlohmann::json::parse(Read(out / "manifest.json"));
  EXPECT_EQ(manifest["format"], "exosense-sequence");
  ASSERT_EQ(manifest["sensors"].size(), 6u);
  const cv::Mat grey = cv::imread((out / "cam0" / "000003.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(grey.type(), CV_8UC1);
  EXPECT_EQ(grey.cols, 480);
  EXPECT_EQ(grey.rows, 640);
  const cv::Mat depth =
      cv::imread((out / "rgbd_d435i" / "depth" / "000002.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(depth.type(), CV_16UC1);
  EXPECT_GT(cv::countNonZero(depth), depth.total() / 2) << "the D435i sees the floor ahead";
  for (const char* file :
       {"groundtruth.txt", "groundtruth/T_world_cam2.txt", "groundtruth/floor0_elevation.tiff",
        "groundtruth/floor0_traversable.png", "groundtruth/floor0_room.png",
        "groundtruth/floor0.json", "groundtruth/rooms.json", "groundtruth/rooms_per_frame.txt",
        "imu0/imu.csv", "scene.json"}) {
    EXPECT_TRUE(fs::exists(out / file)) << file;
  }
  const cv::Mat elevation =
      cv::imread((out / "groundtruth" / "floor0_elevation.tiff").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(elevation.type(), CV_32FC1);
  EXPECT_EQ(elevation.rows, 700);  // 7 m at 1 cm along x.
}

TEST_F(SequenceWriterTest, SameSeedGivesByteIdenticalOutput) {
  EXO_ASSERT_OK(SimulateSequence(Options("a")));
  SimOptions single = Options("b");
  single.threads = 1;  // Also independent of the number of threads.
  EXO_ASSERT_OK(SimulateSequence(single));
  size_t files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(dir_ / "a")) {
    if (!entry.is_regular_file()) continue;
    const fs::path relative = fs::relative(entry.path(), dir_ / "a");
    ASSERT_TRUE(fs::exists(dir_ / "b" / relative)) << relative;
    EXPECT_EQ(Read(entry.path()), Read(dir_ / "b" / relative)) << relative;
    ++files;
  }
  // 33 grey + 2 x 8 x (colour + depth) images, 5 frame lists, 5 sensor pose files, 3 floor-0
  // maps + their json, rooms.json, rooms_per_frame.txt, imu.csv, groundtruth.txt, manifest, scene.
  EXPECT_EQ(files, 85u);
  SimOptions other = Options("c");
  other.seed = 6;
  EXO_ASSERT_OK(SimulateSequence(other));
  EXPECT_NE(Read(dir_ / "a" / "cam0" / "000000.png"), Read(dir_ / "c" / "cam0" / "000000.png"));
}

TEST_F(SequenceWriterTest, RefusesBadRequests) {
  SimOptions options = Options("a");
  fs::create_directories(options.out_dir);
  std::ofstream(fs::path(options.out_dir) / "keep.txt") << "precious";
  EXPECT_EQ(SimulateSequence(options).status().code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(Read(fs::path(options.out_dir) / "keep.txt"), "precious");
  options = Options("b");
  options.session = 9;
  EXPECT_EQ(SimulateSequence(options).status().code(), StatusCode::kInvalidArgument);
  options.session = 0;
  options.rig = "fisheye9";
  EXPECT_EQ(SimulateSequence(options).status().code(), StatusCode::kInvalidArgument);
  options.rig = "default";
  options.scene = "castle";
  EXPECT_EQ(SimulateSequence(options).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace exo::sim
