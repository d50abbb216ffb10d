#include <sqlite3.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "storage/map_store.h"

namespace exo::storage {
namespace {

namespace fs = std::filesystem;

// Appends keyframes as one chunk with a fresh chunk id.
Status Add(MapStore* store, int64_t session, std::vector<core::KeyframeData> keyframes) {
  static int next_chunk = 0;
  return store->AppendChunk(
      session, {.chunk_id = "chunk-" + std::to_string(next_chunk++), .keyframes = keyframes});
}

class SqliteMapStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("exo_store_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = (dir_ / "map.db").string();
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::unique_ptr<MapStore> Open() {
    auto store = OpenSqliteMapStore(path_);
    EXO_EXPECT_OK(store);
    return std::move(store).value();
  }

  static core::KeyframeData Keyframe(int seq, double x, std::string color = "jpeg-bytes") {
    core::KeyframeData kf;
    kf.seq = seq;
    kf.timestamp_s = seq * 0.1;
    kf.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(x, 0, 0));
    kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 585, 585, 320, 240);
    kf.color = {"jpeg", color + std::to_string(seq), 640, 480};
    kf.depth = {"png16", "depth" + std::to_string(seq), 640, 480};
    return kf;
  }

  int64_t CountRows(const std::string& table) {
    sqlite3* db = nullptr;
    sqlite3_open_v2(path_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
    sqlite3_stmt* stmt = nullptr;
    sqlite3_prepare_v2(db, ("SELECT count(*) FROM " + table).c_str(), -1, &stmt, nullptr);
    sqlite3_step(stmt);
    const int64_t n = sqlite3_column_int64(stmt, 0);
    sqlite3_finalize(stmt);
    sqlite3_close(db);
    return n;
  }

  fs::path dir_;
  std::string path_;
};

TEST_F(SqliteMapStoreTest, FilesAreReadableByTheOwnerOnly) {
  {
    auto store = Open();
    auto session = store->BeginSession("home", {});
    EXO_ASSERT_OK(session);
    ASSERT_TRUE(
        store->AppendChunk(*session, {.chunk_id = "c0", .keyframes = {Keyframe(0, 0)}}).ok());
    EXO_ASSERT_OK(store->CommitSession(*session, {}));
    EXO_ASSERT_OK(store->Backup((dir_ / "backup.db").string()));
    int checked = 0;
    for (const fs::directory_entry& entry : fs::directory_iterator(dir_)) {
      const fs::perms perms = entry.status().permissions();
      EXPECT_EQ(perms & (fs::perms::group_all | fs::perms::others_all), fs::perms::none)
          << entry.path() << " is readable by others";
      ++checked;
    }
    // The store, its WAL and shared memory, the writer's lock, the backup.
    EXPECT_GE(checked, 5);
  }
}

TEST_F(SqliteMapStoreTest, SessionCommitCreatesVersionWithKeyframes) {
  auto store = Open();
  auto session = store->BeginSession("home", {"dev", "src", "{}", "groundtruth", 0.0});
  EXO_ASSERT_OK(session);
  std::vector<core::KeyframeData> kfs = {Keyframe(0, 0.0), Keyframe(1, 0.5)};
  EXO_ASSERT_OK(Add(store.get(), *session, kfs));
  auto version = store->CommitSession(*session, {"first", "{\"a\":1}"});
  EXO_ASSERT_OK(version);

  auto summary = store->FindMap("home");
  EXO_ASSERT_OK(summary);
  EXPECT_EQ(summary->keyframe_count, 2);
  EXPECT_EQ(summary->version_count, 1);
  EXPECT_EQ(summary->session_count, 1);
  EXPECT_EQ(summary->latest_version_id, *version);

  auto keyframes = store->ListKeyframes(summary->id, std::nullopt);
  EXO_ASSERT_OK(keyframes);
  ASSERT_EQ(keyframes->size(), 2u);
  EXPECT_NEAR((*keyframes)[1].T_world_body.translation().x(), 0.5, 1e-12);
  EXPECT_EQ((*keyframes)[1].intrinsics.fx, 585);
  EXPECT_TRUE((*keyframes)[1].has_depth);

  auto image = store->GetKeyframeImage(summary->id, (*keyframes)[1].id, ImageKind::kColor);
  EXO_ASSERT_OK(image);
  EXPECT_EQ(image->bytes, "jpeg-bytes1");
  EXPECT_EQ(image->codec, "jpeg");
  auto depth = store->GetKeyframeImage(summary->id, (*keyframes)[1].id, ImageKind::kDepth);
  EXO_ASSERT_OK(depth);
  EXPECT_EQ(depth->bytes, "depth1");
}

TEST_F(SqliteMapStoreTest, SecondSessionStacksOnLatestVersionAndSharesBlobs) {
  auto store = Open();
  auto s1 = store->BeginSession("home", {});
  EXO_ASSERT_OK(Add(store.get(), *s1, std::vector{Keyframe(0, 0.0, "same")}));
  auto v1 = store->CommitSession(*s1, {});
  auto s2 = store->BeginSession("home", {});
  EXO_ASSERT_OK(Add(store.get(), *s2, std::vector{Keyframe(0, 1.0, "same")}));
  auto v2 = store->CommitSession(*s2, {});
  ASSERT_TRUE(v1.ok() && v2.ok());

  auto summary = store->FindMap("home");
  auto versions = store->ListVersions(summary->id);
  EXO_ASSERT_OK(versions);
  ASSERT_EQ(versions->size(), 2u);
  EXPECT_TRUE((*versions)[0].parent_ids.empty());
  EXPECT_EQ((*versions)[1].parent_ids, std::vector<int64_t>{*v1});
  EXPECT_EQ((*versions)[0].keyframe_count, 1);
  EXPECT_EQ((*versions)[1].keyframe_count, 2);
  // Old versions stay readable as they were.
  auto old_keyframes = store->ListKeyframes(summary->id, *v1);
  EXO_ASSERT_OK(old_keyframes);
  EXPECT_EQ(old_keyframes->size(), 1u);
  // Identical colour bytes ("same0") are stored once; depth bytes too.
  EXPECT_EQ(CountRows("blobs"), 2);
}

// A later session's commit holds its keyframes in its own odometry frame: pending, stored, never
// the served map (GetVersion(nullopt), the summary, the next commit's parent) until a merge or an
// edit aligned to the map is written.
TEST_F(SqliteMapStoreTest, LaterSessionsArePendingUntilMergedAndNeverServed) {
  auto store = Open();
  const auto commit = [&](double x) {
    auto session = store->BeginSession("home", {});
    EXO_EXPECT_OK(Add(store.get(), *session, std::vector{Keyframe(0, x)}));
    return *store->CommitSession(*session, {});
  };
  const int64_t v1 = commit(0.0);
  const int64_t map = store->FindMap("home")->id;
  EXPECT_EQ(store->GetVersion(map, std::nullopt)->id, v1);
  EXPECT_FALSE(store->GetVersion(map, v1)->pending());  // The first session is the map.
  const int64_t v2 = commit(1.0);
  const int64_t v3 = commit(2.0);
  for (int64_t pending : {v2, v3}) {
    auto version = store->GetVersion(map, pending);
    EXO_ASSERT_OK(version);
    EXPECT_TRUE(version->pending());
    // Each stacks on the served map, never on another pending session.
    EXPECT_EQ(version->parent_ids, std::vector<int64_t>{v1});
    EXPECT_EQ(version->keyframe_count, 2);
  }
  EXPECT_EQ(store->GetVersion(map, std::nullopt)->id, v1);
  EXPECT_EQ(*store->FindMap("home")->latest_version_id, v1);
  EXPECT_EQ(store->FindMap("home")->keyframe_count, 1);
  EXPECT_EQ(store->ListKeyframes(map, std::nullopt)->size(), 1u);

  // A merge of v2 into the map is served; v3 stays pending.
  VersionWrite merge;
  merge.parent_ids = {v1, v2};
  auto keyframes = store->ListKeyframes(map, v2);
  for (const KeyframeRecord& k : *keyframes) {
    merge.content.poses.push_back({{k.session_id, k.seq}, k.T_world_body});
  }
  merge.expected_latest_id = v1;  // v2 and v3 landing did not change the served version.
  auto merged = store->WriteVersion(map, merge);
  EXO_ASSERT_OK(merged);
  EXPECT_EQ(store->GetVersion(map, std::nullopt)->id, *merged);
  EXPECT_TRUE(store->GetVersion(map, v3)->pending());
}

TEST_F(SqliteMapStoreTest, SessionRoomsStackOnTheParentsWithShiftedIds) {
  auto store = Open();
  core::GridMap terrain(0.02, 3, 2, {1.0, 2.0});
  terrain.AddLayer("elevation", 0.25f);
  const auto room = [&](int32_t id, std::string label, int64_t session, int32_t seq) {
    return core::RoomData{id, std::move(label), 0, {{session, seq}}, terrain};
  };
  auto s1 = store->BeginSession("home", {});
  EXO_ASSERT_OK(Add(store.get(), *s1, {Keyframe(0, 0.0), Keyframe(1, 1.0)}));
  core::VersionRequest r1;
  r1.rooms = {room(0, "kitchen", *s1, 0), room(1, "corridor", *s1, 1)};
  auto v1 = store->CommitSession(*s1, r1);
  EXO_ASSERT_OK(v1);

  auto s2 = store->BeginSession("home", {});
  EXO_ASSERT_OK(Add(store.get(), *s2, {Keyframe(0, 2.0)}));
  core::VersionRequest bad;
  bad.rooms = {room(0, "bedroom", *s1, 0)};  // Another session's keyframe.
  auto refused = store->CommitSession(*s2, bad);
  EXPECT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("not in the version"), std::string::npos)
      << refused.status().ToString();
  core::VersionRequest r2;
  r2.rooms = {room(0, "bedroom", *s2, 0)};
  auto v2 = store->CommitSession(*s2, r2);
  EXO_ASSERT_OK(v2);

