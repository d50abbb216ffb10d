// `exosense eval terrain` / `eval traversability` on a small simulated lab with a staircase: the
// dataset folder (scene.json, groundtruth.txt, groundtruth/surfaces.ply) and a map store are made
// by the test. The store's map frame is the simulator's world turned by 30 degrees and shifted,
// its keyframes follow the ground-truth walk in that frame, and its room terrain is the exact
// height field (2 cm) resampled into the map frame with 5 mm of height noise.
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clients/cli/commands.h"
#include "core/status_testing.h"
#include "core/trajectory.h"
#include "pipeline/terrain/elevation_map.h"
#include "sim/ground_truth.h"
#include "sim/scene.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr char kScene[] = R"json({
 "name": "mini-lab", "seed": 5,
 "rooms": [{"name": "lab", "type": "lab", "min_xy": [0, 0], "max_xy": [4, 2.5], "height_m": 2.5}],
 "stairs": [{"name": "steps", "start_xy": [1.0, 1.25], "direction_deg": 0, "steps": 3,
             "rise_m": 0.16, "run_m": 0.3, "width_m": 1.2}],
 "platforms": [{"min_xy": [1.9, 0.65], "max_xy": [3.0, 1.85], "top_z": 0.48}],
 "routes": [[[0.5, 1.25, 0], [1.5, 1.25, 0.32]]]
})json";

constexpr double kYaw = std::numbers::pi / 6;  // Map frame vs simulator world.
const Eigen::Vector3d kShift(2.0, -1.0, 0.5);

class EvalTerrainCommandTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() /
                        ("exo_eval_terrain_cli_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_ / "sim" / "groundtruth");
    StatusOr<sim::SceneSpec> scene = sim::ParseSceneJson(kScene, "test scene");
    EXO_ASSERT_OK(scene);
    std::ofstream(*dir_ / "sim" / "scene.json") << sim::SceneToJson(*scene);
    const sim::SceneGeometry geometry = sim::BuildGeometry(*scene);
    ASSERT_TRUE(sim::WritePly((*dir_ / "sim" / "groundtruth" / "surfaces.ply").string(),
                              sim::SampleSurfacePoints(geometry))
                    .ok());

    // Walk: 10 s at 10 Hz in the simulator's world; keyframes every second in the map frame.
    const core::SE3 T_map_gt(Eigen::Quaterniond(Eigen::AngleAxisd(kYaw, Eigen::Vector3d::UnitZ())),
                             kShift);
    core::Trajectory gt;
    for (int k = 0; k <= 100; ++k) {
      const double t = 0.1 * k;
      const Eigen::Quaterniond q(Eigen::AngleAxisd(0.2 * t, Eigen::Vector3d::UnitZ()));
      gt.push_back(
          {t, core::SE3(q, Eigen::Vector3d(0.3 + 0.3 * t, 1.25 + 0.4 * std::sin(t), 1.0))});
    }
    EXO_ASSERT_OK(core::WriteTumTrajectory((*dir_ / "sim" / "groundtruth.txt").string(), gt));

    // Terrain in the map frame: the exact 2 cm height field looked up through T_gt_map, + noise.
    sim::GroundTruthOptions gt_options;
    gt_options.resolution_m = 0.02;
    const core::GridMap truth = sim::FloorGroundTruth(*scene, geometry, 0, gt_options);
    const core::SE3 T_gt_map = T_map_gt.Inverse();
    // The lab with its walls turned by 30 degrees spans x 0.61 .. 5.6 m, y -1.14 .. 3.3 m.
    core::GridMap terrain(0.02, 260, 230, Eigen::Vector2d(0.5, -1.2));
    terrain.AddLayer("elevation");
    std::mt19937 rng(11);
    std::normal_distribution<float> noise(0.0f, 0.005f);
    int known = 0;
    for (int i = 0; i < terrain.size_x(); ++i) {
      for (int j = 0; j < terrain.size_y(); ++j) {
        const Eigen::Vector2d c = terrain.CellCenter({i, j});
        const Eigen::Vector3d p_gt = T_gt_map * Eigen::Vector3d(c.x(), c.y(), 0);
        const float h = truth.ValueAt(sim::kElevationLayer, p_gt.head<2>());
        if (std::isnan(h)) continue;
        terrain.layer("elevation")(i, j) = h + static_cast<float>(kShift.z()) + noise(rng);
        ++known;
      }
    }
    ASSERT_GT(known, 20000);  // 4 m x 2.5 m at 2 cm less the walls' outer halves: ~24,000.

    db_ = new std::string((*dir_ / "map.db").string());
    auto store = storage::OpenSqliteMapStore(*db_);
    EXO_ASSERT_OK(store);
    core::SessionInfo info;
    info.source = (*dir_ / "sim").string();
    auto session = (*store)->BeginSession("lab", info);
    EXO_ASSERT_OK(session);
    core::SessionChunk chunk;
    chunk.chunk_id = "c0";
    for (int k = 0; k <= 10; ++k) {
      core::KeyframeData kf;
      kf.seq = k;
      kf.timestamp_s = gt[10 * k].timestamp_s;
      kf.T_world_body = T_map_gt * gt[10 * k].T_world_body;
      kf.intrinsics = core::CameraIntrinsics::Pinhole(64, 48, 50, 50, 32, 24);
      kf.color = {"jpeg", std::string("\xff\xd8\xff\xd9", 4), 64, 48};
      chunk.keyframes.push_back(kf);
      // Its submap: 2 m around the node in the node's gravity-aligned frame, heights relative to
      // the node, noisier (1 cm) than the fused room terrain (5 mm).
      const core::SE3 T_node = pipeline::terrain::GravityAligned(kf.T_world_body);
      core::GridMap submap(0.02, 100, 100, Eigen::Vector2d(-1.0, -1.0));
      submap.AddLayer("elevation");
      std::normal_distribution<float> submap_noise(0.0f, 0.01f);
      for (int i = 0; i < 100; ++i) {
        for (int j = 0; j < 100; ++j) {
          const Eigen::Vector2d c = submap.CellCenter({i, j});
          const Eigen::Vector3d p_map = T_node * Eigen::Vector3d(c.x(), c.y(), 0);
          const float h = truth.ValueAt(sim::kElevationLayer, (T_gt_map * p_map).head<2>());
          if (std::isnan(h)) continue;
          submap.layer("elevation")(i, j) = h + static_cast<float>(kShift.z()) -
                                            static_cast<float>(T_node.translation().z()) +
                                            submap_noise(rng);
        }
      }
      chunk.submaps.push_back({k, std::move(submap)});
    }
    EXO_ASSERT_OK((*store)->AppendChunk(*session, chunk));
    chunk.submaps.clear();
    core::VersionRequest request;
    core::RoomData lab{.room_id = 0, .label = "lab", .floor = 0, .keyframes = {{*session, 0}}};
    lab.terrain = terrain;
    core::RoomData corridor{
        .room_id = 1, .label = "corridor", .floor = 0, .keyframes = {{*session, 1}}};
    request.rooms = {lab, corridor};
    const StatusOr<int64_t> version = (*store)->CommitSession(*session, request);
    EXO_ASSERT_OK(version);

    // A second map whose only room has no terrain.
    auto bare = (*store)->BeginSession("bare", info);
    chunk.chunk_id = "c1";
    EXO_ASSERT_OK((*store)->AppendChunk(*bare, chunk));
    core::VersionRequest bare_request;
    bare_request.rooms = {corridor};
    bare_request.rooms[0].keyframes = {{*bare, 0}};
    EXO_ASSERT_OK((*store)->CommitSession(*bare, bare_request));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete db_;
  }

  int Run(std::vector<std::string> args) {
    out_.str("");
    err_.str("");
    return RunEvalCommand(args, out_, err_);
  }
  static std::string Dataset() { return (*dir_ / "sim").string(); }

  static fs::path* dir_;
  static std::string* db_;
  std::ostringstream out_, err_;
};
fs::path* EvalTerrainCommandTest::dir_ = nullptr;
std::string* EvalTerrainCommandTest::db_ = nullptr;

