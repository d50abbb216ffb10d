// `exosense run` through its command function on a short simulated walk: the pose stream, the
// terrain window stream and the summary a controller and a person read, and what it refuses.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "clients/cli/commands.h"
#include "core/status_testing.h"
#include "core/trajectory.h"
#include "sim/sequence_writer.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;

class RunCommandTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("exo_run_cli_" + std::to_string(getpid())));
    fs::remove_all(*dir_);
    sim::SimOptions options;
    options.scene = "flat-small";
    options.duration_s = 3.0;
    options.point_cloud = false;
    options.out_dir = (*dir_ / "walk").string();
    EXO_ASSERT_OK(sim::SimulateSequence(options));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  int Run(const std::vector<std::string>& args) {
    out_.str("");
    err_.str("");
    return RunRunCommand(args, out_, err_);
  }
  static std::string Walk() { return (*dir_ / "walk").string(); }

  static fs::path* dir_;
  std::ostringstream out_, err_;
};

fs::path* RunCommandTest::dir_ = nullptr;

TEST_F(RunCommandTest, WritesThePoseAndTerrainStreamsAndASummary) {
  const std::string poses = (*dir_ / "poses.txt").string();
  const std::string terrain = (*dir_ / "terrain").string();
  const std::string status = (*dir_ / "status.json").string();
  ASSERT_EQ(Run({"--dataset", Walk(), "--db", (*dir_ / "unit.db").string(), "--map", "home",
                 "--rate", "max", "--cameras", "rgbd_d435i", "--pose-out", poses, "--terrain-out",
                 terrain, "--status-json", status, "--json", "--quiet"}),
            0)
      << err_.str();
  const auto summary = nlohmann::json::parse(out_.str());
  EXPECT_GT(summary["version_id"].get<int>(), 0);
  EXPECT_GT(summary["keyframes"].get<int>(), 3);
  EXPECT_EQ(summary["frames_dropped"], 0);  // Paced: nothing dropped.
  EXPECT_EQ(summary["rate"], "max");
  // One pose line per frame set, readable as a TUM trajectory.
  StatusOr<core::Trajectory> written = core::ReadTumTrajectory(poses);
  EXO_ASSERT_OK(written);
  EXPECT_EQ(written->size(), summary["frame_sets"].get<size_t>());
  // The window around the body: a PNG of its cells, its geometry, one log line per refresh.
  const cv::Mat png = cv::imread(terrain + "/window.png", cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(png.empty());
  const auto window = nlohmann::json::parse(std::ifstream(terrain + "/window.json"));
  EXPECT_EQ(png.cols, window["size"][0].get<int>());
  EXPECT_EQ(png.rows, window["size"][1].get<int>());
  EXPECT_GT(window["known_cells"].get<int>(), 0);
  std::ifstream log(terrain + "/windows.csv");
  size_t lines = 0;
  for (std::string line; std::getline(log, line);) ++lines;
  EXPECT_EQ(lines, 1 + summary["window"]["refreshes"].get<size_t>());
  EXPECT_TRUE(fs::exists(status));
}

TEST_F(RunCommandTest, BadFlagsAreUsageErrorsThatNameTheProblem) {
  const std::string db = (*dir_ / "bad.db").string();
  EXPECT_EQ(Run({"--dataset", Walk(), "--db", db, "--map", "h", "--rate", "fast"}), 2);
  EXPECT_NE(err_.str().find("--rate must be a factor > 0 or max, got 'fast'"), std::string::npos)
      << err_.str();
  EXPECT_EQ(Run({"--dataset", Walk(), "--db", db, "--map", "h", "--rate", "0"}), 2);
  EXPECT_EQ(Run({"--dataset", Walk(), "--map", "h"}), 2);
  EXPECT_NE(err_.str().find("exactly one of --db"), std::string::npos) << err_.str();
  EXPECT_EQ(Run({"--dataset", Walk(), "--db", db, "--map", "h", "--queue", "/tmp/q"}), 2);
  EXPECT_NE(err_.str().find("--queue needs --server"), std::string::npos) << err_.str();
  EXPECT_EQ(Run({"--dataset", Walk(), "--db", db, "--map", "h", "--fixes", "f.txt"}), 2);
  EXPECT_NE(err_.str().find("need --localize"), std::string::npos) << err_.str();
  EXPECT_EQ(
      Run({"--dataset", Walk(), "--db", db, "--map", "h", "--cameras", "nope", "--rate", "max"}),
      1);
  EXPECT_NE(err_.str().find("no camera stream named 'nope'"), std::string::npos) << err_.str();
  // Localising against a home that has no map yet says so.
  EXPECT_EQ(Run({"--dataset", Walk(), "--db", db, "--map", "new-home", "--localize"}), 1);
  EXPECT_NE(err_.str().find("--localize"), std::string::npos) << err_.str();
  EXPECT_EQ(Run({"--dataset", (*dir_ / "missing").string(), "--db", db, "--map", "h"}), 1);
}

}  // namespace
}  // namespace exo::cli
