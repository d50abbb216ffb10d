// `exosense eval odometry` on small TUM files written by the test: the JSON numbers against
// hand-computed values, the text output, the plot and the errors.
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include <gtest/gtest.h>

#include "clients/cli/commands.h"
#include "core/status_testing.h"
#include "core/trajectory.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;

class EvalCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("exo_eval_cli_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // Ground truth: 10 m along x at 1 m/s, 10 Hz (101 poses). Estimate: the same motion 10% too
    // long, expressed in another world frame (rotated 90 degrees about z and shifted).
    const core::SE3 T_est_gt(
        Eigen::Quaterniond(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ())),
        Eigen::Vector3d(4, -2, 1));
    core::Trajectory gt, est;
    for (int k = 0; k <= 100; ++k) {
      const Eigen::Vector3d p(0.1 * k, 0, 0);
      gt.push_back({100.0 + 0.1 * k, core::SE3(Eigen::Quaterniond::Identity(), p)});
      est.push_back(
          {100.0 + 0.1 * k, T_est_gt * core::SE3(Eigen::Quaterniond::Identity(), 1.1 * p)});
    }
    gt_ = Path("gt.txt");
    est_ = Path("est.txt");
    EXO_ASSERT_OK(core::WriteTumTrajectory(gt_, gt));
    EXO_ASSERT_OK(core::WriteTumTrajectory(est_, est));
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  int Run(std::vector<std::string> args) {
    out_.str("");
    err_.str("");
    return RunEvalCommand(args, out_, err_);
  }

  fs::path dir_;
  std::string gt_, est_;
  std::ostringstream out_, err_;
};

TEST_F(EvalCommandTest, JsonHasAteAndRpeAtEachDistanceAndTimeDelta) {
  ASSERT_EQ(Run({"odometry", "--gt", gt_, "--est", est_, "--delta-s", "1", "--json"}), 0)
      << err_.str();
  const auto j = nlohmann::json::parse(out_.str());
  EXPECT_EQ(j["groundtruth"]["file"], gt_);
  EXPECT_EQ(j["groundtruth"]["poses"], 101);
  EXPECT_NEAR(j["groundtruth"]["path_length_m"].get<double>(), 10.0, 1e-6);
  EXPECT_EQ(j["associated"], 101);
  EXPECT_EQ(j["alignment"], "se3");
  // ATE: the best rigid fit of a line 10% too long centres it, leaving 0.1 |x - 5 m|; the RMS of
  // |x - 5| over x = 0, 0.1, ..., 10 is sqrt((101^2 - 1) / 12) * 0.1 m.
  const double ate = 0.1 * std::sqrt((101.0 * 101.0 - 1.0) / 12.0) * 0.1;
  EXPECT_NEAR(j["ate"]["rmse_m"].get<double>(), ate, 1e-6);
  EXPECT_NEAR(j["ate"]["max_m"].get<double>(), 0.5, 1e-6);
  EXPECT_NEAR(j["ate"]["median_m"].get<double>(), 0.25, 1e-6);
  EXPECT_EQ(j["ate"]["scale"], 1.0);

  // Default distances 1 m and 5 m, then the 1 s delta.
  ASSERT_EQ(j["rpe"].size(), 3u);
  for (int k = 0; k < 2; ++k) {
    const auto& rpe = j["rpe"][k];
    const double d = k == 0 ? 1.0 : 5.0;
    EXPECT_EQ(rpe["mode"], "distance");
    EXPECT_EQ(rpe["delta_m"], d);
    // Every start up to 10 - d m has its pair exactly d further (error 0.1 d); the last starts
    // pair with the final pose within 20% of d (shorter, so smaller errors).
    EXPECT_GE(rpe["pairs"].get<int>(), static_cast<int>(std::lround((10 - d) * 10)) + 1);
    EXPECT_NEAR(rpe["translation"]["median_m"].get<double>(), 0.1 * d, 1e-9);
    EXPECT_NEAR(rpe["translation"]["max_m"].get<double>(), 0.1 * d, 1e-9);
    EXPECT_LE(rpe["translation"]["rmse_percent"].get<double>(), 10.0 + 1e-7);
    EXPECT_GT(rpe["translation"]["rmse_percent"].get<double>(), 9.5);
    EXPECT_NEAR(rpe["rotation"]["rmse_deg"].get<double>(), 0.0, 1e-6);
    EXPECT_TRUE(rpe["rotation"].contains("mean_deg_per_m"));
  }
  const auto& by_time = j["rpe"][2];
  EXPECT_EQ(by_time["mode"], "time");
  EXPECT_EQ(by_time["delta_s"], 1.0);
  EXPECT_EQ(by_time["pairs"], 91);
  EXPECT_NEAR(by_time["translation"]["rmse_m"].get<double>(), 0.1, 1e-9);
  EXPECT_NEAR(by_time["translation"]["mean_m"].get<double>(), 0.1, 1e-9);
  EXPECT_FALSE(by_time["translation"].contains("rmse_percent"));
}