TEST_F(EvalTerrainCommandTest, TerrainJsonAlignsFramesAndSplitsErrorsByFaceOrientation) {
  const std::string png = (*dir_ / "errors.png").string();
  ASSERT_EQ(Run({"terrain", "--dataset", Dataset(), "--db", *db_, "--map", "lab", "--json",
                 "--samples-per-m2", "2000", "--error-map", png}),
            0)
      << err_.str();
  const auto j = nlohmann::json::parse(out_.str());
  // T_gt_map is the inverse of the -30 degree turn; the keyframes fit it exactly.
  EXPECT_NEAR(j["alignment"]["yaw_deg"].get<double>(), -30.0, 1e-6);
  EXPECT_EQ(j["alignment"]["associated"], 11);
  EXPECT_LT(j["alignment"]["rmse_m"].get<double>(), 1e-6);
  ASSERT_EQ(j["rooms"].size(), 1u);  // The corridor has no terrain.
  EXPECT_EQ(j["rooms"][0]["label"], "lab");
  const auto& overall = j["overall"];
  // Horizontal faces: 5 mm noise (mean |N| = 4 mm) against scan points every 2 cm (0.77 cm on
  // average to the nearest for a point on the surface): about 0.9 cm.
  EXPECT_GT(overall["horizontal"]["mean_m"].get<double>(), 0.004);
  EXPECT_LT(overall["horizontal"]["mean_m"].get<double>(), 0.013);
  // Near-vertical faces (risers, platform edge, wall faces bridged by one 2 cm cell) are worse.
  EXPECT_GT(overall["vertical"]["count"].get<int>(), 0);
  EXPECT_GT(overall["vertical"]["mean_m"].get<double>(),
            overall["horizontal"]["mean_m"].get<double>());
  EXPECT_GE(overall["all"]["p90_m"].get<double>(), overall["all"]["mean_m"].get<double>());
  // 2000 samples per m^2 of a ~10 m^2 mesh (floor, platform, steps, wall tops and faces).
  EXPECT_NEAR(overall["all"]["count"].get<double>(),
              2000 * j["rooms"][0]["mesh_area_m2"].get<double>(), 1.0);
  std::ifstream image(png, std::ios::binary);
  char magic[4] = {};
  image.read(magic, 4);
  EXPECT_EQ(std::string(magic + 1, 3), "PNG");

  // Stairs region: the flight (x 1.0 .. 1.9) with 0.5 m landings, 1.4 m wide: far fewer samples.
  ASSERT_EQ(Run({"terrain", "--dataset", Dataset(), "--db", *db_, "--map", "lab", "--json",
                 "--samples-per-m2", "2000", "--region", "stairs"}),
            0)
      << err_.str();
  const auto stairs = nlohmann::json::parse(out_.str());
  EXPECT_LT(stairs["overall"]["all"]["count"].get<int>(), overall["all"]["count"].get<int>() / 2);
  EXPECT_GT(stairs["overall"]["vertical"]["count"].get<int>(), 0);

  // A denser scan resampled from scene.json (1 cm on every face instead of surfaces.ply's 2 cm on
  // tops and 5 cm on sides) lowers the floor that the scan spacing puts under the vertical error.
  ASSERT_EQ(Run({"terrain", "--dataset", Dataset(), "--db", *db_, "--map", "lab", "--json",
                 "--samples-per-m2", "2000", "--scan-spacing", "0.01"}),
            0)
      << err_.str();
  const auto dense = nlohmann::json::parse(out_.str());
  EXPECT_GT(dense["groundtruth_points"].get<int>(), 2 * j["groundtruth_points"].get<int>());
  EXPECT_LT(dense["overall"]["vertical"]["mean_m"].get<double>(),
            overall["vertical"]["mean_m"].get<double>() - 0.005);

  ASSERT_EQ(Run({"terrain", "--dataset", Dataset(), "--db", *db_, "--map", "lab",
                 "--samples-per-m2", "500"}),
            0);
  EXPECT_THAT(out_.str(), HasSubstr("room 0 (lab, floor 0"));
  EXPECT_THAT(out_.str(), HasSubstr("all rooms:"));
}

TEST_F(EvalTerrainCommandTest, TraversabilityJsonHasEveryMethodAtEveryThreshold) {
  const std::string outcome_png = (*dir_ / "outcome.png").string();
  ASSERT_EQ(Run({"traversability", "--dataset", Dataset(), "--db", *db_, "--map", "lab", "--json",
                 "--gt-resolution", "0.02", "--outcome-map", outcome_png}),
            0)
      << err_.str();
  const auto j = nlohmann::json::parse(out_.str());
  EXPECT_EQ(j["stride_m"], 0.2);
  EXPECT_EQ(j["step_height_m"], 0.2);
  EXPECT_EQ(j["outcome_map"], outcome_png);
  std::ifstream png(outcome_png, std::ios::binary);
  char magic[8] = {};
  png.read(magic, 8);
  EXPECT_EQ(std::string(magic + 1, 3), "PNG");
  for (const char* method : {"step", "step_margin", "normals"}) {
    const auto& m = j["methods"][method];
    ASSERT_EQ(m["thresholds"].size(), 9u) << method;
    for (const auto& t : m["thresholds"]) {
      EXPECT_EQ(t["true_positive"].get<int>() + t["false_positive"].get<int>() +
                    t["false_negative"].get<int>() + t["true_negative"].get<int>(),
                m["evaluated_cells"].get<int>());
    }
    // The terrain is the ground truth resampled: nearly all the lab's surface is known.
    EXPECT_GT(m["coverage"].get<double>(), 0.95) << method;
    ASSERT_EQ(m["rooms"].size(), 1u);
  }
  // With near-exact heights the step method reproduces the labels (16 cm rises < h* = 20 cm,
  // walls > h* within s*) at every threshold; the paper's eq. 3 margin only at low ones: a tread
  // beside a 16 cm riser scores 0.2 there.
  const auto& step = j["methods"]["step"]["thresholds"];
  const auto& margin = j["methods"]["step_margin"]["thresholds"];
  for (size_t k = 0; k < 9; ++k) EXPECT_GT(step[k]["f_score"].get<double>(), 0.9) << k;
  EXPECT_GT(step[4]["f_score"].get<double>(), margin[4]["f_score"].get<double>());
  // The normals baseline calls the 16 cm risers steep, so its recall is lower.
  EXPECT_LT(j["methods"]["normals"]["thresholds"][0]["recall"].get<double>(),
            step[0]["recall"].get<double>());
}