  const int64_t map_id = store->FindMap("home")->id;
  auto rooms = store->ListRooms(map_id, *v2);
  EXO_ASSERT_OK(rooms);
  ASSERT_EQ(rooms->size(), 3u);
  EXPECT_EQ((*rooms)[2].room_id, 2);
  EXPECT_EQ((*rooms)[2].label, "bedroom");
  ASSERT_TRUE((*rooms)[2].terrain.has_value());
  auto grid = store->GetRoomTerrain(map_id, *v2, 2);
  EXO_ASSERT_OK(grid);
  EXPECT_FLOAT_EQ(grid->ValueAt("elevation", {1.03, 2.01}), 0.25f);
  EXPECT_EQ(store->ListRooms(map_id, *v1)->size(), 2u);  // The parent is unchanged.
}

TEST_F(SqliteMapStoreTest, SessionPosesAndEdgesGoOnTopOfTheParent) {
  auto store = Open();
  const auto edge = [](core::EdgeKind kind, core::KeyframeRef from, core::KeyframeRef to) {
    core::GraphEdge e;  // Identity pose and information.
    e.kind = kind;
    e.from = from;
    e.to = to;
    return e;
  };
  auto s1 = store->BeginSession("home", {});
  EXO_ASSERT_OK(Add(store.get(), *s1, {Keyframe(0, 0.0), Keyframe(1, 1.0)}));
  core::VersionRequest r1;
  r1.edges = {edge(core::EdgeKind::kOdometry, {*s1, 0}, {*s1, 1})};
  auto v1 = store->CommitSession(*s1, r1);
  EXO_ASSERT_OK(v1);

  auto s2 = store->BeginSession("home", {});
  EXO_ASSERT_OK(Add(store.get(), *s2, {Keyframe(0, 2.0), Keyframe(1, 3.0)}));
  core::VersionRequest bad;
  bad.edges = {edge(core::EdgeKind::kLoop, {*s1, 0}, {*s1, 1})};  // Not this session.
  EXPECT_EQ(store->CommitSession(*s2, bad).status().code(), StatusCode::kInvalidArgument);
  bad.edges = {edge(core::EdgeKind::kLoop, {*s2, 0}, {*s2, 7})};  // No such keyframe.
  EXPECT_EQ(store->CommitSession(*s2, bad).status().code(), StatusCode::kInvalidArgument);
  bad.edges.clear();
  bad.session_poses = {{{*s1, 0}, core::SE3()}};  // Another session's keyframe.
  EXPECT_EQ(store->CommitSession(*s2, bad).status().code(), StatusCode::kInvalidArgument);

  core::VersionRequest r2;
  const core::SE3 moved(Eigen::Quaterniond::Identity(), Eigen::Vector3d(3.0, 0.5, 0.0));
  r2.session_poses = {{{*s2, 1}, moved}};
  r2.edges = {edge(core::EdgeKind::kOdometry, {*s2, 0}, {*s2, 1}),
              edge(core::EdgeKind::kInterSession, {*s1, 1}, {*s2, 0})};
  auto v2 = store->CommitSession(*s2, r2);
  EXO_ASSERT_OK(v2);

  const int64_t map_id = store->FindMap("home")->id;
  auto edges = store->ListEdges(map_id, *v2);
  EXO_ASSERT_OK(edges);
  ASSERT_EQ(edges->size(), 3u);  // The parent's edge, then the session's two.
  EXPECT_EQ((*edges)[0].edge.from, (core::KeyframeRef{*s1, 0}));
  EXPECT_EQ((*edges)[2].edge.kind, core::EdgeKind::kInterSession);
  auto keyframes = store->ListKeyframes(map_id, *v2);
  EXO_ASSERT_OK(keyframes);
  ASSERT_EQ(keyframes->size(), 4u);
  EXPECT_TRUE((*keyframes)[3].T_world_body.IsApprox(moved, 1e-12));       // Optimised pose...
  EXPECT_FALSE((*keyframes)[3].T_world_body_odom.IsApprox(moved, 1e-6));  // ...odometry kept.
  EXPECT_EQ(store->ListEdges(map_id, *v1)->size(), 1u);  // The parent is unchanged.
}