TEST_F(EvalCommandTest, Sim3RecoversTheScaleForAteAndRpe) {
  ASSERT_EQ(Run({"odometry", "--gt", gt_, "--est", est_, "--sim3", "--delta-m", "2", "--json"}), 0)
      << err_.str();
  const auto j = nlohmann::json::parse(out_.str());
  EXPECT_EQ(j["alignment"], "sim3");
  EXPECT_NEAR(j["ate"]["scale"].get<double>(), 1 / 1.1, 1e-9);
  EXPECT_NEAR(j["ate"]["rmse_m"].get<double>(), 0.0, 1e-9);
  ASSERT_EQ(j["rpe"].size(), 1u);
  EXPECT_NEAR(j["rpe"][0]["translation"]["max_m"].get<double>(), 0.0, 1e-9);
}

TEST_F(EvalCommandTest, TextOutputAndPlot) {
  const std::string plot = Path("top.png");
  ASSERT_EQ(Run({"odometry", "--gt", gt_, "--est", est_, "--plot", plot, "--plot-errors"}), 0)
      << err_.str();
  const std::string text = out_.str();
  EXPECT_NE(text.find("ATE (SE3 alignment): RMSE 0.2915 m"), std::string::npos) << text;
  EXPECT_NE(text.find("RPE at 1 m ("), std::string::npos) << text;
  EXPECT_NE(text.find("RPE at 5 m ("), std::string::npos) << text;
  EXPECT_NE(text.find("plot: " + plot), std::string::npos) << text;
  ASSERT_TRUE(fs::exists(plot));
  EXPECT_GT(fs::file_size(plot), 1000u);
}

// As in TUM's fr2/desk ground truth: a pose repeats the time of the one before. Taken, with a
// warning naming the file and line, as TUM's tools and evo take it.
TEST_F(EvalCommandTest, RepeatedGroundTruthTimestampsAreAcceptedWithAWarning) {
  {
    std::ifstream in(gt_);
    std::ofstream out(Path("repeated.txt"));
    int line = 0;
    for (std::string text; std::getline(in, text);) {
      out << text << "\n";
      if (++line == 11) out << text << "\n";  // The 10th pose again (after the header line).
    }
  }
  ASSERT_EQ(Run({"odometry", "--gt", Path("repeated.txt"), "--est", est_, "--json"}), 0)
      << err_.str();
  EXPECT_NE(err_.str().find("warning: " + Path("repeated.txt") + ":12: 1 pose repeats"),
            std::string::npos)
      << err_.str();
  const nlohmann::json json = nlohmann::json::parse(out_.str());
  EXPECT_EQ(json["groundtruth"]["poses"], 101) << json.dump();
  EXPECT_EQ(json["associated"], 101) << json.dump();
}

TEST_F(EvalCommandTest, ErrorsNameTheFileOrFlag) {
  EXPECT_EQ(Run({"odometry", "--gt", Path("missing.txt"), "--est", est_}), 1);
  EXPECT_NE(err_.str().find("missing.txt"), std::string::npos) << err_.str();

  {
    std::ofstream bad(Path("bad.txt"));
    bad << "0 1 2 3\n";
  }
  EXPECT_EQ(Run({"odometry", "--gt", gt_, "--est", Path("bad.txt")}), 1);
  EXPECT_NE(err_.str().find("bad.txt:1"), std::string::npos) << err_.str();

  // A path of 10 m has no 50 m pairs.
  EXPECT_EQ(Run({"odometry", "--gt", gt_, "--est", est_, "--delta-m", "1,50"}), 1);
  EXPECT_NE(err_.str().find("RPE at 50 m"), std::string::npos) << err_.str();
  EXPECT_NE(err_.str().find("only 10.000 m long"), std::string::npos) << err_.str();
  EXPECT_NE(err_.str().find(gt_), std::string::npos) << err_.str();

  // Timestamps 50 ms off never associate within the default 20 ms.
  auto shifted = core::ReadTumTrajectory(est_);
  EXO_ASSERT_OK(shifted);
  for (auto& p : *shifted) p.timestamp_s += 0.05;
  EXO_ASSERT_OK(core::WriteTumTrajectory(Path("late.txt"), *shifted));
  EXPECT_EQ(Run({"odometry", "--gt", gt_, "--est", Path("late.txt")}), 1);
  EXPECT_NE(err_.str().find("late.txt"), std::string::npos) << err_.str();
  EXPECT_NE(err_.str().find("associated"), std::string::npos) << err_.str();

  EXPECT_EQ(Run({"odometry", "--gt", gt_, "--est", est_, "--delta-m", "1,x"}), 2);
  EXPECT_NE(err_.str().find("--delta-m"), std::string::npos) << err_.str();
  EXPECT_EQ(Run({"odometry", "--gt", gt_, "--est", est_, "--delta-s", "-1"}), 2);
  EXPECT_EQ(Run({"odometry", "--est", est_}), 2);
  EXPECT_NE(err_.str().find("--gt"), std::string::npos) << err_.str();
  EXPECT_EQ(Run({"odometry", "--gt", gt_, "--est", est_, "--plot-errors"}), 2);
  EXPECT_EQ(Run({"terrain"}), 2);
  EXPECT_EQ(Run({}), 2);
  EXPECT_EQ(Run({"--help"}), 0);
  EXPECT_EQ(Run({"odometry", "--help"}), 0);
  EXPECT_NE(out_.str().find("--delta-m"), std::string::npos);
}

}  // namespace
}  // namespace exo::cli
