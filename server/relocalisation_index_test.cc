// Relocalisation against a map stored by the mapper (real SQLite file, 7-Scenes RedKitchen, real
// Kinect images): fixes where the map was recorded, "not localised" with a reason elsewhere, and
// the same answers after the store is closed and reopened.
#include "server/relocalisation_index.h"
#include "core/status_testing.h"
#include "server/relocaliser_cache.h"

#include <filesystem>
#include <memory>

#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "pipeline/dataset/sequence.h"
#include "pipeline/offline_mapper.h"
#include "pipeline/place/vocabulary.h"
#include "storage/map_store.h"

namespace exo::server {
namespace {

namespace fs = std::filesystem;
using pipeline::place::RelocalisationQuery;
using pipeline::place::RelocalisationResult;

const std::string kKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";

double AngleDeg(const Eigen::Quaterniond& q) { return core::RotationAngle(q) * 180.0 / M_PI; }

class RelocalisationIndexTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("exo_reloc_" + std::to_string(getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_);
    pipeline::SequenceOptions so;
    so.tum_depth_scale_m = 1e-3;
    // The folder's camera-intrinsics.txt holds the depth camera's 585 px; the colour camera's
    // focal length is nearer 525 px (with 585, fixes of frames 922-945 are 3-4.5 degrees off,
    // with 525 all within 2; BENCHMARKS.md "Relocalisation").
    so.tum_intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 525, 525, 320, 240);
    StatusOr<pipeline::Sequence> sequence = pipeline::OpenSequence(kKitchen, so);
    EXO_ASSERT_OK(sequence);
    sequence_ = new pipeline::Sequence(std::move(*sequence));
    StatusOr<pipeline::place::Vocabulary> v =
        pipeline::place::Vocabulary::Load(pipeline::place::DefaultVocabularyPath());
    EXO_ASSERT_OK(v);
    vocabulary_ = new std::shared_ptr<const pipeline::place::Vocabulary>(
        std::make_shared<const pipeline::place::Vocabulary>(std::move(*v)));

    StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(DbPath());
    EXO_ASSERT_OK(store);
    pipeline::OfflineMapperOptions options;
    options.vocabulary = *vocabulary_;
    options.terrain = false;
    options.end_frame = 701;  // The map: frames 0-700.
    StatusOr<pipeline::OfflineMapResult> mapped =
        pipeline::MapSequence(*sequence_, "kitchen", options, store->get());
    EXO_ASSERT_OK(mapped);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete sequence_;
    delete vocabulary_;
  }
  static std::string DbPath() { return (*dir_ / "map.db").string(); }

  static std::unique_ptr<pipeline::place::Relocaliser> Load(storage::MapStore* store,
                                                            RelocalisationIndexStats* stats) {
    StatusOr<storage::MapSummary> map = store->FindMap("kitchen");
    EXO_EXPECT_OK(map);
    if (!map.ok()) return nullptr;
    StatusOr<std::unique_ptr<pipeline::place::Relocaliser>> r =
        LoadRelocaliser(store, map->id, std::nullopt, *vocabulary_, {}, stats);
    EXO_EXPECT_OK(r);
    return r.ok() ? std::move(*r) : nullptr;
  }

  static RelocalisationResult Query(const pipeline::place::Relocaliser& r, size_t frame_index,
                                    bool black = false) {
    const pipeline::SensorStream& stream = sequence_->streams.front();
    StatusOr<core::RgbdFrame> frame = pipeline::LoadRgbdFrame(stream, frame_index);
    EXO_EXPECT_OK(frame);
    if (black) frame->color.setTo(cv::Scalar::all(0));
    RelocalisationQuery query;
    query.color = &frame->color;
    query.depth = &frame->depth;
    query.depth_scale_m = frame->depth_scale_m;
    query.intrinsics = frame->intrinsics;
    StatusOr<RelocalisationResult> result = r.Localise(query);
    EXO_EXPECT_OK(result);
    return result.ok() ? *result : RelocalisationResult{};
  }

  static core::SE3 GroundTruth(size_t frame_index) {
    const double t = sequence_->streams.front().frames[frame_index].timestamp_s;
    StatusOr<core::SE3> gt = core::InterpolatePose(sequence_->groundtruth, t);
    EXO_EXPECT_OK(gt);
    return gt.ok() ? *gt : core::SE3();
  }

  static fs::path* dir_;
  static pipeline::Sequence* sequence_;
  static std::shared_ptr<const pipeline::place::Vocabulary>* vocabulary_;
};

fs::path* RelocalisationIndexTest::dir_ = nullptr;
pipeline::Sequence* RelocalisationIndexTest::sequence_ = nullptr;
std::shared_ptr<const pipeline::place::Vocabulary>* RelocalisationIndexTest::vocabulary_ = nullptr;

