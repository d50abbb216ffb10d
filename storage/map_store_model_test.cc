// The map store's data model through the MapStore interface: every payload round-trips, chunks
// are idempotent, versions are validated as a whole, jobs and the audit log, and the operations
// (gc, backup, stats, check). Runs against the SQLite file store and the in-memory store.
#include <sqlite3.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "storage/internal/writer_lock.h"
#include "storage/map_store.h"

namespace exo::storage {
namespace {

namespace fs = std::filesystem;

core::SE3 Pose(double x, double y, double yaw = 0.0) {
  return core::SE3(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())),
                   Eigen::Vector3d(x, y, 0.0));
}

core::KeyframeData Keyframe(int seq, double x, const std::string& tag = "") {
  core::KeyframeData kf;
  kf.seq = seq;
  kf.timestamp_s = 10.0 + seq;
  kf.T_world_body = Pose(x, 0.0);
  kf.T_body_camera = Pose(0.1, 0.0, 0.2);
  kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 585, 585, 320, 240);
  kf.color = {"jpeg", "jpeg" + tag + std::to_string(seq), 640, 480};
  kf.depth = {"png16", "depth" + tag + std::to_string(seq), 640, 480};
  return kf;
}

core::GridMap Grid(float height, int size = 8) {
  core::GridMap grid(0.02, size, size + 1, Eigen::Vector2d(-0.08, -0.1));
  grid.AddLayer("elevation", height);
  grid.AddLayer("variance", 1e-4f);
  grid.layer("elevation")(0, 0) = std::numeric_limits<float>::quiet_NaN();  // Unknown cell.
  grid.layer("elevation")(1, 2) = height + 0.15f;
  return grid;
}

core::SessionChunk Chunk(std::string id, std::vector<core::KeyframeData> keyframes) {
  return {.chunk_id = std::move(id), .keyframes = std::move(keyframes)};
}

// Parameter: "sqlite" (a file) or "memory" (OpenInMemoryMapStore).
class MapStoreModelTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("exo_model_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    StatusOr<std::unique_ptr<MapStore>> store = GetParam() == "sqlite"
                                                    ? OpenSqliteMapStore((dir_ / "map.db").string())
                                                    : OpenInMemoryMapStore();
    EXO_ASSERT_OK(store);
    store_ = *std::move(store);
  }
  void TearDown() override {
    store_.reset();
    fs::remove_all(dir_);
  }

  // A committed session of `n` keyframes along x; returns its session id.
  int64_t CommittedSession(const std::string& map, int n, const std::string& tag = "") {
    auto session = store_->BeginSession(map, {"unit-1", "test", "{}", "odometry", 10.0});
    EXO_EXPECT_OK(session);
    std::vector<core::KeyframeData> kfs;
    for (int i = 0; i < n; ++i) kfs.push_back(Keyframe(i, 0.5 * i, tag));
    EXO_EXPECT_OK(store_->AppendChunk(*session, Chunk("c0", kfs)));
    EXO_EXPECT_OK(store_->CommitSession(*session, {}));
    return *session;
  }

  int VersionCount(int64_t map_id) { return store_->GetMap(map_id)->version_count; }

  fs::path dir_;
  std::unique_ptr<MapStore> store_;
};