TEST_F(SqliteMapStoreTest, FailedChunkChangesNothing) {
  auto store = Open();
  auto session = store->BeginSession("home", {});
  EXO_ASSERT_OK(Add(store.get(), *session, std::vector{Keyframe(0, 0.0)}));
  // Second chunk: a valid keyframe then a duplicate seq: the whole chunk is rejected.
  const Status duplicate =
      Add(store.get(), *session, std::vector{Keyframe(1, 1.0), Keyframe(0, 2.0)});
  EXPECT_EQ(duplicate.code(), StatusCode::kAlreadyExists);
  EXPECT_NE(duplicate.message().find("seq 0"), std::string::npos) << duplicate.message();
  EXPECT_EQ(CountRows("keyframes"), 1);
  // A keyframe with a NaN pose is rejected before anything is written.
  core::KeyframeData bad = Keyframe(5, std::nan(""));
  EXPECT_EQ(Add(store.get(), *session, std::vector{bad}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(CountRows("keyframes"), 1);
}

TEST_F(SqliteMapStoreTest, SessionStateIsEnforced) {
  auto store = Open();
  auto empty = store->BeginSession("home", {});
  EXPECT_EQ(store->CommitSession(*empty, {}).status().code(), StatusCode::kFailedPrecondition);
  EXO_ASSERT_OK(store->AbortSession(*empty));
  EXPECT_EQ(Add(store.get(), *empty, std::vector{Keyframe(0, 0)}).code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(store->AbortSession(*empty).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(Add(store.get(), 999, std::vector{Keyframe(0, 0)}).code(), StatusCode::kNotFound);
  EXPECT_EQ(store->BeginSession("", {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->CommitSession(*empty, {"", "not json"}).status().code(),
            StatusCode::kInvalidArgument);
  auto summary = store->FindMap("home");
  EXO_ASSERT_OK(summary);
  EXPECT_EQ(summary->version_count, 0);
  EXPECT_FALSE(summary->latest_version_id.has_value());
  EXPECT_EQ(store->ListKeyframes(summary->id, std::nullopt).status().code(), StatusCode::kNotFound);
}

TEST_F(SqliteMapStoreTest, ReadsNameMissingThings) {
  auto store = Open();
  EXPECT_EQ(store->GetMap(42).status().code(), StatusCode::kNotFound);
  EXPECT_NE(store->GetMap(42).status().message().find("42"), std::string::npos);
  auto session = store->BeginSession("home", {});
  EXO_ASSERT_OK(Add(store.get(), *session, std::vector{Keyframe(0, 0)}));
  EXO_ASSERT_OK(store->CommitSession(*session, {}));
  auto other = store->BeginSession("other", {});
  EXO_ASSERT_OK(other);
  auto home = store->FindMap("home");
  auto other_map = store->FindMap("other");
  auto kfs = store->ListKeyframes(home->id, std::nullopt);
  // A keyframe is only reachable through its own map.
  EXPECT_EQ(store->GetKeyframeImage(other_map->id, (*kfs)[0].id, ImageKind::kColor).status().code(),
            StatusCode::kNotFound);
  EXPECT_EQ(store->GetVersion(home->id, 999).status().code(), StatusCode::kNotFound);
}

TEST_F(SqliteMapStoreTest, PersistsAcrossReopenAndReadOnly) {
  {
    auto store = Open();
    auto session = store->BeginSession("home", {});
    EXO_ASSERT_OK(Add(store.get(), *session, std::vector{Keyframe(0, 0.25)}));
    EXO_ASSERT_OK(store->CommitSession(*session, {}));
  }
  SqliteMapStoreOptions options;
  options.read_only = true;
  auto store = OpenSqliteMapStore(path_, options);
  EXO_ASSERT_OK(store);
  auto maps = (*store)->ListMaps();
  EXO_ASSERT_OK(maps);
  ASSERT_EQ(maps->size(), 1u);
  EXPECT_EQ((*maps)[0].keyframe_count, 1);
  EXPECT_EQ((*store)->BeginSession("x", {}).status().code(), StatusCode::kPermissionDenied);
}

TEST_F(SqliteMapStoreTest, CorruptBlobIsDetected) {
  {
    auto store = Open();
    auto session = store->BeginSession("home", {});
    EXO_ASSERT_OK(Add(store.get(), *session, std::vector{Keyframe(0, 0)}));
    EXO_ASSERT_OK(store->CommitSession(*session, {}));
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE blobs SET bytes = X'00' WHERE codec = 'jpeg'", nullptr,
                         nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  auto store = Open();
  auto kfs = store->ListKeyframes(1, std::nullopt);
  EXO_ASSERT_OK(kfs);
  EXPECT_EQ(store->GetKeyframeImage(1, (*kfs)[0].id, ImageKind::kColor).status().code(),
            StatusCode::kDataLoss);
}

TEST_F(SqliteMapStoreTest, RejectsFilesThatAreNotMapStores) {
  {
    std::ofstream(path_)
        << "this is not a database, just text that is long enough to look like one";
  }
  auto garbage = OpenSqliteMapStore(path_);
  EXPECT_FALSE(garbage.ok());
  EXPECT_NE(garbage.status().message().find(path_), std::string::npos)
      << garbage.status().message();

  const std::string foreign = (dir_ / "foreign.db").string();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(foreign.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE t(x)", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  auto other = OpenSqliteMapStore(foreign);
  EXPECT_EQ(other.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(other.status().message().find("not an Exosense map store"), std::string::npos);
  SqliteMapStoreOptions read_only;
  read_only.read_only = true;
  EXPECT_EQ(OpenSqliteMapStore((dir_ / "missing.db").string(), read_only).status().code(),
            StatusCode::kNotFound);
}

TEST_F(SqliteMapStoreTest, ReadersSeeWholeVersionsWhileWriterCommits) {
  auto store = Open();
  std::atomic<bool> done{false};
  std::atomic<int> bad_reads{0}, reads{0};
  std::thread reader([&] {
    while (!done) {
      auto maps = store->ListMaps();
      if (!maps.ok()) {
        ++bad_reads;
        continue;
      }
      for (const MapSummary& m : *maps) {
        // The served version is the first session's: 3 keyframes. Every later one is pending,
        // stacked on it: 6. A reader never sees another count (a version half written).
        if (m.keyframe_count != (m.session_count == 0 ? 0 : 3)) ++bad_reads;
        auto versions = store->ListVersions(m.id);
        if (!versions.ok()) {
          ++bad_reads;
          continue;
        }
        for (const VersionRecord& v : *versions) {
          if (v.keyframe_count != (v.pending() ? 6 : 3)) ++bad_reads;
        }
      }
      ++reads;
    }
  });
  for (int s = 0; s < 10; ++s) {
    auto session = store->BeginSession("home", {});
    EXO_ASSERT_OK(Add(store.get(), *session, std::vector{Keyframe(0, s), Keyframe(1, s)}));
    EXO_ASSERT_OK(Add(store.get(), *session, std::vector{Keyframe(2, s)}));
    EXO_ASSERT_OK(store->CommitSession(*session, {}));
  }
  done = true;
  reader.join();
  EXPECT_EQ(bad_reads, 0);
  EXPECT_GT(reads, 0);
  EXPECT_EQ(store->FindMap("home")->keyframe_count, 3);
}

// Regression: a statement left stepped at COMMIT kept a read transaction open, so the automatic
// checkpoint never ran once chunks carried submaps or IMU, and the WAL grew with every chunk (172
// MB after 20 chunks; BENCHMARKS.md "Store bugs" 1). The writer checkpoints every ~8 MB of WAL:
// the database file takes the data and the WAL stays near that size.
TEST_F(SqliteMapStoreTest, WalIsCheckpointedWhileChunksWithSubmapsAndImuArrive) {
  auto store = Open();
  auto session = store->BeginSession("home", {"dev", "src", "{}", "groundtruth", 0.0});
  EXO_ASSERT_OK(session);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> height(0.0f, 0.05f);
  for (int c = 0; c < 30; ++c) {
    core::SessionChunk chunk;
    chunk.chunk_id = "c" + std::to_string(c);
    for (int k = 0; k < 4; ++k) {
      const int seq = 4 * c + k;
      chunk.keyframes.push_back(Keyframe(seq, 0.3 * seq, std::string(20000, 'a' + k)));
      core::GridMap grid(0.02, 200, 100, Eigen::Vector2d(-1.0, -1.0));
      grid.AddLayer("elevation");
      for (int i = 0; i < 200; ++i) {
        for (int j = 0; j < 100; ++j)
          grid.layer("elevation")(i, j) = height(rng);  // Incompressible.
      }
      chunk.submaps.push_back({seq, std::move(grid)});
    }
    for (int i = 0; i < 40; ++i) {
      chunk.imu.push_back(
          {c * 0.4 + i * 0.01, Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 9.81)});
    }
    EXO_ASSERT_OK(store->AppendChunk(*session, chunk)) << c;
  }
  // 30 chunks x 4 x (~70 kB grid + 20 kB image) = ~11 MB, measured while the store is open.
  const auto db_bytes = fs::file_size(path_);
  const auto wal_bytes = fs::exists(path_ + "-wal") ? fs::file_size(path_ + "-wal") : 0;
  EXPECT_GT(db_bytes, 6'000'000u);
  // 8 MB between checkpoints, plus the chunk that crossed it and the WAL frame headers.
  EXPECT_LT(wal_bytes, 10'500'000u);
}

TEST_F(SqliteMapStoreTest, TokensAreStoredByHashWithTheirHomesAndCanBeRevoked) {
  auto store = Open();
  const std::string hash_a(64, 'a'), hash_b(64, 'b');
  StatusOr<TokenRecord> device = store->CreateToken({.name = "unit-03",
                                                     .kind = TokenKind::kDevice,
                                                     .map_names = {"flat"},
                                                     .secret_hash = hash_a});
  EXO_ASSERT_OK(device);
  EXPECT_EQ(device->map_names, std::vector<std::string>{"flat"});
  EXPECT_FALSE(device->revoked_at_s);
  StatusOr<TokenRecord> clinician = store->CreateToken({.name = "dr-lee",
                                                        .kind = TokenKind::kClinician,
                                                        .map_names = {"house", "flat"},
                                                        .secret_hash = hash_b});
  EXO_ASSERT_OK(clinician);
  EXPECT_EQ(clinician->map_names, (std::vector<std::string>{"flat", "house"}));

  // The hash is the key; a second token with the same hash is refused.
  EXPECT_EQ(store->CreateToken({.name = "x", .kind = TokenKind::kAdmin, .secret_hash = hash_a})
                .status()
                .code(),
            StatusCode::kAlreadyExists);
  StatusOr<TokenRecord> found = store->FindToken(hash_b);
  EXO_ASSERT_OK(found);
  EXPECT_EQ(found->id, clinician->id);
  EXPECT_EQ(found->kind, TokenKind::kClinician);
  EXPECT_EQ(store->FindToken(std::string(64, 'c')).status().code(), StatusCode::kNotFound);

  // The rules of each kind, and what a hash must look like.
  const std::vector<TokenSpec> bad = {
      {.name = "d", .kind = TokenKind::kDevice, .secret_hash = std::string(64, 'd')},
      {.name = "d",
       .kind = TokenKind::kDevice,
       .map_names = {"a", "b"},
       .secret_hash = std::string(64, 'd')},
      {.name = "c", .kind = TokenKind::kClinician, .secret_hash = std::string(64, 'd')},
      {.name = "a",
       .kind = TokenKind::kAdmin,
       .map_names = {"a"},
       .secret_hash = std::string(64, 'd')},
      {.name = "", .kind = TokenKind::kAdmin, .secret_hash = std::string(64, 'd')},
      {.name = "a", .kind = TokenKind::kAdmin, .secret_hash = "not-a-hash"},
      {.name = "a", .kind = TokenKind::kAdmin, .secret_hash = std::string(64, 'D')},
  };
  for (const TokenSpec& spec : bad) {
    EXPECT_EQ(store->CreateToken(spec).status().code(), StatusCode::kInvalidArgument) << spec.name;
  }

  EXO_ASSERT_OK(store->RevokeToken(device->id));
  EXO_ASSERT_OK(store->RevokeToken(device->id));  // No-op.
  EXPECT_EQ(store->RevokeToken(999).code(), StatusCode::kNotFound);
  StatusOr<std::vector<TokenRecord>> tokens = store->ListTokens();
  EXO_ASSERT_OK(tokens);
  ASSERT_EQ(tokens->size(), 2u);
  EXPECT_TRUE(tokens->at(0).revoked_at_s);
  EXPECT_FALSE(tokens->at(1).revoked_at_s);
  // Create and one revoke are audited (the no-op is not); no secret or hash is.
  StatusOr<std::vector<AuditEntry>> audit = store->ListAudit(std::nullopt, 10);
  EXO_ASSERT_OK(audit);
  ASSERT_EQ(audit->size(), 3u);
  EXPECT_EQ(audit->at(0).action, "token.revoke");
  for (const AuditEntry& e : *audit) EXPECT_EQ(e.details_json.find("aaaa"), std::string::npos);
}

TEST_F(SqliteMapStoreTest, PatientProfileIsSetPerHomeReplacedAndAudited) {
  auto store = Open();
  auto session = store->BeginSession("flat", {});
  EXO_ASSERT_OK(session);
  const int64_t map_id = store->FindMap("flat")->id;
  EXPECT_EQ(store->GetPatientProfile(map_id).status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(
      store
          ->SetPatientProfile(
              map_id, {.stride_m = 0.3, .step_height_m = 0.12, .updated_by = "clinician:2:dr-lee"})
          .ok());
  ASSERT_TRUE(
      store
          ->SetPatientProfile(
              map_id, {.stride_m = 0.25, .step_height_m = 0.1, .updated_by = "clinician:2:dr-lee"})
          .ok());
  StatusOr<PatientProfile> profile = store->GetPatientProfile(map_id);
  EXO_ASSERT_OK(profile);
  EXPECT_DOUBLE_EQ(profile->stride_m, 0.25);
  EXPECT_DOUBLE_EQ(profile->step_height_m, 0.1);
  EXPECT_EQ(profile->updated_by, "clinician:2:dr-lee");
  EXPECT_GT(profile->updated_at_s, 1.7e9);
  EXPECT_EQ(CountRows("patient_profiles"), 1);
  // Out of range, NaN, nobody, no such map: refused, the stored profile unchanged.
  for (const PatientProfile& bad : std::vector<PatientProfile>{
           {.stride_m = 0.0, .step_height_m = 0.1, .updated_by = "x"},
           {.stride_m = 0.2, .step_height_m = 0.6, .updated_by = "x"},
           {.stride_m = std::nan(""), .step_height_m = 0.1, .updated_by = "x"},
           {.stride_m = 0.2, .step_height_m = 0.1, .updated_by = ""}}) {
    EXPECT_EQ(store->SetPatientProfile(map_id, bad).code(), StatusCode::kInvalidArgument);
  }
  EXPECT_EQ(store->SetPatientProfile(map_id + 7, {.updated_by = "x"}).code(),
            StatusCode::kNotFound);
  EXPECT_DOUBLE_EQ(store->GetPatientProfile(map_id)->step_height_m, 0.1);
  auto audit = store->ListAudit(map_id, 10);
  EXO_ASSERT_OK(audit);
  EXPECT_EQ(std::count_if(audit->begin(), audit->end(),
                          [](const AuditEntry& e) { return e.action == "profile.set"; }),
            2);
}

}  // namespace
}  // namespace exo::storage