TEST_F(RelocalisationIndexTest, RevisitedPlaceIsLocalisedNearGroundTruth) {
  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(DbPath());
  EXO_ASSERT_OK(store);
  RelocalisationIndexStats stats;
  std::unique_ptr<pipeline::place::Relocaliser> r = Load(store->get(), &stats);
  ASSERT_TRUE(r);
  EXPECT_EQ(stats.indexed, stats.keyframes);  // Every keyframe was stored with features.
  EXPECT_GT(stats.indexed, 10u);
  EXPECT_EQ(stats.requantised, 0u);  // Words stored with the same vocabulary are used as they are.
  // Frames 922-966 revisit the place of frames 220-260 (data/README.md).
  for (size_t frame : {930u, 950u, 960u}) {
    const RelocalisationResult result = Query(*r, frame);
    ASSERT_TRUE(result.localised) << frame << ": " << result.reason;
    const core::SE3 d = GroundTruth(frame).Inverse() * result.T_world_camera;
    // Issue 7's 7-Scenes target: within 5 cm and 3 degrees (measured: all of frames 922-966
    // within 4.1 cm and 1.9 degrees, BENCHMARKS.md "Relocalisation").
    EXPECT_LT(d.translation().norm(), 0.05) << frame;
    EXPECT_LT(AngleDeg(d.rotation()), 3.0) << frame;
    EXPECT_GE(result.inliers, 30);
    EXPECT_TRUE(result.covariance.allFinite());
    EXPECT_GT(result.covariance.diagonal().minCoeff(), 0.0);
  }
}

TEST_F(RelocalisationIndexTest, UnmappedPlaceAndBlackFrameAreNotLocalised) {
  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(DbPath());
  EXO_ASSERT_OK(store);
  std::unique_ptr<pipeline::place::Relocaliser> r = Load(store->get(), nullptr);
  ASSERT_TRUE(r);
  // Frames 760-880 see a part of the kitchen the first 700 frames never did: candidates exist
  // (the bag of words always finds something) but geometry must reject them.
  for (size_t frame : {760u, 800u, 840u, 880u}) {
    const RelocalisationResult result = Query(*r, frame);
    EXPECT_FALSE(result.localised) << frame;
    EXPECT_FALSE(result.reason.empty());
  }
  const RelocalisationResult black = Query(*r, 950, /*black=*/true);
  EXPECT_FALSE(black.localised);
  EXPECT_NE(black.reason.find("too few features"), std::string::npos) << black.reason;
}

TEST_F(RelocalisationIndexTest, ReopenedStoreGivesIdenticalResults) {
  std::vector<RelocalisationResult> first;
  {
    StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(DbPath());
    EXO_ASSERT_OK(store);
    std::unique_ptr<pipeline::place::Relocaliser> r = Load(store->get(), nullptr);
    ASSERT_TRUE(r);
    for (size_t frame : {700u, 800u, 940u}) first.push_back(Query(*r, frame));
  }
  storage::SqliteMapStoreOptions read_only;
  read_only.read_only = true;
  StatusOr<std::unique_ptr<storage::MapStore>> store =
      storage::OpenSqliteMapStore(DbPath(), read_only);
  EXO_ASSERT_OK(store);
  std::unique_ptr<pipeline::place::Relocaliser> r = Load(store->get(), nullptr);
  ASSERT_TRUE(r);
  size_t i = 0;
  for (size_t frame : {700u, 800u, 940u}) {
    const RelocalisationResult again = Query(*r, frame);
    EXPECT_EQ(again.localised, first[i].localised) << frame;
    EXPECT_EQ(again.reason, first[i].reason) << frame;
    EXPECT_EQ(again.inliers, first[i].inliers) << frame;
    EXPECT_EQ(again.keyframe, first[i].keyframe) << frame;
    EXPECT_TRUE(again.T_world_camera.IsApprox(first[i].T_world_camera, 1e-12)) << frame;
    ++i;
  }
  EXPECT_TRUE(first[0].localised);  // Frame 700 is in the map.
  EXPECT_FALSE(first[1].localised);
}

