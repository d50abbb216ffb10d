// The whole odometry (decoding, feature tracking, estimator) on a simulated walk whose images,
// depth or IMU are damaged on purpose: a black, covered or featureless frame, missing depth and an
// IMU gap must never fail the run nor corrupt the estimate; the state is flagged as degraded while
// it lasts and recovers. The estimator alone is tested in window_estimator_test.cc.
#include "pipeline/odometry/odometry.h"

#include <unistd.h>

#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/status_testing.h"
#include "eval/ate.h"
#include "sim/sequence_writer.h"

namespace exo::pipeline {
namespace {

namespace fs = std::filesystem;

// Front stereo pair, one RGB-D camera and the IMU of the default rig: every kind of input, at a
// third of the full rig's cost.
const std::vector<std::string> kCameras = {"cam0", "cam1", "rgbd_d435i"};

class OdometryTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() /
                        ("exo_odometry_test_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    sim::SimOptions options;
    options.scene = "flat-small";
    options.duration_s = 4.0;
    options.point_cloud = false;
    options.out_dir = (*dir_ / "seq").string();
    EXO_ASSERT_OK(sim::SimulateSequence(options));
    fs::create_directories(*dir_ / "damaged");
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }

  static Sequence Open() {
    auto sequence = OpenSequence((*dir_ / "seq").string());
    EXO_EXPECT_OK(sequence);
    return *std::move(sequence);
  }

  static OdometryResult Run(const Sequence& sequence) {
    OdometryOptions options;
    options.cameras = kCameras;
    auto result = RunOdometry(sequence, options);
    EXO_EXPECT_OK(result);
    return *std::move(result);
  }

  static double Ate(const Sequence& sequence, const OdometryResult& result) {
    auto ate = eval::ComputeAte(sequence.groundtruth, result.trajectory);
    EXO_EXPECT_OK(ate);
    return ate.ok() ? ate->rmse_m : 1e9;
  }

  // Replaces the frames of `stream` in [from_s, to_s] by `image` (written once as `name`).
  static void Replace(Sequence* sequence, const std::string& stream, double from_s, double to_s,
                      const cv::Mat& image, const std::string& name, bool depth = false) {
    const std::string path = (*dir_ / "damaged" / name).string();
    ASSERT_TRUE(cv::imwrite(path, image));
    for (SensorStream& s : sequence->streams) {
      if (s.sensor.name != stream) continue;
      for (FrameRecord& f : s.frames) {
        if (f.timestamp_s < from_s || f.timestamp_s > to_s) continue;
        (depth ? f.depth_path : f.image_path) = path;
      }
    }
  }

  // An image of `stream`'s size, every pixel `value`.
  static cv::Mat Uniform(const Sequence& sequence, const std::string& stream, int type,
                         double value) {
    const SensorStream* s = sequence.Find(stream);
    EXPECT_NE(s, nullptr);
    return cv::Mat(s->sensor.intrinsics.height, s->sensor.intrinsics.width, type,
                   cv::Scalar::all(value));
  }

  // The states at frame times in [from_s, to_s].
  static std::vector<const EstimatorState*> StatesIn(const OdometryResult& result, double from_s,
                                                     double to_s) {
    std::vector<const EstimatorState*> out;
    for (const EstimatorState& s : result.states) {
      if (s.timestamp_s >= from_s && s.timestamp_s <= to_s) out.push_back(&s);
    }
    return out;
  }

