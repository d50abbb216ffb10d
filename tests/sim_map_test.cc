// The simulator's output is a dataset like any other: the reader opens it, and `exosense map` maps
// it, through the real binary.
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/status_testing.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/keyframe_selector.h"
#include "storage/map_store.h"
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
  EXO_ASSERT_OK(sequence);
  EXPECT_EQ(sequence->format, "exosense");
  const pipeline::SensorStream* cam0 = sequence->Find("cam0");
  ASSERT_NE(cam0, nullptr);
  EXPECT_EQ(cam0->frames.size(), 61u);
  EXPECT_EQ(cam0->sensor.intrinsics.model, core::CameraModelType::kEquidistant);
  const pipeline::SensorStream* imu = sequence->FindFirst(pipeline::SensorKind::kImu);
  ASSERT_NE(imu, nullptr);
  EXPECT_EQ(imu->imu.size(), 601u);
  auto frame = pipeline::LoadRgbdFrame(*sequence->Find("rgbd_d435i"), 10);
  EXO_ASSERT_OK(frame);
  EXPECT_NEAR(frame->depth_scale_m, 1e-3, 1e-12);

  const std::string db = (dir / "map.db").string();
  const testing::CommandResult mapped = testing::RunCommand(
      {kBinary, "map", "--dataset", seq, "--db", db, "--map", "flat", "--rgbd-sensor", "rgbd_d435i",
       "--poses", "groundtruth", "--json", "--quiet"},
      (dir / "map.log").string());
  ASSERT_EQ(mapped.exit_code, 0);
  const nlohmann::json result = nlohmann::json::parse(mapped.out);
  EXPECT_EQ(result["frames"].get<int>(), 46);

  // Terrain: every keyframe has a submap and the room (the simulator labels the walk's room)
  // has fused terrain that matches the exact height field where both know the floor.
  EXPECT_EQ(result["rooms"].get<int>(), 1);
  EXPECT_GT(result["terrain"]["depth_frames"].get<int>(), 80);  // Both RGB-D streams, 15 Hz.
  {
    auto store = storage::OpenSqliteMapStore(db);
    EXO_ASSERT_OK(store);
    const int64_t map_id = (*store)->FindMap("flat")->id;
    auto rooms = (*store)->ListRooms(map_id, std::nullopt);
    EXO_ASSERT_OK(rooms);
    ASSERT_EQ(rooms->size(), 1u);
    EXPECT_EQ((*rooms)[0].label, "living_room");
    auto keyframes = (*store)->ListKeyframes(map_id, std::nullopt);
    EXO_ASSERT_OK(keyframes);
    for (const storage::KeyframeRecord& k : *keyframes) EXPECT_TRUE(k.has_submap);
    auto terrain = (*store)->GetRoomTerrain(map_id, std::nullopt, (*rooms)[0].room_id);
    EXO_ASSERT_OK(terrain);
    const cv::Mat gt = cv::imread(seq + "/groundtruth/floor0_elevation.tiff", cv::IMREAD_UNCHANGED);
    ASSERT_EQ(gt.type(), CV_32FC1);  // 1 cm cells, row = x index, origin (0, 0) (floor0.json).
    double sum = 0;
    int floor_cells = 0, wrong = 0;
    for (int i = 0; i < terrain->size_x(); ++i) {
      for (int j = 0; j < terrain->size_y(); ++j) {
        const float h = terrain->layer("elevation")(i, j);
        const Eigen::Vector2d c = terrain->CellCenter({i, j});
        const int gi = static_cast<int>(c.x() / 0.01), gj = static_cast<int>(c.y() / 0.01);
        if (!std::isfinite(h) || gi < 5 || gj < 5 || gi + 5 >= gt.rows || gj + 5 >= gt.cols) {
          continue;
        }
        // Floor cells only, 5 cm clear of furniture and walls: a cell at a wall's foot holds the
        // wall's top (the 2.5D map keeps the top surface), and depth noise moves wall points up
        // to ~3 sigma_xy (DepthProjectorOptions::max_horizontal_sigma_m, 1 cm) off the wall.
        bool floor = true;
        for (int di = -5; di <= 5; ++di) {
          for (int dj = -5; dj <= 5; ++dj) floor = floor && gt.at<float>(gi + di, gj + dj) == 0.0f;
        }
        if (!floor) continue;
        ++floor_cells;
        sum += std::abs(h);
        if (std::abs(h) > 0.03) ++wrong;
      }
    }
    // 3 s of walking sees a few square metres of floor (measured: ~4 m^2); the mean error with
    // ground-truth poses is well under the 5 mm (measured 0.18 mm mean, none over 3 cm).
    EXPECT_GT(floor_cells, 2500);
    std::printf("terrain vs ground truth, floor: %d cells, mean |error| %.2f mm, %d over 3 cm\n",
                floor_cells, 1000 * sum / floor_cells, wrong);
    EXPECT_LT(sum / floor_cells, 0.005);
    EXPECT_LT(wrong, floor_cells / 100);
  }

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
  EXO_ASSERT_OK(written);
  EXPECT_EQ(written->size(), 61u);
  fs::remove_all(dir);
}