TEST_P(MapStoreModelTest, EveryPayloadRoundTrips) {
  auto session =
      store_->BeginSession("home", {"unit-7", "live", R"({"rig":"default"})", "odometry", 10.0});
  EXO_ASSERT_OK(session);
  core::KeyframeData kf0 = Keyframe(0, 0.0);
  kf0.features = {"orb-v1", std::string("\x01\x02\x00\x03", 4)};
  kf0.bow = {"bow-v1", "words"};
  kf0.room_embedding = {0.25f, -1.5f, 3.0f};
  kf0.room_labels = {{"kitchen", 0.75f}, {"corridor", 0.25f}};
  core::KeyframeData kf1 = Keyframe(1, 1.0);
  core::SessionChunk chunk = Chunk("first", {kf0, kf1});
  chunk.submaps = {{0, Grid(0.05f)}};
  for (int i = 0; i < 5; ++i) {
    chunk.imu.push_back(
        {10.0 + 0.005 * i, Eigen::Vector3d(0.1 * i, 0, 0), Eigen::Vector3d(0, 0, 9.81)});
  }
  EXO_ASSERT_OK(store_->AppendChunk(*session, chunk));
  core::SessionChunk later{.chunk_id = "imu-2"};
  later.imu.push_back({11.0, Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(4, 5, 6)});
  EXO_ASSERT_OK(store_->AppendChunk(*session, later));

  // The optimised version: poses differ from odometry, one loop edge, one room with terrain.
  core::VersionContent content;
  content.poses = {{{*session, 0}, Pose(0.0, 0.1)}, {{*session, 1}, Pose(1.0, 0.2, 0.3)}};
  core::GraphEdge edge{core::EdgeKind::kLoop, {*session, 0}, {*session, 1}, Pose(1.0, 0.1, 0.3)};
  edge.information = Eigen::Matrix<double, 6, 6>::Identity() * 400.0;
  edge.information(0, 5) = edge.information(5, 0) = 3.5;
  content.edges = {edge};
  content.rooms = {{4, "kitchen", 0, {{*session, 0}, {*session, 1}}, Grid(0.02f, 16)}};
  auto version = store_->CommitSession(*session, {"optimised", R"({"loop":true})", content});
  EXO_ASSERT_OK(version);

  const int64_t map_id = store_->FindMap("home")->id;
  auto keyframes = store_->ListKeyframes(map_id, std::nullopt);
  EXO_ASSERT_OK(keyframes);
  ASSERT_EQ(keyframes->size(), 2u);
  const KeyframeRecord& k0 = (*keyframes)[0];
  EXPECT_NEAR(k0.T_world_body.translation().y(), 0.1, 1e-12);       // Version pose.
  EXPECT_NEAR(k0.T_world_body_odom.translation().y(), 0.0, 1e-12);  // Odometry pose.
  EXPECT_NEAR(k0.T_body_camera.translation().x(), 0.1, 1e-12);
  EXPECT_TRUE(k0.has_features && k0.has_bow && k0.has_submap && k0.has_depth);
  EXPECT_FALSE((*keyframes)[1].has_features || (*keyframes)[1].has_submap);
  EXPECT_EQ(k0.room_embedding, kf0.room_embedding);
  ASSERT_EQ(k0.room_labels.size(), 2u);
  EXPECT_EQ(k0.room_labels[0].label, "kitchen");
  EXPECT_FLOAT_EQ(k0.room_labels[0].score, 0.75f);

  auto features = store_->GetKeyframeFeatures(map_id, k0.id);
  EXO_ASSERT_OK(features);
  EXPECT_EQ(features->codec, "orb-v1");
  EXPECT_EQ(features->bytes, kf0.features.bytes);
  EXPECT_EQ(store_->GetKeyframeBow(map_id, k0.id)->bytes, "words");
  EXPECT_EQ(store_->GetKeyframeFeatures(map_id, (*keyframes)[1].id).status().code(),
            StatusCode::kNotFound);

  auto submap = store_->GetSubmap(map_id, k0.id);
  EXO_ASSERT_OK(submap);
  EXPECT_EQ(submap->size_x(), 8);
  EXPECT_EQ(submap->size_y(), 9);
  EXPECT_DOUBLE_EQ(submap->origin_m().y(), -0.1);
  EXPECT_TRUE(std::isnan(submap->layer("elevation")(0, 0)));  // Unknown stays unknown.
  // Submaps are stored quantised (payload_codec.h, grid-q16-v3): 1 mm heights, 0.55% variances.
  EXPECT_NEAR(submap->layer("elevation")(1, 2), 0.2f, 0.0005f);
  EXPECT_NEAR(submap->layer("variance")(3, 3), 1e-4f, 0.0055f * 1e-4f);

  auto imu = store_->GetSessionImu(*session);
  EXO_ASSERT_OK(imu);
  ASSERT_EQ(imu->size(), 6u);
  EXPECT_DOUBLE_EQ((*imu)[4].gyro_rad_s.x(), 0.4);
  EXPECT_DOUBLE_EQ((*imu)[5].accel_m_s2.z(), 6.0);

  auto edges = store_->ListEdges(map_id, std::nullopt);
  EXO_ASSERT_OK(edges);
  ASSERT_EQ(edges->size(), 1u);
  EXPECT_EQ((*edges)[0].edge.kind, core::EdgeKind::kLoop);
  EXPECT_EQ((*edges)[0].edge.to, (core::KeyframeRef{*session, 1}));
  EXPECT_EQ((*edges)[0].to_keyframe_id, (*keyframes)[1].id);
  EXPECT_EQ((*edges)[0].edge.information, edge.information);

  auto rooms = store_->ListRooms(map_id, std::nullopt);
  EXO_ASSERT_OK(rooms);
  ASSERT_EQ(rooms->size(), 1u);
  EXPECT_EQ((*rooms)[0].room_id, 4);
  EXPECT_EQ((*rooms)[0].label, "kitchen");
  EXPECT_EQ((*rooms)[0].keyframe_ids, (std::vector<int64_t>{k0.id, (*keyframes)[1].id}));
  ASSERT_TRUE((*rooms)[0].terrain.has_value());
  EXPECT_EQ((*rooms)[0].terrain->size_x, 16);
  EXPECT_EQ((*rooms)[0].terrain->layers, (std::vector<std::string>{"elevation", "variance"}));
  auto terrain = store_->GetRoomTerrain(map_id, std::nullopt, 4);
  EXO_ASSERT_OK(terrain);
  EXPECT_FLOAT_EQ(terrain->layer("elevation")(5, 5), 0.02f);
  EXPECT_EQ(store_->GetRoomTerrain(map_id, std::nullopt, 5).status().code(), StatusCode::kNotFound);

  auto record = store_->GetVersion(map_id, std::nullopt);
  EXO_ASSERT_OK(record);
  EXPECT_EQ(record->keyframe_count, 2);
  EXPECT_EQ(record->edge_count, 1);
  EXPECT_EQ(record->room_count, 1);
  EXPECT_EQ(record->parameters_json, R"({"loop":true})");

  auto sessions = store_->ListSessions(map_id);
  EXO_ASSERT_OK(sessions);
  ASSERT_EQ(sessions->size(), 1u);
  EXPECT_EQ((*sessions)[0].state, SessionState::kCommitted);
  EXPECT_EQ((*sessions)[0].info.device, "unit-7");
  EXPECT_EQ((*sessions)[0].keyframe_count, 2);
  EXPECT_EQ((*sessions)[0].submap_count, 1);
  EXPECT_EQ((*sessions)[0].imu_sample_count, 6);
  EXPECT_EQ((*sessions)[0].chunk_count, 2);
  EXPECT_EQ(*store_->ListChunkIds(*session), (std::vector<std::string>{"first", "imu-2"}));
  ASSERT_TRUE(store_->Check(CheckLevel::kFull)->ok());
}

