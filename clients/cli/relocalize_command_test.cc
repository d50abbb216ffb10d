// `exosense relocalize`, `localize` and `vocab` through their command functions, on a map the
// test makes with `exosense map` from 7-Scenes RedKitchen (real SQLite file, real images).
#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include <gtest/gtest.h>

#include "clients/cli/commands.h"
#include "core/status_testing.h"
#include "core/trajectory.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;

const std::string kKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";
const std::vector<std::string> kKitchenFlags = {"--depth-factor", "1000", "--intrinsics",
                                                "525,525,320,240", "--quiet"};

class RelocalizeCommandTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("exo_reloc_cli_" + std::to_string(getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_);
    std::ostringstream out, err;
    std::vector<std::string> args = {"--dataset", kKitchen,  "--db",      Db(),
                                     "--map",     "kitchen", "--poses",   "groundtruth",
                                     "--frames",  "0:300",   "--terrain", "off"};
    args.insert(args.end(), kKitchenFlags.begin(), kKitchenFlags.end());
    ASSERT_EQ(RunMapCommand(args, out, err), 0) << err.str();
    args = {"--dataset",   kKitchen,   "--db",  Db(),        "--map", "plain",        "--poses",
            "groundtruth", "--frames", "0:100", "--terrain", "off",   "--vocabulary", "none"};
    args.insert(args.end(), kKitchenFlags.begin(), kKitchenFlags.end());
    ASSERT_EQ(RunMapCommand(args, out, err), 0) << err.str();
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static std::string Db() { return (*dir_ / "map.db").string(); }

  int Run(int (*command)(const std::vector<std::string>&, std::ostream&, std::ostream&),
          std::vector<std::string> args, bool kitchen_flags = true) {
    if (kitchen_flags) args.insert(args.end(), kKitchenFlags.begin(), kKitchenFlags.end());
    out_.str("");
    err_.str("");
    return command(args, out_, err_);
  }

  static fs::path* dir_;
  std::ostringstream out_, err_;
};

fs::path* RelocalizeCommandTest::dir_ = nullptr;

TEST_F(RelocalizeCommandTest, RelocalizesMappedFramesNearGroundTruthAndRefusesOthers) {
  ASSERT_EQ(Run(&RunRelocalizeCommand, {"--db", Db(), "--map", "kitchen", "--dataset", kKitchen,
                                        "--frames", "100:1000", "--every", "100", "--json"}),
            0)
      << err_.str();
  const auto j = nlohmann::json::parse(out_.str());
  const auto& frames = j["frames"];
  ASSERT_EQ(frames.size(), 9u);  // 100, 200, ..., 900.
  int refused = 0;
  for (const auto& f : frames) {
    const size_t frame = f["frame"];
    if (frame <= 200) {
      // Inside the mapped range: localised within the 5 cm / 3 degrees.
      ASSERT_TRUE(f["localised"].get<bool>()) << frame << ": " << f.dump();
      EXPECT_LT(f["error_m"].get<double>(), 0.05) << frame;
      EXPECT_LT(f["error_deg"].get<double>(), 3.0) << frame;
      EXPECT_EQ(f["pose"].size(), 8u);  // TUM order: t tx ty tz qx qy qz qw.
    } else if (f["localised"].get<bool>()) {
      // Later frames see parts of the kitchen frames 0-300 saw only partly (600 is fixed): a fix
      // there must still be right.
      EXPECT_LT(f["error_m"].get<double>(), 0.10) << frame;
    } else {
      ++refused;
      EXPECT_FALSE(f.at("reason").get<std::string>().empty()) << frame;
    }
  }
  // Frames 500-800 mostly see places frames 0-300 did not (measured: 600 alone is fixed).
  EXPECT_GE(refused, 4);
  EXPECT_EQ(j["summary"]["wrong_over_25cm_5deg"], 0);
  EXPECT_EQ(j["summary"]["queried"], 9);

  // Text output: one line per frame and a summary.
  ASSERT_EQ(Run(&RunRelocalizeCommand,
                {"--db", Db(), "--map", "kitchen", "--dataset", kKitchen, "--frames", "100:101"}),
            0);
  EXPECT_NE(out_.str().find("frame 100 "), std::string::npos) << out_.str();
  EXPECT_NE(out_.str().find("summary: "), std::string::npos);
}

