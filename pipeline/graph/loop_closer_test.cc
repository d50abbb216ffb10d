// The mapper's loop closer on real Kinect images (7-Scenes RedKitchen): a revisit whose odometry
// drifted a few centimetres becomes two confirmed loops that pull the pose back, and a place that
// looks exactly like an earlier one while the odometry puts it metres away (aliasing) is dropped
// by the drift gate, leaving the odometry untouched.
#include "pipeline/graph/loop_closer.h"

#include <filesystem>
#include <memory>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "core/camera_model.h"
#include "core/status_testing.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/place/features.h"
#include "pipeline/place/vocabulary.h"

namespace exo::pipeline::graph {
namespace {

namespace fs = std::filesystem;

const std::string kKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";

class LoopCloserTest : public ::testing::Test {
 protected:
  struct Frame {
    core::SE3 T_world_body;
    std::vector<place::Feature> features;
    std::vector<uint32_t> words;
  };

  static void SetUpTestSuite() {
    if (!fs::exists(kKitchen)) return;
    SequenceOptions so;
    so.tum_depth_scale_m = 1e-3;
    so.tum_intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 525, 525, 320, 240);
    StatusOr<Sequence> sequence = OpenSequence(kKitchen, so);
    EXO_ASSERT_OK(sequence);
    StatusOr<place::Vocabulary> v = place::Vocabulary::Load(place::DefaultVocabularyPath());
    EXO_ASSERT_OK(v);
    vocabulary_ = new std::shared_ptr<const place::Vocabulary>(
        std::make_shared<const place::Vocabulary>(std::move(*v)));
    const SensorStream* stream = sequence->FindFirst(SensorKind::kRgbd);
    ASSERT_NE(stream, nullptr);
    T_body_camera_ = new core::SE3(stream->sensor.T_body_sensor);
    intrinsics_ = new core::CameraIntrinsics(stream->sensor.intrinsics);
    StatusOr<std::unique_ptr<core::CameraModel>> camera = core::CreateCameraModel(*intrinsics_);
    EXO_ASSERT_OK(camera);
    // Twelve keyframes 30 frames (1 s) apart along the recorded walk.
    frames_ = new std::vector<Frame>();
    for (size_t i = 0; i < 12; ++i) {
      StatusOr<core::RgbdFrame> f = LoadRgbdFrame(*stream, 30 * i);
      EXO_ASSERT_OK(f);
      StatusOr<core::SE3> pose = core::InterpolatePose(sequence->groundtruth, f->timestamp_s);
      EXO_ASSERT_OK(pose);
      StatusOr<std::vector<place::Feature>> features =
          place::ExtractFeatures(f->color, f->depth, f->depth_scale_m, **camera, {});
      EXO_ASSERT_OK(features);
      std::vector<uint32_t> words = place::QuantiseFeatures(**vocabulary_, *features);
      frames_->push_back({*pose, std::move(*features), std::move(words)});
    }
  }
  static void TearDownTestSuite() {
    delete vocabulary_;
    delete frames_;
    delete T_body_camera_;
    delete intrinsics_;
  }
  void SetUp() override {
    if (!fs::exists(kKitchen)) GTEST_SKIP() << "shared data missing: " << kKitchen;
  }

  // The twelve keyframes at their true poses, then the images of keyframes 0 and 1 again at
  // their true poses moved by `offset` (the odometry's error on the way back).
  static StatusOr<LoopClosureResult> Run(const Eigen::Vector3d& offset) {
    LoopCloser closer(*vocabulary_, {});
    int32_t seq = 0;
    const auto add = [&](const Frame& f, const core::SE3& T_world_body) {
      return closer.AddKeyframe({1, seq++}, T_world_body, *T_body_camera_, *intrinsics_, f.features,
                                f.words);
    };
    for (const Frame& f : *frames_) EXO_RETURN_IF_ERROR(add(f, f.T_world_body));
    for (size_t i = 0; i < 2; ++i) {
      const Frame& f = (*frames_)[i];
      EXO_RETURN_IF_ERROR(
          add(f, core::SE3(f.T_world_body.rotation(), f.T_world_body.translation() + offset)));
    }
    return closer.Optimise();
  }

  static std::shared_ptr<const place::Vocabulary>* vocabulary_;
  static std::vector<Frame>* frames_;
  static core::SE3* T_body_camera_;
  static core::CameraIntrinsics* intrinsics_;
};

std::shared_ptr<const place::Vocabulary>* LoopCloserTest::vocabulary_ = nullptr;
std::vector<LoopCloserTest::Frame>* LoopCloserTest::frames_ = nullptr;
core::SE3* LoopCloserTest::T_body_camera_ = nullptr;
core::CameraIntrinsics* LoopCloserTest::intrinsics_ = nullptr;

TEST_F(LoopCloserTest, DriftedRevisitIsClosedAndPulledBack) {
  const Eigen::Vector3d drift(0.04, -0.03, 0.0);  // 5 cm: within the drift gate's 0.1 m floor.
  StatusOr<LoopClosureResult> result = Run(drift);
  EXO_ASSERT_OK(result);
  EXPECT_EQ(result->loop_candidates, 2u);
  EXPECT_EQ(result->loops_accepted, 2u);
  EXPECT_EQ(result->loops_inconsistent, 0u);
  EXPECT_EQ(result->loops_unconfirmed, 0u);
  ASSERT_EQ(result->poses.size(), 14u);
  for (size_t k = 12; k < 14; ++k) {
    const Eigen::Vector3d truth = (*frames_)[k - 12].T_world_body.translation();
    // The same image as keyframe k - 12: the fix is that keyframe's pose, and the loop edge
    // (2 cm floor) outweighs the loose odometry edges (5 mm + 3%/m over ~2.5 m).
    EXPECT_LT((result->poses[k].T_world_body.translation() - truth).norm(), 0.015) << k;
  }
}

TEST_F(LoopCloserTest, AliasedPlaceMetresAwayIsDroppedAndTheOdometryKept) {
  const Eigen::Vector3d offset(3.0, 0.0, 0.0);  // The odometry is sure the walker is 3 m away.
  StatusOr<LoopClosureResult> result = Run(offset);
  EXO_ASSERT_OK(result);
  EXPECT_EQ(result->loops_inconsistent, 2u);  // Both verified by PnP, both dropped.
  EXPECT_EQ(result->loop_candidates, 0u);
  EXPECT_EQ(result->loops_accepted, 0u);
  ASSERT_EQ(result->poses.size(), 14u);
  for (size_t k = 12; k < 14; ++k) {
    const Eigen::Vector3d odometry = (*frames_)[k - 12].T_world_body.translation() + offset;
    EXPECT_LT((result->poses[k].T_world_body.translation() - odometry).norm(), 1e-6) << k;
  }
}

}  // namespace
}  // namespace exo::pipeline::graph