TEST_P(MapStoreModelTest, ChunksAreIdempotentByIdAndContent) {
  auto session = store_->BeginSession("home", {});
  const core::SessionChunk chunk = Chunk("c-1", {Keyframe(0, 0.0), Keyframe(1, 0.5)});
  EXO_ASSERT_OK(store_->AppendChunk(*session, chunk));
  // The same chunk again (a retry after a lost acknowledgement) is accepted and stores nothing.
  EXO_ASSERT_OK(store_->AppendChunk(*session, chunk));
  EXPECT_EQ(store_->GetSession(*session)->keyframe_count, 2);
  // The same id with other content is refused, naming the chunk.
  const Status conflict = store_->AppendChunk(*session, Chunk("c-1", {Keyframe(2, 1.0)}));
  EXPECT_EQ(conflict.code(), StatusCode::kAlreadyExists);
  EXPECT_NE(conflict.message().find("c-1"), std::string::npos) << conflict.message();
  // Another id with a seq already stored is refused as a whole.
  EXPECT_EQ(
      store_->AppendChunk(*session, Chunk("c-2", {Keyframe(3, 1.5), Keyframe(1, 2.0)})).code(),
      StatusCode::kAlreadyExists);
  EXPECT_EQ(store_->GetSession(*session)->keyframe_count, 2);
  EXO_ASSERT_OK(store_->CommitSession(*session, {}));
  // After the commit a resent chunk is still acknowledged; a new one is refused.
  EXO_EXPECT_OK(store_->AppendChunk(*session, chunk));
  EXPECT_EQ(store_->AppendChunk(*session, Chunk("c-3", {Keyframe(5, 0)})).code(),
            StatusCode::kFailedPrecondition);
}