// A map in a frame of its own (as one built from odometry is): the kitchen's ground truth moved
// 2 m and turned 90 degrees about the vertical. Scored against the raw truth every fix would be
// 2 m off; relocalize first aligns the map's keyframes to their recording's truth (issue 24).
TEST_F(RelocalizeCommandTest, AMapInAFrameOfItsOwnIsScoredAfterAligningItToTheTruth) {
  StatusOr<core::Trajectory> truth = core::ReadTumTrajectory(kKitchen + "/groundtruth.txt");
  EXO_ASSERT_OK(truth);
  const core::SE3 T_map_truth(
      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY())),
      Eigen::Vector3d(2.0, 0.3, -1.0));
  for (core::StampedPose& pose : *truth) pose.T_world_body = T_map_truth * pose.T_world_body;
  const std::string moved = (*dir_ / "moved.txt").string();
  EXO_ASSERT_OK(core::WriteTumTrajectory(moved, *truth));
  ASSERT_EQ(
      Run(&RunMapCommand, {"--dataset", kKitchen, "--db", Db(), "--map", "moved", "--poses", moved,
                           "--frames", "0:300", "--terrain", "off", "--loop-closure", "off"}),
      0)
      << err_.str();
  ASSERT_EQ(Run(&RunRelocalizeCommand, {"--db", Db(), "--map", "moved", "--dataset", kKitchen,
                                        "--frames", "100:300", "--every", "50", "--json"}),
            0)
      << err_.str();
  const auto j = nlohmann::json::parse(out_.str());
  const auto& summary = j["summary"];
  ASSERT_TRUE(summary.contains("truth_alignment")) << summary.dump();
  EXPECT_EQ(summary["truth_alignment"]["basis"], "keyframes");
  EXPECT_LT(summary["truth_alignment"]["rms_m"].get<double>(), 1e-6);  // A rigid move only.
  EXPECT_EQ(summary["localised"], summary["queried"]);
  // The same fixes as against the kitchen map in the truth's own frame: within 5 cm / 3 degrees
  // (the first test's bound), none wrong.
  EXPECT_EQ(summary["within_5cm_3deg"], summary["localised"]) << summary.dump();
  EXPECT_EQ(summary["wrong_over_25cm_5deg"], 0);
}

TEST_F(RelocalizeCommandTest, LocalizeWritesTheFusedTrajectoryWithoutWrongFixes) {
  const std::string traj = (*dir_ / "loc.txt").string();
  const std::string fixes = (*dir_ / "fixes.txt").string();
  ASSERT_EQ(Run(&RunLocalizeCommand, {"--db", Db(), "--map", "kitchen", "--dataset", kKitchen,
                                      "--frames", "0:400", "--every", "20", "--poses",
                                      "groundtruth", "--out", traj, "--fixes", fixes, "--json"}),
            0)
      << err_.str();
  const auto j = nlohmann::json::parse(out_.str());
  EXPECT_EQ(j["frames"], 20);
  EXPECT_GE(j["fixes_accepted"].get<int>(), 5);  // Frames 0-300 are mapped.
  EXPECT_EQ(j["wrong_accepted_fixes"], 0);
  EXPECT_LT(j["fused_rmse_m"].get<double>(), 0.05);
  StatusOr<core::Trajectory> written = core::ReadTumTrajectory(traj);
  EXO_ASSERT_OK(written);
  EXPECT_EQ(written->size(), j["localised_frames"].get<size_t>());
  // One body pose per accepted fix, each within 25 cm of the fused pose at its time.
  StatusOr<core::Trajectory> fix_poses = core::ReadTumTrajectory(fixes);
  EXO_ASSERT_OK(fix_poses);
  EXPECT_EQ(fix_poses->size(), j["fixes_accepted"].get<size_t>());
  for (const core::StampedPose& p : *fix_poses) {
    StatusOr<core::SE3> fused = core::InterpolatePose(*written, p.timestamp_s);
    if (fused.ok()) {
      EXPECT_LT((fused->translation() - p.T_world_body.translation()).norm(), 0.25);
    }
  }
}