TEST_F(EvalTerrainCommandTest, SingleSubmapsAreScoredBeforeFusion) {
  ASSERT_EQ(Run({"terrain", "--dataset", Dataset(), "--db", *db_, "--map", "lab", "--json",
                 "--samples-per-m2", "2000", "--submaps"}),
            0)
      << err_.str();
  const auto j = nlohmann::json::parse(out_.str());
  ASSERT_TRUE(j.contains("single_submaps"));
  EXPECT_EQ(j["single_submaps"]["submaps"], 11);
  EXPECT_GT(j["single_submaps"]["horizontal"]["count"].get<int>(), 10000);
  // The submaps' heights are noisier (1 cm) than the fused room's (5 mm): on the treads, where
  // noise rather than the risers sets the error, the fused terrain is the better one.
  EXPECT_LT(j["overall"]["horizontal"]["mean_m"].get<double>(),
            j["single_submaps"]["horizontal"]["mean_m"].get<double>());
  // Without --submaps nothing of the kind is reported; a map without submaps says so.
  ASSERT_EQ(Run({"terrain", "--dataset", Dataset(), "--db", *db_, "--map", "lab", "--json",
                 "--samples-per-m2", "500"}),
            0);
  EXPECT_FALSE(nlohmann::json::parse(out_.str()).contains("single_submaps"));
}

// `exosense terrain` on the same store: the pictures and mesh people look at.
TEST_F(EvalTerrainCommandTest, TerrainCommandWritesPngAndPlyOfARoom) {
  const auto terrain = [&](std::vector<std::string> args) {
    out_.str("");
    err_.str("");
    return RunTerrainCommand(args, out_, err_);
  };
  ASSERT_EQ(terrain({"--db", *db_, "--map", "lab"}), 0) << err_.str();
  EXPECT_THAT(out_.str(), HasSubstr("1 rooms with terrain"));
  EXPECT_THAT(out_.str(), HasSubstr("room 0 (lab, floor 0"));

  const std::string png = (*dir_ / "trav.png").string(), ply = (*dir_ / "room.ply").string();
  ASSERT_EQ(terrain({"--db", *db_, "--map", "lab", "--room", "0", "--layer", "traversability",
                     "--step", "0.1", "--png", png, "--ply", ply, "--json"}),
            0)
      << err_.str();
  const auto j = nlohmann::json::parse(out_.str());
  EXPECT_EQ(j["room"]["step_height_m"], 0.1);
  EXPECT_EQ(j["room"]["score"], "probability");
  EXPECT_GT(j["room"]["known_cells"].get<int>(), 20000);
  // About two triangles per known cell of the 2 cm grid.
  EXPECT_GT(j["room"]["triangles"].get<int>(), j["room"]["known_cells"].get<int>());
  const auto head = [](const std::string& path, size_t n) {
    std::ifstream in(path, std::ios::binary);
    std::string bytes(n, '\0');
    in.read(bytes.data(), static_cast<std::streamsize>(n));
    return bytes;
  };
  EXPECT_EQ(head(png, 4), "\x89PNG");
  EXPECT_EQ(head(ply, 4), "ply\n");
  ASSERT_EQ(terrain({"--db", *db_, "--map", "lab", "--room", "0", "--png", png}), 0);
  EXPECT_THAT(out_.str(), HasSubstr("png: "));

  // Bad input: the problem named, nothing written.
  EXPECT_EQ(terrain({"--db", *db_, "--map", "lab", "--room", "1", "--png", png}), 1);
  EXPECT_THAT(err_.str(), HasSubstr("no room 1 with terrain"));
  EXPECT_EQ(terrain({"--db", *db_, "--map", "lab", "--png", png}), 2);
  EXPECT_THAT(err_.str(), HasSubstr("need --room"));
  EXPECT_EQ(terrain({"--db", *db_, "--map", "lab", "--room", "0", "--layer", "slope"}), 2);
  EXPECT_EQ(terrain({"--db", *db_, "--map", "lab", "--score", "median"}), 2);
  EXPECT_EQ(terrain({"--db", *db_, "--map", "lab", "--version", "x"}), 2);
  EXPECT_EQ(terrain({"--db", *db_, "--map", "kitchen"}), 1);
  EXPECT_EQ(terrain({"--db", (*dir_ / "none.db").string(), "--map", "lab"}), 1);
  EXPECT_EQ(terrain({"--db", *db_, "--map", "lab", "--room", "0", "--ply",
                     (*dir_ / "no" / "such" / "dir.ply").string()}),
            1);
}