TEST_P(MapStoreModelTest, BadChunksNameTheProblemAndWriteNothing) {
  auto session = store_->BeginSession("home", {});
  const auto expect_invalid = [&](const core::SessionChunk& chunk, const std::string& needle) {
    const Status status = store_->AppendChunk(*session, chunk);
    EXPECT_EQ(status.code(), StatusCode::kInvalidArgument) << status.ToString();
    EXPECT_NE(status.message().find(needle), std::string::npos) << status.message();
  };
  expect_invalid(Chunk("", {Keyframe(0, 0)}), "chunk id");
  expect_invalid(Chunk("has space", {Keyframe(0, 0)}), "chunk id");
  expect_invalid(Chunk("c", {Keyframe(0, 0), Keyframe(0, 1)}), "appears twice");
  expect_invalid(Chunk("c", {}), "empty");
  core::KeyframeData nan_embedding = Keyframe(0, 0);
  nan_embedding.room_embedding = {std::nanf("")};
  expect_invalid(Chunk("c", {nan_embedding}), "embedding");
  core::KeyframeData codecless = Keyframe(0, 0);
  codecless.features.bytes = "x";
  expect_invalid(Chunk("c", {codecless}), "codec");
  core::SessionChunk orphan_submap = Chunk("c", {Keyframe(0, 0)});
  orphan_submap.submaps = {{7, Grid(0.0f)}};
  expect_invalid(orphan_submap, "seq 7");
  core::SessionChunk huge_grid = Chunk("c", {Keyframe(0, 0)});
  huge_grid.submaps = {{0, core::GridMap(0.02, 5000, 2, Eigen::Vector2d::Zero())}};
  huge_grid.submaps[0].grid.AddLayer("elevation");
  expect_invalid(huge_grid, "cells per side");
  core::SessionChunk backwards_imu = Chunk("c", {Keyframe(0, 0)});
  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();  // Not {}: that leaves it uninitialised.
  backwards_imu.imu = {{2.0, zero, zero}, {1.0, zero, zero}};
  expect_invalid(backwards_imu, "increase");
  EXPECT_EQ(store_->GetSession(*session)->keyframe_count, 0);
  EXPECT_TRUE(store_->ListChunkIds(*session)->empty());
}

TEST_P(MapStoreModelTest, PlainCommitCarriesTheParentsGraphAndRooms) {
  auto first = store_->BeginSession("home", {});
  EXO_ASSERT_OK(store_->AppendChunk(*first, Chunk("a", {Keyframe(0, 0), Keyframe(1, 1)})));
  core::VersionContent content;
  content.poses = {{{*first, 0}, Pose(0, 0)}, {{*first, 1}, Pose(1, 0)}};
  content.edges = {{core::EdgeKind::kOdometry, {*first, 0}, {*first, 1}, Pose(1, 0)}};
  content.rooms = {{1, "office", 0, {{*first, 0}, {*first, 1}}, std::nullopt}};
  auto v1 = store_->CommitSession(*first, {"first", "{}", content});
  EXO_ASSERT_OK(v1);
  const int64_t second = CommittedSession("home", 3, "b");
  const int64_t map_id = store_->FindMap("home")->id;
  // The second session's version (pending: not served until merged, see VersionRecord).
  auto v2 = store_->GetVersion(map_id, store_->ListVersions(map_id)->back().id);
  EXPECT_TRUE(v2->pending());
  EXPECT_EQ(store_->GetVersion(map_id, std::nullopt)->id, *v1);
  EXPECT_EQ(v2->parent_ids, std::vector<int64_t>{*v1});
  EXPECT_EQ(v2->session_id, second);
  EXPECT_EQ(v2->keyframe_count, 5);
  EXPECT_EQ(v2->edge_count, 1);
  EXPECT_EQ(v2->room_count, 1);
  EXPECT_EQ(store_->ListRooms(map_id, std::nullopt)->front().label, "office");
  // The first version is unchanged.
  EXPECT_EQ(store_->GetVersion(map_id, *v1)->keyframe_count, 2);
}