  static fs::path* dir_;
};

fs::path* OdometryTest::dir_ = nullptr;

// The live loop tracks an RGB-D frame attached to the next trigger while it waits for that
// trigger (PretrackImage); the estimate must not depend on when it was tracked.
TEST_F(OdometryTest, AnImageTrackedAheadOfItsFrameSetGivesTheSameTrajectory) {
  const Sequence sequence = Open();
  OdometryOptions options;
  options.cameras = kCameras;
  auto in_set = RunOdometry(sequence, options);
  options.track_attached_ahead = true;
  auto ahead = RunOdometry(sequence, options);
  ASSERT_TRUE(in_set.ok() && ahead.ok());
  ASSERT_EQ(in_set->trajectory.size(), ahead->trajectory.size());
  // RGB-D frames at 15 Hz between 20 Hz triggers: attached to a later state.
  EXPECT_GT(in_set->trajectory.size(), in_set->states.size() + 20);
  for (size_t i = 0; i < in_set->trajectory.size(); ++i) {
    ASSERT_EQ(in_set->trajectory[i].timestamp_s, ahead->trajectory[i].timestamp_s);
    ASSERT_EQ((in_set->trajectory[i].T_world_body.translation() -
               ahead->trajectory[i].T_world_body.translation())
                  .norm(),
              0.0)
        << "pose " << i;
  }
}

TEST_F(OdometryTest, BlackAndFeaturelessFramesAreCarriedByTheImuAndRecover) {
  Sequence sequence = Open();
  const OdometryResult clean = Run(sequence);
  const double clean_ate = Ate(sequence, clean);
  // Measured 2-4 mm on this walk (BENCHMARKS.md "Odometry"); 2 cm bounds a run that works.
  EXPECT_LT(clean_ate, 0.02);
  for (const EstimatorState& s : clean.states) EXPECT_FALSE(s.degraded) << s.degraded_reason;

  // Every camera black for 0.25 s, then uniform grey (no corners) for 0.25 s, mid-walk.
  for (const std::string cam : {"cam0", "cam1"}) {
    Replace(&sequence, cam, 2.0, 2.25, Uniform(sequence, cam, CV_8UC1, 0), cam + "_black.png");
    Replace(&sequence, cam, 2.3, 2.55, Uniform(sequence, cam, CV_8UC1, 128), cam + "_flat.png");
  }
  Replace(&sequence, "rgbd_d435i", 2.0, 2.25, Uniform(sequence, "rgbd_d435i", CV_8UC3, 0),
          "rgbd_black.jpg");
  Replace(&sequence, "rgbd_d435i", 2.3, 2.55, Uniform(sequence, "rgbd_d435i", CV_8UC3, 128),
          "rgbd_flat.jpg");
  const OdometryResult damaged = Run(sequence);
  ASSERT_EQ(damaged.trajectory.size(), clean.trajectory.size());
  const auto blind = StatesIn(damaged, 2.0, 2.55);
  ASSERT_FALSE(blind.empty());
  for (const EstimatorState* s : blind) {
    EXPECT_TRUE(s->degraded) << s->timestamp_s;
    EXPECT_NE(s->degraded_reason.find("few features"), std::string::npos) << s->degraded_reason;
  }
  // Recovered: the last second is tracked normally again.
  for (const EstimatorState* s : StatesIn(damaged, 3.0, 4.0)) {
    EXPECT_FALSE(s->degraded) << s->timestamp_s << ": " << s->degraded_reason;
  }
  // 0.55 s on the IMU alone costs some drift, not the estimate.
  EXPECT_LT(Ate(sequence, damaged), clean_ate + 0.03);
}

TEST_F(OdometryTest, ACoveredCameraLeavesTheOthersToCarryOn) {
  Sequence sequence = Open();
  // The left camera of the stereo pair covered for a whole second: the right camera, matched
  // against the left's features otherwise, is tracked on its own meanwhile.
  Replace(&sequence, "cam0", 1.5, 2.5, Uniform(sequence, "cam0", CV_8UC1, 5), "covered.png");
  const OdometryResult result = Run(sequence);
  const auto covered = StatesIn(result, 1.5, 2.5);
  ASSERT_GE(covered.size(), 20u);  // One state per trigger (cam0, still delivering) over 1 s.
  // The right camera's first two frames alone detect its features, then triangulate them (the
  // pair's frame sets at 1.5 and 1.55 s are carried by the IMU); after that it carries.
  for (const EstimatorState* s : covered) {
    if (s->timestamp_s < 1.6) continue;
    EXPECT_FALSE(s->degraded) << s->timestamp_s << ": " << s->degraded_reason;
  }
  for (const EstimatorState* s : StatesIn(result, 3.0, 4.0)) {
    EXPECT_FALSE(s->degraded) << s->timestamp_s << ": " << s->degraded_reason;
  }
  EXPECT_LT(Ate(sequence, result), 0.03);
}

TEST_F(OdometryTest, MissingDepthIsNotAnError) {
  Sequence sequence = Open();
  // No valid depth pixel for a second (a sensor that lost its projector, or a window).
  Replace(&sequence, "rgbd_d435i", 1.5, 2.5, Uniform(sequence, "rgbd_d435i", CV_16UC1, 0),
          "no_depth.png", /*depth=*/true);
  const OdometryResult result = Run(sequence);
  EXPECT_EQ(result.stats.degraded_frames, 0u);
  EXPECT_LT(Ate(sequence, result), 0.03);
}

TEST_F(OdometryTest, ImuGapIsFlaggedAndVisionCarriesOn) {
  Sequence sequence = Open();
  for (SensorStream& s : sequence.streams) {
    if (s.sensor.kind != SensorKind::kImu) continue;
    std::erase_if(
        s.imu, [](const core::ImuSample& m) { return m.timestamp_s > 2.0 && m.timestamp_s < 2.3; });
  }
  const OdometryResult result = Run(sequence);
  bool flagged = false;
  for (const EstimatorState* s : StatesIn(result, 2.0, 2.4)) {
    if (s->degraded_reason.find("IMU") != std::string::npos) flagged = true;
  }
  EXPECT_TRUE(flagged);
  for (const EstimatorState* s : StatesIn(result, 3.0, 4.0)) {
    EXPECT_FALSE(s->degraded) << s->timestamp_s << ": " << s->degraded_reason;
  }
  EXPECT_LT(Ate(sequence, result), 0.03);
}

TEST_F(OdometryTest, AnUnreadableFrameIsAnErrorNamingTheFile) {
  Sequence sequence = Open();
  const std::string path = (*dir_ / "damaged" / "garbage.png").string();
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::fputs("not a png", f);
    std::fclose(f);
  }
  for (SensorStream& s : sequence.streams) {
    if (s.sensor.name == "cam1") s.frames[10].image_path = path;
  }
  auto result = RunOdometry(sequence, {.cameras = kCameras});
  ASSERT_FALSE(result.ok());
  EXPECT_NE(result.status().message().find("garbage.png"), std::string::npos)
      << result.status().message();
}

}  // namespace
}  // namespace exo::pipeline
