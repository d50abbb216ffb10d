// The simulator's output is a dataset like any other: the reader opens it, and `exosense map` maps
// it, through the real binary.
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/keyframe_selector.h"
#include "tests/subprocess.h"

namespace exo {
namespace {

namespace fs = std::filesystem;

const std::string kBinary = std::string(EXO_BINARY_DIR) + "/bin/exosense";

TEST(SimMapTest, SimulatedSequenceIsReadAndMapped) {
  const fs::path dir = fs::temp_directory_path() / ("exo_sim_map_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string seq = (dir / "seq").string();
  const testing::CommandResult sim =
      testing::RunCommand({kBinary, "sim", "--scene", "flat-small", "--duration", "3", "--out", seq,
                           "--no-point-cloud", "--json", "--quiet"},
                          (dir / "sim.log").string());
  ASSERT_EQ(sim.exit_code, 0) << sim.out;
  const nlohmann::json simulated = nlohmann::json::parse(sim.out);
  EXPECT_NEAR(simulated["duration_s"].get<double>(), 3.0, 1e-9);
  // 3 s at the default 0.5 m/s after a 1 s start-up ramp: ~1.25 m along the route, plus the
  // bounce and sway of the thigh.
  EXPECT_GT(simulated["path_length_m"].get<double>(), 0.8);
  EXPECT_LT(simulated["path_length_m"].get<double>(), 2.5);

  auto sequence = pipeline::OpenSequence(seq);
  ASSERT_TRUE(sequence.ok()) << sequence.status().ToString();
  EXPECT_EQ(sequence->format, "exosense");
  const pipeline::SensorStream* cam0 = sequence->Find("cam0");
  ASSERT_NE(cam0, nullptr);
  EXPECT_EQ(cam0->frames.size(), 61u);
  EXPECT_EQ(cam0->sensor.intrinsics.model, core::CameraModelType::kEquidistant);
  const pipeline::SensorStream* imu = sequence->FindFirst(pipeline::SensorKind::kImu);
  ASSERT_NE(imu, nullptr);
  EXPECT_EQ(imu->imu.size(), 601u);
  auto frame = pipeline::LoadRgbdFrame(*sequence->Find("rgbd_d435i"), 10);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_NEAR(frame->depth_scale_m, 1e-3, 1e-12);

  const std::string db = (dir / "map.db").string();
  const testing::CommandResult mapped = testing::RunCommand(
      {kBinary, "map", "--dataset", seq, "--db", db, "--map", "flat", "--rgbd-sensor", "rgbd_d435i",
       "--poses", "groundtruth", "--json", "--quiet"},
      (dir / "map.log").string());
  ASSERT_EQ(mapped.exit_code, 0);
  const nlohmann::json result = nlohmann::json::parse(mapped.out);
  EXPECT_EQ(result["frames"].get<int>(), 46);

  // The simulator's world is z-up, so keyframes count heading changes, not the thigh's swing:
  // the same count as the selector's on the ground truth at the frame times, and fewer than
  // with the whole rotation.
  ASSERT_TRUE(sequence->groundtruth_up.has_value());
  EXPECT_EQ(*sequence->groundtruth_up, Eigen::Vector3d::UnitZ());
  std::vector<core::SE3> poses;
  for (const pipeline::FrameRecord& f : sequence->Find("rgbd_d435i")->frames) {
    auto T = core::InterpolatePose(sequence->groundtruth, f.timestamp_s);
    if (T.ok()) poses.push_back(*T);
  }
  pipeline::KeyframeSelectorOptions heading;
  heading.up_world = Eigen::Vector3d::UnitZ();
  const size_t expected = pipeline::SelectKeyframes(poses, heading).size();
  EXPECT_GE(expected, 2u);
  EXPECT_EQ(result["keyframes"].get<size_t>(), expected);
  const testing::CommandResult rotation =
      testing::RunCommand({kBinary, "map", "--dataset", seq, "--db", (dir / "rot.db").string(),
                           "--map", "flat", "--rgbd-sensor", "rgbd_d435i", "--poses", "groundtruth",
                           "--keyframe-turn", "rotation", "--json", "--quiet"},
                          (dir / "rot.log").string());
  ASSERT_EQ(rotation.exit_code, 0);
  EXPECT_EQ(nlohmann::json::parse(rotation.out)["keyframes"].get<size_t>(),
            pipeline::SelectKeyframes(poses, {}).size());
  EXPECT_GT(pipeline::SelectKeyframes(poses, {}).size(), expected);

  // The default pose source is the pipeline's own odometry (full rig: 3 fisheye cameras, 2 RGB-D,
  // IMU). Its keyframes follow the estimated walk: about as many as on the ground truth.
  const testing::CommandResult odometry =
      testing::RunCommand({kBinary, "map", "--dataset", seq, "--db", (dir / "odo.db").string(),
                           "--map", "flat", "--rgbd-sensor", "rgbd_d435i", "--json", "--quiet"},
                          (dir / "odo.log").string());
  ASSERT_EQ(odometry.exit_code, 0);
  const nlohmann::json mapped_odometry = nlohmann::json::parse(odometry.out);
  EXPECT_EQ(mapped_odometry["pose_source"], "odometry");
  EXPECT_TRUE(mapped_odometry["odometry"]["imu"].get<bool>());
  EXPECT_EQ(mapped_odometry["odometry"]["degraded_frames"].get<int>(), 0);
  EXPECT_EQ(mapped_odometry["frames_without_pose"].get<int>(), 0);
  const int keyframes = mapped_odometry["keyframes"].get<int>();
  EXPECT_GE(keyframes, static_cast<int>(expected) - 1);
  EXPECT_LE(keyframes, static_cast<int>(expected) + 1);

  // `exosense odometry` alone, on the front stereo pair and the IMU: the trajectory file and its
  // report.
  const std::string traj = (dir / "traj.txt").string();
  const testing::CommandResult estimated =
      testing::RunCommand({kBinary, "odometry", "--dataset", seq, "--cameras", "cam0,cam1", "--out",
                           traj, "--json", "--quiet"},
                          (dir / "odometry.log").string());
  ASSERT_EQ(estimated.exit_code, 0);
  const nlohmann::json report = nlohmann::json::parse(estimated.out);
  EXPECT_EQ(report["cameras"], nlohmann::json::array({"cam0", "cam1"}));
  EXPECT_TRUE(report["imu"].get<bool>());
  EXPECT_EQ(report["frames"].get<int>(), 61);  // cam0 at 20 Hz over 3 s.
  EXPECT_TRUE(report["degraded_reasons"].is_object());
  EXPECT_EQ(report["degraded_frames"].get<int>(), 0);
  EXPECT_TRUE(report["degraded_reasons"].empty());
  EXPECT_GT(report["processing_realtime_factor"].get<double>(), 0.0);
  EXPECT_LT(report["ate_rmse_m"].get<double>(), 0.02);  // Measured 1-3 mm on such walks.
  auto written = core::ReadTumTrajectory(traj);
  ASSERT_TRUE(written.ok());
  EXPECT_EQ(written->size(), 61u);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace exo