TEST_P(MapStoreModelTest, WrittenVersionsAreValidatedAsAWhole) {
  const int64_t s1 = CommittedSession("home", 2, "a");
  const int64_t s2 = CommittedSession("home", 2, "b");
  const int64_t elsewhere = CommittedSession("elsewhere", 1, "c");
  auto open = store_->BeginSession("home", {});
  EXO_ASSERT_OK(store_->AppendChunk(*open, Chunk("x", {Keyframe(0, 0, "d")})));
  const int64_t map_id = store_->FindMap("home")->id;
  auto versions = store_->ListVersions(map_id);
  ASSERT_EQ(versions->size(), 2u);
  const int64_t v1 = (*versions)[0].id, v2 = (*versions)[1].id;

  VersionWrite merge;
  merge.parent_ids = {v1, v2};
  merge.description = "merge";
  merge.content.poses = {{{s1, 0}, Pose(0, 0)}, {{s1, 1}, Pose(0.5, 0)}, {{s2, 0}, Pose(0, 0.01)}};
  merge.content.edges = {{core::EdgeKind::kInterSession, {s1, 0}, {s2, 0}, Pose(0, 0.01)}};
  const auto expect_refused = [&](VersionWrite write, StatusCode code, const std::string& needle) {
    auto result = store_->WriteVersion(map_id, write);
    EXPECT_EQ(result.status().code(), code) << result.status().ToString();
    EXPECT_NE(result.status().message().find(needle), std::string::npos)
        << result.status().message();
    EXPECT_EQ(VersionCount(map_id), 2);
  };
  VersionWrite foreign = merge;
  foreign.content.poses.push_back({{elsewhere, 0}, Pose(0, 0)});
  expect_refused(foreign, StatusCode::kInvalidArgument, "another map");
  VersionWrite uncommitted = merge;
  uncommitted.content.poses.push_back({{*open, 0}, Pose(0, 0)});
  expect_refused(uncommitted, StatusCode::kInvalidArgument, "open");
  VersionWrite dangling = merge;
  dangling.content.edges.push_back({core::EdgeKind::kLoop, {s1, 0}, {s2, 1}, Pose(0, 0)});
  expect_refused(dangling, StatusCode::kInvalidArgument, "not in the version");
  VersionWrite no_parent = merge;
  no_parent.parent_ids = {};
  expect_refused(no_parent, StatusCode::kInvalidArgument, "parent");
  VersionWrite wrong_parent = merge;
  wrong_parent.parent_ids = {v1, 999};
  expect_refused(wrong_parent, StatusCode::kNotFound, "999");
  VersionWrite nan_pose = merge;
  nan_pose.content.poses[0].T_world_body = Pose(std::nan(""), 0);
  expect_refused(nan_pose, StatusCode::kInvalidArgument, "not finite");
  // Made on another version than the served one (here v1: v2 is a pending session), as when a
  // version landed after the merge read the map: refused inside the write, as a conflict.
  VersionWrite stale = merge;
  stale.expected_latest_id = v2;
  expect_refused(stale, StatusCode::kAborted, "landed while this merge was made on version");
  merge.expected_latest_id = v1;

  auto merged = store_->WriteVersion(map_id, merge);
  EXO_ASSERT_OK(merged);
  auto record = store_->GetVersion(map_id, std::nullopt);
  EXPECT_EQ(record->id, *merged);
  EXPECT_EQ(record->kind, "merge");
  EXPECT_EQ(record->parent_ids, (std::vector<int64_t>{v1, v2}));
  EXPECT_EQ(record->keyframe_count, 3);  // One keyframe of s2 left out: bounded growth.
  EXPECT_FALSE(record->session_id.has_value());
  EXPECT_TRUE(store_->Check(CheckLevel::kQuick)->ok());
}