TEST_F(EvalTerrainCommandTest, UsageListsBothOperationsAndTheirFlags) {
  ASSERT_EQ(Run({"--help"}), 0);
  EXPECT_THAT(out_.str(), HasSubstr("terrain"));
  EXPECT_THAT(out_.str(), HasSubstr("traversability"));
  ASSERT_EQ(Run({"terrain", "--help"}), 0);
  EXPECT_THAT(out_.str(), HasSubstr("--error-map"));
  EXPECT_THAT(out_.str(), HasSubstr("--region"));
  ASSERT_EQ(Run({"traversability", "--help"}), 0);
  EXPECT_THAT(out_.str(), HasSubstr("--stride"));
  EXPECT_THAT(out_.str(), HasSubstr("--step"));
}

TEST_F(EvalTerrainCommandTest, BadInputNamesTheProblem) {
  const std::vector<std::string> base = {"--db", *db_, "--map", "lab"};
  auto with = [&](std::vector<std::string> args) {
    args.insert(args.end(), base.begin(), base.end());
    return args;
  };
  EXPECT_EQ(Run(with({"terrain", "--dataset", (*dir_ / "nope").string()})), 1);
  EXPECT_THAT(err_.str(), HasSubstr("nope' does not exist"));
  EXPECT_EQ(Run({"terrain", "--dataset", Dataset(), "--db", *db_, "--map", "kitchen"}), 1);
  EXPECT_THAT(err_.str(), HasSubstr("map 'kitchen' not found"));
  EXPECT_EQ(Run({"traversability", "--dataset", Dataset(), "--db", *db_, "--map", "bare"}), 1);
  EXPECT_THAT(err_.str(), HasSubstr("no rooms with terrain"));
  EXPECT_EQ(
      Run({"terrain", "--dataset", Dataset(), "--db", (*dir_ / "x.db").string(), "--map", "lab"}),
      1);
  EXPECT_THAT(err_.str(), HasSubstr("x.db' does not exist"));
  EXPECT_EQ(Run(with({"terrain", "--dataset", Dataset(), "--version", "99"})), 1);
  EXPECT_EQ(Run(with({"terrain", "--dataset", Dataset(), "--region", "kitchen"})), 2);
  EXPECT_THAT(err_.str(), HasSubstr("--region"));
  EXPECT_EQ(Run(with({"traversability", "--dataset", Dataset(), "--stride", "-1"})), 2);
  EXPECT_EQ(Run(with({"traversability", "--dataset", Dataset(), "--outcome-threshold", "1"})), 2);
  EXPECT_THAT(err_.str(), HasSubstr("--outcome-threshold"));
  EXPECT_EQ(Run(with({"terrain", "--dataset", Dataset(), "--version", "x"})), 2);
  EXPECT_EQ(Run(with({"terrain", "--dataset", Dataset(), "--scan-spacing", "1"})), 2);
  EXPECT_EQ(Run({"terrain", "--dataset", Dataset()}), 2);  // Required flags.

  // A dataset without its scan.
  const fs::path copy = *dir_ / "noscan";
  fs::create_directories(copy);
  fs::copy_file(*dir_ / "sim" / "scene.json", copy / "scene.json");
  fs::copy_file(*dir_ / "sim" / "groundtruth.txt", copy / "groundtruth.txt");
  EXPECT_EQ(Run(with({"terrain", "--dataset", copy.string(), "--session", "1"})), 1);
  EXPECT_THAT(err_.str(), HasSubstr("surfaces.ply"));
}

}  // namespace
}  // namespace exo::cli