TEST_F(RelocalizeCommandTest, BadInputGetsClearErrors) {
  EXPECT_EQ(Run(&RunRelocalizeCommand,
                {"--db", (*dir_ / "none.db").string(), "--map", "kitchen", "--dataset", kKitchen}),
            1);
  EXPECT_NE(err_.str().find("does not exist"), std::string::npos) << err_.str();
  EXPECT_EQ(Run(&RunRelocalizeCommand,
                {"--db", Db(), "--map", "kitchen", "--dataset", kKitchen, "--frames", "9:3"}),
            2);
  EXPECT_NE(err_.str().find("--frames"), std::string::npos) << err_.str();
  for (const char* send_depth : {"2", "3"}) {  // Local stores read the depth as it is; 3 never.
    EXPECT_EQ(Run(&RunRelocalizeCommand, {"--db", Db(), "--map", "kitchen", "--dataset", kKitchen,
                                          "--send-depth", send_depth}),
              2);
    EXPECT_NE(err_.str().find("--send-depth is 1, 2 or 4"), std::string::npos) << err_.str();
  }
  EXPECT_EQ(Run(&RunRelocalizeCommand, {"--db", Db(), "--map", "nosuch", "--dataset", kKitchen}),
            1);
  EXPECT_EQ(Run(&RunRelocalizeCommand, {"--db", Db(), "--map", "plain", "--dataset", kKitchen}), 1);
  EXPECT_NE(err_.str().find("no keyframe features"), std::string::npos) << err_.str();
  EXPECT_EQ(Run(&RunRelocalizeCommand,
                {"--db", Db(), "--map", "kitchen", "--dataset", kKitchen, "--intrinsics",
                 "525,x,320,240"},
                /*kitchen_flags=*/false),
            2);
  EXPECT_NE(err_.str().find("not a number"), std::string::npos) << err_.str();
  EXPECT_EQ(Run(&RunLocalizeCommand,
                {"--db", Db(), "--map", "kitchen", "--dataset", kKitchen, "--out",
                 (*dir_ / "x.txt").string(), "--poses", (*dir_ / "missing.txt").string()}),
            1);
}

TEST_F(RelocalizeCommandTest, VocabTrainAndInfo) {
  const fs::path images = *dir_ / "images";
  fs::create_directories(images);
  for (int i = 0; i < 6; ++i) {
    char name[64];
    std::snprintf(name, sizeof(name), "frame-%06d.color.jpg", i * 50);
    fs::copy_file(fs::path(kKitchen) / "rgb" / name, images / name);
  }
  const std::string voc = (*dir_ / "small.voc").string();
  ASSERT_EQ(Run(&RunVocabCommand,
                {"train", "--images", images.string(), "--out", voc, "--levels", "2", "--json",
                 "--quiet"},
                false),
            0)
      << err_.str();
  const auto trained = nlohmann::json::parse(out_.str());
  EXPECT_EQ(trained["images"], 6);
  EXPECT_GT(trained["words"].get<int>(), 10);
  EXPECT_LE(trained["words"].get<int>(), 100);  // k^L = 10^2.
  ASSERT_EQ(Run(&RunVocabCommand, {"info", "--vocabulary", voc}, false), 0) << err_.str();
  EXPECT_EQ(nlohmann::json::parse(out_.str())["words"], trained["words"]);

  const fs::path empty = *dir_ / "empty";
  fs::create_directories(empty);
  EXPECT_EQ(Run(&RunVocabCommand,
                {"train", "--images", empty.string(), "--out", voc + "2", "--quiet"}, false),
            1);
  EXPECT_NE(err_.str().find("too few"), std::string::npos) << err_.str();
  EXPECT_EQ(Run(&RunVocabCommand, {"info", "--vocabulary", Db()}, false), 1);  // Not one.
  EXPECT_EQ(Run(&RunVocabCommand, {"frobnicate"}, false), 2);
}

}  // namespace
}  // namespace exo::cli