TEST_P(MapStoreModelTest, JobsFollowTheirLifecycleAndEverythingIsAudited) {
  CommittedSession("home", 1);
  const int64_t map_id = store_->FindMap("home")->id;
  auto job = store_->CreateJob(map_id, "merge", R"({"session":1})");
  EXO_ASSERT_OK(job);
  EXPECT_EQ(store_->GetJob(*job)->state, JobState::kQueued);
  EXO_ASSERT_OK(store_->UpdateJob(*job, {JobState::kRunning, 0.5}));
  EXPECT_DOUBLE_EQ(store_->GetJob(*job)->progress, 0.5);
  EXPECT_EQ(store_->UpdateJob(*job, {JobState::kRunning, 1.5}).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->UpdateJob(*job, {JobState::kSucceeded, 1.0, "{}", "", 999}).code(),
            StatusCode::kInvalidArgument);
  const int64_t version = *store_->GetMap(map_id)->latest_version_id;
  ASSERT_TRUE(
      store_->UpdateJob(*job, {JobState::kSucceeded, 1.0, R"({"kept":1})", "", version}).ok());
  auto done = store_->GetJob(*job);
  EXPECT_EQ(done->state, JobState::kSucceeded);
  EXPECT_EQ(done->result_json, R"({"kept":1})");
  EXPECT_EQ(done->result_version_id, version);
  // Finished jobs are final.
  EXPECT_EQ(store_->UpdateJob(*job, {JobState::kFailed, 1.0}).code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->ListJobs(map_id)->size(), 1u);
  EXPECT_EQ(store_->CreateJob(999, "merge", "{}").status().code(), StatusCode::kNotFound);

  ASSERT_TRUE(store_
                  ->AppendAudit({.actor = "clinician:ann",
                                 .action = "label.edit",
                                 .map_id = map_id,
                                 .details_json = R"({"room":1})"})
                  .ok());
  auto audit = store_->ListAudit(map_id, 100);
  EXO_ASSERT_OK(audit);
  std::vector<std::string> actions;
  for (const AuditEntry& entry : *audit) actions.push_back(entry.action);
  // Newest first.
  EXPECT_EQ(actions,
            (std::vector<std::string>{"label.edit", "job.succeeded", "job.create", "session.commit",
                                      "version.write", "session.begin"}));
  EXPECT_EQ(audit->front().actor, "clinician:ann");
  EXPECT_EQ(audit->back().actor, "store");
  EXPECT_EQ(store_->ListAudit(map_id, 2)->size(), 2u);
}

TEST_P(MapStoreModelTest, GarbageCollectionRemovesOnlyWhatNothingReferences) {
  const int64_t kept = CommittedSession("home", 2, "shared");
  // An aborted session: one blob shared with the committed one, others its own, plus a submap.
  auto aborted = store_->BeginSession("home", {});
  core::SessionChunk chunk = Chunk("x", {Keyframe(0, 0, "shared"), Keyframe(5, 1, "own")});
  chunk.submaps = {{5, Grid(0.1f)}};
  chunk.imu = {{1.0, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()}};  // {} is uninitialised.
  EXO_ASSERT_OK(store_->AppendChunk(*aborted, chunk));
  EXO_ASSERT_OK(store_->AbortSession(*aborted));

  auto report = store_->CollectGarbage();
  EXO_ASSERT_OK(report);
  EXPECT_EQ(report->sessions_purged, 1);
  EXPECT_EQ(report->blobs_removed, 4);  // "own5" colour and depth, the submap, the IMU run.
  EXPECT_GT(report->bytes_freed, 0);
  const int64_t map_id = store_->FindMap("home")->id;
  auto keyframes = store_->ListKeyframes(map_id, std::nullopt);
  ASSERT_EQ(keyframes->size(), 2u);
  for (const KeyframeRecord& k : *keyframes) {
    EXO_EXPECT_OK(store_->GetKeyframeImage(map_id, k.id, ImageKind::kColor));
    EXO_EXPECT_OK(store_->GetKeyframeImage(map_id, k.id, ImageKind::kDepth));
  }
  auto purged = store_->GetSession(*aborted);
  EXPECT_TRUE(purged->purged);
  EXPECT_EQ(purged->keyframe_count, 0);
  EXPECT_EQ(store_->GetSession(kept)->keyframe_count, 2);
  // Nothing left to collect; the store is sound.
  EXPECT_EQ(store_->CollectGarbage()->blobs_removed, 0);
  EXPECT_TRUE(store_->Check(CheckLevel::kFull)->ok());
}

TEST_P(MapStoreModelTest, StatsMeasureSizeAndDistanceWalked) {
  CommittedSession("home", 5);  // Keyframes 0.5 m apart: 2 m walked.
  auto stats = store_->Stats();
  EXO_ASSERT_OK(stats);
  ASSERT_EQ(stats->maps.size(), 1u);
  EXPECT_NEAR(stats->maps[0].walked_m, 2.0, 1e-9);
  ASSERT_EQ(stats->sessions.size(), 1u);
  EXPECT_EQ(stats->sessions[0].keyframes, 5);
  EXPECT_EQ(stats->blob_count, 10);
  EXPECT_EQ(stats->sessions[0].bytes, stats->blob_bytes);
  EXPECT_NEAR(stats->maps[0].bytes_per_m, stats->blob_bytes / 2.0, 1e-9);
  bool saw_keyframes = false;
  for (const StoreStats::Table& table : stats->tables) {
    if (table.name == "keyframes") {
      saw_keyframes = true;
      EXPECT_EQ(table.rows, 5);
      EXPECT_GT(table.bytes, 0);
    }
  }
  EXPECT_TRUE(saw_keyframes);
}

