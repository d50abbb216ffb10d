#include "core/trajectory.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::core {
namespace {

constexpr double kPi = 3.14159265358979323846;

using ::testing::HasSubstr;

std::string TempPath(const std::string& name) {
  return (std::filesystem::path(::testing::TempDir()) / name).string();
}

Trajectory TwoPoseTrajectory() {
  Trajectory trajectory(2);
  trajectory[0].timestamp_s = 10.0;
  trajectory[0].T_world_body = SE3::Identity();
  trajectory[1].timestamp_s = 10.2;
  trajectory[1].T_world_body =
      SE3(ExpSO3(Eigen::Vector3d(0, 0, kPi / 2)), Eigen::Vector3d(2.0, 0.0, 1.0));
  return trajectory;
}

TEST(TrajectoryTest, ParsesCommentsBlankLinesAndCrlf) {
  const std::string text =
      "# timestamp tx ty tz qx qy qz qw\n"
      "\n"
      "1305031102.175304 1.3405 0.6266 1.6575 0.6574 0.6126 -0.2949 -0.3248\r\n"
      "   # indented comment\n"
      "\t1305031102.2 +1.0\t2.0 3.0 0 0 0 2\n"
      "1305031102.3 1e-3 -2E2 3 0 0 0.7071067811865476 0.7071067811865476";  // No final newline.
  const StatusOr<Trajectory> trajectory = ParseTumTrajectory(text, "groundtruth.txt");
  EXO_ASSERT_OK(trajectory);
  ASSERT_EQ(trajectory->size(), 3u);
  EXPECT_DOUBLE_EQ((*trajectory)[0].timestamp_s, 1305031102.175304);
  EXPECT_TRUE((*trajectory)[0].T_world_body.translation().isApprox(
      Eigen::Vector3d(1.3405, 0.6266, 1.6575), 1e-15));
  const Eigen::Quaterniond q0 = (*trajectory)[0].T_world_body.rotation();
  const Eigen::Quaterniond expected_q0 =
      Eigen::Quaterniond(-0.3248, 0.6574, 0.6126, -0.2949).normalized();
  EXPECT_TRUE(q0.coeffs().isApprox(expected_q0.coeffs(), 1e-15));
  // qw = 2 is normalised to the identity.
  EXPECT_TRUE(
      (*trajectory)[1].T_world_body.rotation().isApprox(Eigen::Quaterniond::Identity(), 1e-15));
  EXPECT_TRUE((*trajectory)[1].T_world_body.translation().isApprox(Eigen::Vector3d(1, 2, 3)));
  EXPECT_TRUE((*trajectory)[2].T_world_body.translation().isApprox(Eigen::Vector3d(1e-3, -200, 3)));
  EXPECT_NEAR(RotationAngle((*trajectory)[2].T_world_body.rotation()), kPi / 2, 1e-12);
}

TEST(TrajectoryTest, EmptyTextIsEmptyTrajectory) {
  const StatusOr<Trajectory> trajectory = ParseTumTrajectory("# nothing\n\n", "empty.txt");
  EXO_ASSERT_OK(trajectory);
  EXPECT_TRUE(trajectory->empty());
}

struct BadLine {
  std::string text;
  std::string expected_location;
  std::string expected_what;
};

TEST(TrajectoryTest, ParseErrorsNameFileAndLine) {
  const std::string good = "1.0 0 0 0 0 0 0 1\n";
  const BadLine cases[] = {
      {"# header\n" + good + "2.0 0 0 0 0 0 1\n", "gt.txt:3:", "got 7"},
      {good + "2.0 0 0 0 0 0 0 1 9\n", "gt.txt:2:", "got 9"},
      {good + "\n2.0 0 0 x 0 0 0 1\n", "gt.txt:3:", "tz: 'x' is not a number"},
      {good + "2.0 0 0 0.5.1 0 0 0 1\n", "gt.txt:2:", "not a number"},
      {"nan 0 0 0 0 0 0 1\n", "gt.txt:1:", "non-finite"},
      {good + "2.0 inf 0 0 0 0 0 1\n", "gt.txt:2:", "tx: non-finite"},
      {good + "2.0 0 0 0 0 0 0 0\n", "gt.txt:2:", "zero"},
      {good + "0.5 0 0 0 0 0 0 1\n", "gt.txt:2:", "not after the previous"},
      {good + "2.0 0 0 0 0 0 0 1 # trailing comment\n", "gt.txt:2:", "expected 8 numbers"},
  };
  for (const BadLine& c : cases) {
    const StatusOr<Trajectory> trajectory = ParseTumTrajectory(c.text, "gt.txt");
    ASSERT_FALSE(trajectory.ok()) << c.text;
    EXPECT_EQ(trajectory.status().code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(trajectory.status().message(), HasSubstr(c.expected_location)) << c.text;
    EXPECT_THAT(trajectory.status().message(), HasSubstr(c.expected_what)) << c.text;
  }
}

// TUM's fr2/desk ground truth has two poses at one time; TUM's tools and evo take one.
TEST(TrajectoryTest, RepeatedTimestampsKeepTheFirstPoseWithOneWarning) {
  const std::string text =
      "1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n2.0 9 9 9 0 0 0 1\n3.0 2 0 0 0 0 0 1\n"
      "3.0 8 8 8 0 0 0 1\n4.0 3 0 0 0 0 0 1\n";
  std::vector<std::string> warnings;
  const StatusOr<Trajectory> trajectory = ParseTumTrajectory(text, "gt.txt", &warnings);
  EXO_ASSERT_OK(trajectory);
  ASSERT_EQ(trajectory->size(), 4u);
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_EQ((*trajectory)[i].timestamp_s, 1.0 + static_cast<double>(i));
    EXPECT_DOUBLE_EQ((*trajectory)[i].T_world_body.translation().x(), static_cast<double>(i));
  }
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_THAT(warnings[0], HasSubstr("gt.txt:3:"));
  EXPECT_THAT(warnings[0], HasSubstr("2 poses repeat"));
  // Time going backwards is still refused.
  EXPECT_FALSE(ParseTumTrajectory("2.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "gt.txt").ok());
}

TEST(TrajectoryTest, FormatParseRoundTrip) {
  Trajectory trajectory = TwoPoseTrajectory();
  trajectory[0].timestamp_s = 1305031102.175304;
  trajectory[1].timestamp_s = 1305031102.211214;
  const std::string text = FormatTumTrajectory(trajectory);
  EXPECT_THAT(text, HasSubstr("\n1305031102.175304 0.000000000 0.000000000 0.000000000 "));
  const StatusOr<Trajectory> back = ParseTumTrajectory(text, "formatted");
  EXO_ASSERT_OK(back);
  ASSERT_EQ(back->size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ((*back)[i].timestamp_s, trajectory[i].timestamp_s);  // Exact.
    EXPECT_TRUE((*back)[i].T_world_body.IsApprox(trajectory[i].T_world_body, 1e-8));
  }
}

TEST(TrajectoryTest, WriteReadFileRoundTrip) {
  const std::string path = TempPath("trajectory_test_roundtrip.txt");
  const Trajectory trajectory = TwoPoseTrajectory();
  EXO_ASSERT_OK(WriteTumTrajectory(path, trajectory));
  // Writing again truncates rather than appends.
  EXO_ASSERT_OK(WriteTumTrajectory(path, trajectory));
  const StatusOr<Trajectory> back = ReadTumTrajectory(path);
  EXO_ASSERT_OK(back);
  ASSERT_EQ(back->size(), 2u);
  EXPECT_TRUE((*back)[1].T_world_body.IsApprox(trajectory[1].T_world_body, 1e-8));
  std::filesystem::remove(path);
}

TEST(TrajectoryTest, ReadErrorsNameThePath) {
  const std::string path = TempPath("trajectory_test_bad.txt");
  {
    std::ofstream out(path);
    out << "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n3 0 0 0 0 0 0\n";
  }
  const StatusOr<Trajectory> bad = ReadTumTrajectory(path);
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), HasSubstr(path + ":3:"));
  std::filesystem::remove(path);

  const StatusOr<Trajectory> missing = ReadTumTrajectory(TempPath("no_such_trajectory.txt"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("no_such_trajectory.txt"));

  EXPECT_FALSE(WriteTumTrajectory(TempPath("no_such_dir/x.txt"), TwoPoseTrajectory()).ok());
}

TEST(TrajectoryTest, InterpolatePoseMidpoint) {
  const Trajectory trajectory = TwoPoseTrajectory();
  const StatusOr<SE3> mid = InterpolatePose(trajectory, 10.1);
  EXO_ASSERT_OK(mid);
  EXPECT_TRUE(mid->translation().isApprox(Eigen::Vector3d(1.0, 0.0, 0.5), 1e-12));
  EXPECT_NEAR(RotationAngle(mid->rotation()), kPi / 4, 1e-12);

  const StatusOr<SE3> quarter = InterpolatePose(trajectory, 10.05);
  EXO_ASSERT_OK(quarter);
  EXPECT_TRUE(quarter->translation().isApprox(Eigen::Vector3d(0.5, 0.0, 0.25), 1e-12));
  EXPECT_NEAR(RotationAngle(quarter->rotation()), kPi / 8, 1e-12);
}

TEST(TrajectoryTest, InterpolatePoseAtSamplesAndWithinTolerance) {
  const Trajectory trajectory = TwoPoseTrajectory();
  for (const double t : {10.0, 10.0 - 5e-7}) {
    const StatusOr<SE3> pose = InterpolatePose(trajectory, t);
    EXO_ASSERT_OK(pose) << t;
    EXPECT_TRUE(pose->IsApprox(trajectory[0].T_world_body, 1e-12));
  }
  for (const double t : {10.2, 10.2 + 5e-7}) {
    const StatusOr<SE3> pose = InterpolatePose(trajectory, t);
    EXO_ASSERT_OK(pose) << t;
    EXPECT_TRUE(pose->IsApprox(trajectory[1].T_world_body, 1e-12));
  }
}

TEST(TrajectoryTest, InterpolatePoseOutOfRangeRejected) {
  const Trajectory trajectory = TwoPoseTrajectory();
  for (const double t : {9.99, 10.2 + 1e-5, 1e9}) {
    const StatusOr<SE3> pose = InterpolatePose(trajectory, t);
    ASSERT_FALSE(pose.ok()) << t;
    EXPECT_EQ(pose.status().code(), StatusCode::kOutOfRange);
  }
  EXPECT_EQ(InterpolatePose(Trajectory{}, 1.0).status().code(), StatusCode::kOutOfRange);
  EXPECT_FALSE(InterpolatePose(trajectory, std::nan("")).ok());
  // A wider tolerance admits the same time.
  EXO_EXPECT_OK(InterpolatePose(trajectory, 9.99, 0.5, 0.02));
}

TEST(TrajectoryTest, InterpolatePoseGapRejected) {
  Trajectory trajectory = TwoPoseTrajectory();
  StampedPose late;
  late.timestamp_s = 12.0;  // 1.8 s after the previous sample.
  trajectory.push_back(late);
  const StatusOr<SE3> in_gap = InterpolatePose(trajectory, 11.0);
  ASSERT_FALSE(in_gap.ok());
  EXPECT_EQ(in_gap.status().code(), StatusCode::kOutOfRange);
  EXPECT_THAT(in_gap.status().message(), HasSubstr("gap"));
  // The samples on either side of the gap are still exact.
  EXO_EXPECT_OK(InterpolatePose(trajectory, 12.0));
  EXO_EXPECT_OK(InterpolatePose(trajectory, 10.2));
  EXO_EXPECT_OK(InterpolatePose(trajectory, 10.2 + 1e-7));
  // A larger max gap allows interpolating across it.
  EXO_EXPECT_OK(InterpolatePose(trajectory, 11.0, 2.0));
  // And the first interval (0.2 s) interpolates as before.
  EXO_EXPECT_OK(InterpolatePose(trajectory, 10.1));
}

}  // namespace
}  // namespace exo::core