// The built-in room labeller end to end: prototypes from a labelled recording (`rooms
// prototypes`), a map whose rooms come from labelling each keyframe's image and segmenting
// (`map --room-labeller`), scored against the simulator's rooms (`eval rooms`).
TEST(SimMapTest, RoomLabellerGivesTheRoomsOfTheWalk) {
  const fs::path dir = fs::temp_directory_path() / ("exo_sim_rooms_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string seq = (dir / "seq").string();
  // Living room to kitchen in 6.5 s at 1 m/s (~26 keyframes, about 40% in the kitchen).
  ASSERT_EQ(testing::RunCommand({kBinary, "sim", "--scene", "flat-small", "--duration", "6.5",
                                 "--speed", "1.0", "--out", seq, "--no-point-cloud", "--quiet"},
                                (dir / "sim.log").string())
                .exit_code,
            0);
  const std::string prototypes = (dir / "prototypes.json").string();
  const testing::CommandResult trained =
      testing::RunCommand({kBinary, "rooms", "prototypes", "--dataset", seq, "--per-type", "3",
                           "--out", prototypes, "--json"},
                          (dir / "prototypes.log").string());
  ASSERT_EQ(trained.exit_code, 0) << trained.out;
  const nlohmann::json learnt = nlohmann::json::parse(trained.out);
  EXPECT_EQ(learnt["prototypes"].get<int>(), 6);  // 3 per room type, 2 types.
  EXPECT_EQ(learnt["room_types"], nlohmann::json::array({"kitchen", "living_room"}));

  const std::string db = (dir / "map.db").string();
  const testing::CommandResult mapped =
      testing::RunCommand({kBinary, "map", "--dataset", seq, "--db", db, "--map", "flat", "--poses",
                           "groundtruth", "--terrain", "off", "--vocabulary", "none",
                           "--room-labeller", prototypes, "--json", "--quiet"},
                          (dir / "map.log").string());
  ASSERT_EQ(mapped.exit_code, 0) << mapped.out;
  EXPECT_EQ(nlohmann::json::parse(mapped.out)["rooms"].get<int>(), 2);
  {
    auto store = storage::OpenSqliteMapStore(db);
    EXO_ASSERT_OK(store);
    const int64_t map_id = (*store)->FindMap("flat")->id;
    auto rooms = (*store)->ListRooms(map_id, std::nullopt);
    EXO_ASSERT_OK(rooms);
    ASSERT_EQ(rooms->size(), 2u);
    EXPECT_EQ((*rooms)[0].label, "living_room");  // In the order walked.
    EXPECT_EQ((*rooms)[1].label, "kitchen");
    auto keyframes = (*store)->ListKeyframes(map_id, std::nullopt);
    EXO_ASSERT_OK(keyframes);
    for (const storage::KeyframeRecord& k : *keyframes) {
      EXPECT_FALSE(k.room_labels.empty());    // The labeller's distribution is kept...
      EXPECT_TRUE(k.room_embedding.empty());  // ...not its 23 kB appearance descriptor.
    }
  }
  const testing::CommandResult scored = testing::RunCommand(
      {kBinary, "eval", "rooms", "--db", db, "--map", "flat", "--dataset", seq, "--json"},
      (dir / "eval.log").string());
  ASSERT_EQ(scored.exit_code, 0) << scored.out;
  const nlohmann::json eval = nlohmann::json::parse(scored.out);
  // Measured 25 of 26 (the keyframe at the door sees the kitchen while the body is in the
  // living room).
  EXPECT_GE(eval["correct"].get<double>(), 0.9);
  EXPECT_EQ(eval["floor_correct"].get<double>(), 1.0);

  // Bad labeller files are refused before anything is written.
  const std::string db2 = (dir / "bad.db").string();
  const std::string garbage = (dir / "garbage.json").string();
  std::ofstream(garbage) << "{\"format\": \"something else\"}";
  const auto read = [](const fs::path& path) {
    std::ifstream in(path);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  int case_index = 0;
  for (const std::string& bad :
       {(dir / "missing.json").string(), garbage, std::string("onnx:nothing.onnx")}) {
    const fs::path log = dir / ("bad" + std::to_string(case_index++) + ".log");
    const testing::CommandResult refused =
        testing::RunCommand({kBinary, "map", "--dataset", seq, "--db", db2, "--map", "flat",
                             "--poses", "groundtruth", "--room-labeller", bad, "--quiet"},
                            log.string());
    EXPECT_EQ(refused.exit_code, 2) << bad;
    EXPECT_NE(read(log).find("--room-labeller"), std::string::npos) << read(log);
    EXPECT_FALSE(fs::exists(db2)) << bad;
  }
  const testing::CommandResult no_labels =
      testing::RunCommand({kBinary, "rooms", "prototypes", "--dataset", seq, "--labels", garbage,
                           "--out", (dir / "p2.json").string()},
                          (dir / "p2.log").string());
  EXPECT_EQ(no_labels.exit_code, 2);
  EXPECT_NE(read(dir / "p2.log").find(garbage), std::string::npos) << read(dir / "p2.log");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace exo