INSTANTIATE_TEST_SUITE_P(Stores, MapStoreModelTest, ::testing::Values("sqlite", "memory"),
                         [](const auto& param_info) { return param_info.param; });

// --- File-only behaviour: migration, backup, damage -------------------------------------------

class MapStoreFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("exo_file_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = (dir_ / "map.db").string();
  }
  void TearDown() override { fs::remove_all(dir_); }

  void Sql(const std::string& path, const std::string& sql) {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    char* error = nullptr;
    EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
        << (error ? error : "");
    sqlite3_free(error);
    sqlite3_close(db);
  }

  fs::path dir_;
  std::string path_;
};

// storage/testdata/store_v1.sql: a schema-1 store written by the build before migration 2.
TEST_F(MapStoreFileTest, MigratesAStoredVersionOneFile) {
  std::ifstream fixture(std::string(EXO_SOURCE_DIR) + "/storage/testdata/store_v1.sql");
  ASSERT_TRUE(fixture) << "fixture missing";
  std::stringstream sql;
  sql << fixture.rdbuf();
  Sql(path_, sql.str());

  auto store = OpenSqliteMapStore(path_);
  EXO_ASSERT_OK(store);
  auto maps = (*store)->ListMaps();
  EXO_ASSERT_OK(maps);
  ASSERT_EQ(maps->size(), 2u);
  const MapSummary& home = (*maps)[0];
  EXPECT_EQ(home.name, "fixture-home");
  EXPECT_EQ(home.version_count, 2);
  EXPECT_EQ(home.session_count, 2);
  // The second session's version stacks on the first, unaligned (no merge): pending since
  // schema 4's semantics, so the first session's is what is served.
  EXPECT_EQ(home.keyframe_count, 3);
  EXPECT_TRUE((*store)->ListVersions(home.id)->back().pending());
  auto keyframes = (*store)->ListKeyframes(home.id, (*store)->ListVersions(home.id)->back().id);
  EXO_ASSERT_OK(keyframes);
  ASSERT_EQ(keyframes->size(), 6u);
  EXPECT_NEAR((*keyframes)[5].T_world_body.translation().y(), 0.1, 1e-12);
  EXPECT_FALSE((*keyframes)[0].has_features);  // Columns added by migration 2 are empty.
  EXPECT_TRUE((*keyframes)[0].room_labels.empty());
  auto image = (*store)->GetKeyframeImage(home.id, (*keyframes)[0].id, ImageKind::kColor);
  EXO_ASSERT_OK(image);  // Hash still matches.
  EXPECT_EQ(image->width, 16);
  auto sessions = (*store)->ListSessions(home.id);
  ASSERT_EQ(sessions->size(), 3u);
  EXPECT_EQ((*sessions)[2].state, SessionState::kAborted);
  EXPECT_TRUE((*store)->Check(CheckLevel::kFull)->ok());
  // The migrated store takes the new model's writes.
  auto open = (*store)->ListSessions((*maps)[1].id);
  ASSERT_EQ(open->size(), 1u);
  EXPECT_TRUE(
      (*store)->AppendChunk(open->front().id, Chunk("after-migration", {Keyframe(0, 0)})).ok());
  store->reset();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &stmt, nullptr);
  ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(stmt, 0), CurrentSchemaVersion());
  sqlite3_finalize(stmt);
  sqlite3_close(db);
}

TEST_F(MapStoreFileTest, NewerFileIsRefusedAndLeftByteForByte) {
  { EXO_ASSERT_OK(OpenSqliteMapStore(path_)); }
  Sql(path_, "PRAGMA user_version = " + std::to_string(CurrentSchemaVersion() + 1));
  std::ifstream before_file(path_, std::ios::binary);
  const std::string before((std::istreambuf_iterator<char>(before_file)), {});
  auto store = OpenSqliteMapStore(path_);
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(store.status().message().find("newer than this build"), std::string::npos)
      << store.status().message();
  std::ifstream after_file(path_, std::ios::binary);
  const std::string after((std::istreambuf_iterator<char>(after_file)), {});
  EXPECT_EQ(before, after);
}