TEST_F(RelocalisationIndexTest, BadQueriesAreErrorsNotCrashes) {
  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(DbPath());
  EXO_ASSERT_OK(store);
  std::unique_ptr<pipeline::place::Relocaliser> r = Load(store->get(), nullptr);
  ASSERT_TRUE(r);
  RelocalisationQuery query;
  EXPECT_EQ(r->Localise(query).status().code(), StatusCode::kInvalidArgument);  // No image.
  const cv::Mat small(10, 10, CV_8UC3, cv::Scalar::all(0));
  query.color = &small;
  query.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 585, 585, 320, 240);
  EXPECT_EQ(r->Localise(query).status().code(), StatusCode::kInvalidArgument);  // Wrong size.
  const cv::Mat image(480, 640, CV_8UC3, cv::Scalar::all(0));
  query.color = &image;
  query.prior_T_world_camera =
      core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(std::nan(""), 0, 0));
  EXPECT_EQ(r->Localise(query).status().code(), StatusCode::kInvalidArgument);  // NaN prior.
}

}  // namespace
}  // namespace exo::server

namespace exo::server {
namespace {

// The warm indexes of the relocalisation service: loaded once, shared, evicted by budget, and a
// new latest version never stalls queries for the map's latest version.
TEST_F(RelocalisationIndexTest, CacheKeepsIndexesWarmAndServesTheOldVersionWhileANewOneLoads) {
  // A copy of the mapped store, so that the new version does not disturb the other tests.
  const std::string copy = (*dir_ / "cache.db").string();
  {
    StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(DbPath());
    EXO_ASSERT_OK(store);
    EXO_ASSERT_OK((*store)->Backup(copy));
  }
  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(copy);
  EXO_ASSERT_OK(store);
  const int64_t map_id = (*store)->FindMap("kitchen")->id;
  const int64_t first = (*store)->GetVersion(map_id, std::nullopt)->id;

  RelocaliserCache cache(store->get(), {});
  StatusOr<std::shared_ptr<const RelocalisationIndex>> a = cache.Get(map_id, std::nullopt);
  EXO_ASSERT_OK(a);
  StatusOr<std::shared_ptr<const RelocalisationIndex>> b = cache.Get(map_id, first);
  EXO_ASSERT_OK(b);
  EXPECT_EQ(a->get(), b->get());  // One load, shared.
  EXPECT_EQ(cache.stats().loads, 1);
  EXPECT_EQ(cache.stats().hits, 1);
  EXPECT_EQ((*a)->version_id, first);
  EXPECT_EQ((*a)->keyframe_ids.size(), (*a)->relocaliser->size());

  // A session with one keyframe, merged (its pose as it is): a new served version.
  StatusOr<int64_t> session = (*store)->BeginSession("kitchen", {});
  core::KeyframeData kf;
  kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 525, 525, 320, 240);
  kf.color = {"jpeg", "bytes", 640, 480};
  EXO_ASSERT_OK((*store)->AppendChunk(*session, {.chunk_id = "c", .keyframes = {kf}}));
  StatusOr<int64_t> pending = (*store)->CommitSession(*session, {});
  EXO_ASSERT_OK(pending);
  storage::VersionWrite merge;
  merge.parent_ids = {first, *pending};
  const StatusOr<std::vector<storage::KeyframeRecord>> keyframes_of =
      (*store)->ListKeyframes(map_id, *pending);
  EXO_ASSERT_OK(keyframes_of);
  for (const storage::KeyframeRecord& k : *keyframes_of) {
    merge.content.poses.push_back({{k.session_id, k.seq}, k.T_world_body});
  }
  StatusOr<int64_t> second = (*store)->WriteVersion(map_id, merge);
  EXO_ASSERT_OK(second);
  // "Latest" is answered at once from the loaded version while the new one loads.
  StatusOr<std::shared_ptr<const RelocalisationIndex>> stale = cache.Get(map_id, std::nullopt);
  EXO_ASSERT_OK(stale);
  EXPECT_EQ((*stale)->version_id, first);
  EXPECT_EQ(cache.stats().stale, 1);
  // Naming the new version waits for it.
  StatusOr<std::shared_ptr<const RelocalisationIndex>> fresh = cache.Get(map_id, *second);
  EXO_ASSERT_OK(fresh);
  EXPECT_EQ((*fresh)->version_id, *second);
  EXPECT_EQ(cache.Get(map_id, std::nullopt).value()->version_id, *second);
  EXPECT_EQ(cache.stats().loads, 2);

  // A budget of one version's keyframes keeps only the most recently used one.
  RelocaliserCache small(store->get(), {.max_keyframes = (*a)->relocaliser->size()});
  EXO_ASSERT_OK(small.Get(map_id, first));
  EXO_ASSERT_OK(small.Get(map_id, *second));
  EXPECT_EQ(small.stats().evictions, 1);
  EXPECT_EQ(small.stats().cached_versions, 1u);
  // Unknown maps and versions are NotFound.
  EXPECT_EQ(cache.Get(999, std::nullopt).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(cache.Get(map_id, 999).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace exo::server
