// The offline mapper against the real SQLite store, with a fault-injecting sink in between (a seam,
// as LevelDB's fault-injection Env): a failure mid-session leaves no version behind.
#include "pipeline/offline_mapper.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "storage/map_store.h"

namespace exo {
namespace {

namespace fs = std::filesystem;

const std::string kRedKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";

// Forwards to a real sink; AppendChunk fails from its `fail_at`-th call (1-based) on.
class FailingSink : public core::MapSink {
 public:
  FailingSink(core::MapSink* target, int fail_at) : target_(target), fail_at_(fail_at) {}
  StatusOr<int64_t> BeginSession(const std::string& map, const core::SessionInfo& info) override {
    return target_->BeginSession(map, info);
  }
  Status AppendChunk(int64_t session, const core::SessionChunk& chunk) override {
    if (++calls_ >= fail_at_) return UnavailableError("injected write failure");
    return target_->AppendChunk(session, chunk);
  }
  StatusOr<int64_t> CommitSession(int64_t session, const core::VersionRequest& r) override {
    return target_->CommitSession(session, r);
  }
  Status AbortSession(int64_t session) override {
    ++aborts;
    return target_->AbortSession(session);
  }
  int aborts = 0;

 private:
  core::MapSink* target_;
  int fail_at_;
  int calls_ = 0;
};

class OfflineMapperTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kRedKitchen)) GTEST_SKIP() << "shared data missing: " << kRedKitchen;
    dir_ = fs::temp_directory_path() / ("exo_mapper_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto store = storage::OpenSqliteMapStore((dir_ / "map.db").string());
    EXO_ASSERT_OK(store);
    store_ = std::move(store).value();
    pipeline::SequenceOptions options;
    options.tum_depth_scale_m = 1e-3;
    auto sequence = pipeline::OpenSequence(kRedKitchen, options);
    EXO_ASSERT_OK(sequence);
    sequence_ = std::move(sequence).value();
  }
  void TearDown() override {
    store_.reset();
    if (!dir_.empty()) fs::remove_all(dir_);
  }

  fs::path dir_;
  std::unique_ptr<storage::MapStore> store_;
  pipeline::Sequence sequence_;
};

TEST_F(OfflineMapperTest, WriteFailureMidSessionAbortsAndWritesNoVersion) {
  FailingSink sink(store_.get(), /*fail_at=*/2);
  pipeline::OfflineMapperOptions options;
  options.keyframes_per_chunk = 4;
  auto result = pipeline::MapSequence(sequence_, "home", options, &sink);
  ASSERT_FALSE(result.ok());
  EXPECT_NE(result.status().message().find("injected"), std::string::npos);
  EXPECT_EQ(sink.aborts, 1);
  auto map = store_->FindMap("home");
  EXO_ASSERT_OK(map);
  EXPECT_EQ(map->version_count, 0);
  EXPECT_EQ(map->session_count, 0);  // Counts committed sessions only.
}

TEST_F(OfflineMapperTest, KeyframeSpacingFollowsOptions) {
  pipeline::OfflineMapperOptions coarse;
  coarse.keyframes.min_distance_m = 1.0;
  coarse.keyframes.min_angle_rad = M_PI;  // Distance only.
  auto few = pipeline::MapSequence(sequence_, "coarse", coarse, store_.get());
  EXO_ASSERT_OK(few);
  pipeline::OfflineMapperOptions fine;
  auto many = pipeline::MapSequence(sequence_, "fine", fine, store_.get());
  EXO_ASSERT_OK(many);
  // 7.4 m of path: at 1 m spacing at most 8 keyframes; 0.3 m / 15 degrees gives several times more.
  EXPECT_LE(few->keyframe_frames.size(), 8u);
  EXPECT_GE(few->keyframe_frames.size(), 3u);
  EXPECT_GT(many->keyframe_frames.size(), 2 * few->keyframe_frames.size());
  // Stored poses are the groundtruth interpolated at the keyframes' times.
  auto keyframes = store_->ListKeyframes(store_->FindMap("coarse")->id, std::nullopt);
  EXO_ASSERT_OK(keyframes);
  ASSERT_EQ(keyframes->size(), few->keyframe_frames.size());
  for (size_t k = 0; k < keyframes->size(); ++k) {
    const auto& frame = sequence_.streams[0].frames[few->keyframe_frames[k]];
    auto expected = core::InterpolatePose(sequence_.groundtruth, frame.timestamp_s);
    EXO_ASSERT_OK(expected);
    EXPECT_TRUE((*keyframes)[k].T_world_body.IsApprox(*expected, 1e-9)) << k;
    EXPECT_DOUBLE_EQ((*keyframes)[k].timestamp_s, frame.timestamp_s);
  }
}

// An external trajectory (as OpenVINS writes) replaces the groundtruth: the stored poses are it,
// interpolated to the frames, and the session records where they came from.
TEST_F(OfflineMapperTest, ExternalTrajectoryReplacesTheGroundtruth) {
  pipeline::OfflineMapperOptions options;
  const core::SE3 offset(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ())),
                         Eigen::Vector3d(1.0, -2.0, 0.5));
  for (const core::StampedPose& p : sequence_.groundtruth) {
    options.poses.push_back({p.timestamp_s, offset * p.T_world_body});
  }
  options.pose_source = "external:openvins.txt";
  auto result = pipeline::MapSequence(sequence_, "external", options, store_.get());
  EXO_ASSERT_OK(result);
  const int64_t map_id = store_->FindMap("external")->id;
  auto keyframes = store_->ListKeyframes(map_id, std::nullopt);
  EXO_ASSERT_OK(keyframes);
  ASSERT_FALSE(keyframes->empty());
  for (const auto& k : *keyframes) {
    auto truth = core::InterpolatePose(sequence_.groundtruth, k.timestamp_s);
    EXO_ASSERT_OK(truth);
    EXPECT_TRUE(k.T_world_body.IsApprox(offset * *truth, 1e-6));
  }
  EXPECT_EQ(store_->ListSessions(map_id)->front().info.pose_source, "external:openvins.txt");
}

TEST_F(OfflineMapperTest, DatasetWithoutPosesIsRefusedBeforeWriting) {
  sequence_.groundtruth.clear();
  auto result = pipeline::MapSequence(sequence_, "home", {}, store_.get());
  EXPECT_EQ(result.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(result.status().message().find("groundtruth"), std::string::npos);
  EXPECT_EQ(store_->FindMap("home").status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace exo