TEST_F(MapStoreFileTest, BackupIsAVerifiedCopy) {
  auto store = OpenSqliteMapStore(path_);
  EXO_ASSERT_OK(store);
  auto session = (*store)->BeginSession("home", {});
  EXO_ASSERT_OK((*store)->AppendChunk(*session, Chunk("a", {Keyframe(0, 0), Keyframe(1, 1)})));
  EXO_ASSERT_OK((*store)->CommitSession(*session, {}));
  // An open session's chunk in the WAL is part of the copy too.
  auto open = (*store)->BeginSession("home", {});
  EXO_ASSERT_OK((*store)->AppendChunk(*open, Chunk("b", {Keyframe(0, 3, "x")})));
  const std::string copy_path = (dir_ / "copy.db").string();
  EXO_ASSERT_OK((*store)->Backup(copy_path));
  EXPECT_EQ((*store)->Backup(copy_path).code(), StatusCode::kAlreadyExists);

  auto copy = OpenSqliteMapStore(copy_path);
  EXO_ASSERT_OK(copy);
  EXPECT_EQ((*copy)->FindMap("home")->keyframe_count, 2);
  EXPECT_EQ((*copy)->GetSession(*open)->keyframe_count, 1);
  EXPECT_TRUE((*copy)->Check(CheckLevel::kFull)->ok());
}

TEST_F(MapStoreFileTest, CheckFindsBrokenInvariantsAndHashes) {
  {
    auto store = OpenSqliteMapStore(path_);
    auto session = (*store)->BeginSession("home", {});
    EXO_ASSERT_OK((*store)->AppendChunk(*session, Chunk("a", {Keyframe(0, 0)})));
    EXO_ASSERT_OK((*store)->CommitSession(*session, {}));
    auto open = (*store)->BeginSession("home", {});
    EXO_ASSERT_OK((*store)->AppendChunk(*open, Chunk("b", {Keyframe(0, 1, "o")})));
  }
  // Damage that SQLite cannot see: a version naming an open session's keyframe, and a blob whose
  // bytes no longer match their hash.
  Sql(path_,
      "INSERT INTO version_keyframes SELECT 1, id, 0, 0, 0, 0, 0, 0, 1 FROM keyframes WHERE "
      "session_id = 2; UPDATE blobs SET bytes = X'00', size = 1 WHERE codec = 'png16' AND rowid "
      "= (SELECT min(rowid) FROM blobs WHERE codec = 'png16')");
  auto store = OpenSqliteMapStore(path_);
  EXO_ASSERT_OK(store);
  auto quick = (*store)->Check(CheckLevel::kQuick);
  EXO_ASSERT_OK(quick);
  ASSERT_EQ(quick->problems.size(), 1u);
  EXPECT_NE(quick->problems[0].find("open session"), std::string::npos) << quick->problems[0];
  auto full = (*store)->Check(CheckLevel::kFull);
  ASSERT_EQ(full->problems.size(), 2u);
  EXPECT_NE(full->problems[1].find("does not match its hash"), std::string::npos);
}

// Another process holding the writer lock (here: another open file description) makes writes
// wait and then fail with Unavailable, without touching the store; reads go on.
TEST_F(MapStoreFileTest, WritesWaitForAnotherProcesssWriterLock) {
  SqliteMapStoreOptions options;
  options.busy_timeout_ms = 50;
  auto store = OpenSqliteMapStore(path_, options);
  EXO_ASSERT_OK(store);
  auto other = internal::WriterLock::Open(path_);
  EXO_ASSERT_OK(other);
  EXO_ASSERT_OK(other->Lock(0));
  auto blocked = (*store)->BeginSession("home", {});
  EXPECT_EQ(blocked.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(blocked.status().message().find("another process"), std::string::npos);
  EXPECT_TRUE((*store)->ListMaps()->empty());
  other->Unlock();
  EXO_EXPECT_OK((*store)->BeginSession("home", {}));
}

}  // namespace
}  // namespace exo::storage
