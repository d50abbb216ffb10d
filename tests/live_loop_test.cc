// The live loop (pipeline/live/live_loop.h) on a simulated walk with the default rig: at --rate
// max it makes the batch mapper's map (same poses, keyframes and room terrain); in real time a
// slow stage drops by its rule and counts it instead of stalling the pose path; a stream that
// stops mid-walk ends cleanly; and a session streamed to a real server through HttpMapSink
// loses nothing while the server is away.
#include "pipeline/live/live_loop.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "clients/device/device_client.h"
#include "core/status_testing.h"
#include "pipeline/live/sensor_source.h"
#include "pipeline/odometry/odometry.h"
#include "pipeline/offline_mapper.h"
#include "pipeline/place/relocaliser.h"
#include "pipeline/place/vocabulary.h"
#include "server/auth.h"
#include "server/map_server.h"
#include "server/relocalisation_index.h"
#include "sim/sequence_writer.h"
#include "storage/map_store.h"

namespace exo::pipeline::live {
namespace {

namespace fs = std::filesystem;

// Odometry on the front stereo pair and one RGB-D camera; the second RGB-D camera is not
// tracked, so its depth reaches the terrain at interpolated poses.
const std::vector<std::string> kCameras = {"cam0", "cam1", "rgbd_d435i"};
// The RGB-D + IMU rig, the cheapest to keep up with real time.
const std::vector<std::string> kRgbdOnly = {"rgbd_d435i"};

// "Real time" in these tests: under the sanitizers the loop runs several times slower, so the
// recording is replayed at a quarter of its speed there, and every delay the tests add is
// stretched alike; bounds in sensor time stay as they are.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr double kRealTime = 0.25;
#else
constexpr double kRealTime = 1.0;
#endif
std::chrono::milliseconds Stretched(int ms) {
  return std::chrono::milliseconds(static_cast<int>(ms / kRealTime));
}

class LiveLoopTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() /
                        ("exo_live_loop_test_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    sim::SimOptions options;
    options.scene = "flat-small";
    options.duration_s = 5.0;
    options.point_cloud = false;
    options.out_dir = (*dir_ / "seq").string();
    EXO_ASSERT_OK(sim::SimulateSequence(options));
    auto sequence = OpenSequence(options.out_dir);
    EXO_ASSERT_OK(sequence);
    sequence_ = new Sequence(*std::move(sequence));
    auto vocabulary = place::Vocabulary::Load(place::DefaultVocabularyPath());
    EXO_ASSERT_OK(vocabulary);
    vocabulary_ = new std::shared_ptr<const place::Vocabulary>(
        std::make_shared<const place::Vocabulary>(*std::move(vocabulary)));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete sequence_;
    delete vocabulary_;
  }

  void SetUp() override {
    const std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    auto store = storage::OpenSqliteMapStore((*dir_ / (name + ".db")).string());
    EXO_ASSERT_OK(store);
    store_ = *std::move(store);
  }

  // The mapper as `exosense map` sets it up for an odometry with the IMU.
  static OfflineMapperOptions Mapper() {
    OfflineMapperOptions options;
    options.vocabulary = *vocabulary_;
    options.keyframes.up_world = Eigen::Vector3d::UnitZ();
    options.keyframes_per_chunk = 4;
    return options;
  }

  static LiveLoopOptions Live(const std::vector<std::string>& cameras) {
    LiveLoopOptions options;
    options.odometry.cameras = cameras;
    options.mapper = Mapper();
    options.status_period_s = 0.2;
    return options;
  }

  StatusOr<LiveResult> RunAt(double rate, const LiveLoopOptions& options,
                             const std::string& map = "live", core::MapSink* sink = nullptr,
                             const std::string& stop_stream = {}, double stop_at_s = 0) {
    ReplayOptions replay;
    replay.rate = rate;
    replay.stop_stream = stop_stream;
    replay.stop_stream_at_s = stop_at_s;
    EXO_ASSIGN_OR_RETURN(std::unique_ptr<SensorSource> source,
                         CreateReplaySource(*sequence_, replay));
    return RunLive(*source, map, options, sink != nullptr ? sink : store_.get());
  }

  static size_t Dropped(const LiveResult& r) {
    size_t dropped = 0;
    for (const StreamCounts& s : r.streams) dropped += s.dropped;
    return dropped;
  }

  static double LargestGap(const core::Trajectory& trajectory) {
    double gap = 0;
    for (size_t i = 1; i < trajectory.size(); ++i) {
      gap = std::max(gap, trajectory[i].timestamp_s - trajectory[i - 1].timestamp_s);
    }
    return gap;
  }

  static double EndOfRecording() {
    double end = 0;
    for (const SensorStream& s : sequence_->streams) {
      if (!s.frames.empty()) end = std::max(end, s.frames.back().timestamp_s);
    }
    return end;
  }

  static fs::path* dir_;
  static Sequence* sequence_;
  static std::shared_ptr<const place::Vocabulary>* vocabulary_;
  std::unique_ptr<storage::MapStore> store_;
};

fs::path* LiveLoopTest::dir_ = nullptr;
Sequence* LiveLoopTest::sequence_ = nullptr;
std::shared_ptr<const place::Vocabulary>* LiveLoopTest::vocabulary_ = nullptr;

TEST_F(LiveLoopTest, AtMaxRateItMakesTheBatchMap) {
  OdometryOptions odometry;
  odometry.cameras = kCameras;
  StatusOr<OdometryResult> estimated = RunOdometry(*sequence_, odometry);
  EXO_ASSERT_OK(estimated);
  OfflineMapperOptions batch_options = Mapper();
  batch_options.poses = estimated->trajectory;
  batch_options.pose_source = "odometry";
  StatusOr<OfflineMapResult> batch = MapSequence(*sequence_, "batch", batch_options, store_.get());
  EXO_ASSERT_OK(batch);

  StatusOr<LiveResult> live = RunAt(0.0, Live(kCameras));
  EXO_ASSERT_OK(live);

  // One state per trigger (cam0, 20 Hz; the 15 Hz RGB-D frames attached), and one per RGB-D
  // frame after the last trigger.
  const auto& triggers = sequence_->Find("cam0")->frames;
  size_t after_last_trigger = 0;
  for (const FrameRecord& f : sequence_->Find("rgbd_d435i")->frames) {
    after_last_trigger += f.timestamp_s > triggers.back().timestamp_s ? 1 : 0;
  }
  EXPECT_EQ(estimated->states.size(), triggers.size() + after_last_trigger);
  EXPECT_EQ(live->frame_sets, estimated->states.size());
  // Paced: nothing is dropped, every frame set is the batch odometry's, pose for pose.
  EXPECT_EQ(Dropped(*live), 0u);
  EXPECT_EQ(live->depth_dropped, 0u);
  EXPECT_EQ(live->keyframes_deferred, 0u);
  ASSERT_EQ(live->trajectory.size(), estimated->trajectory.size());
  for (size_t i = 0; i < live->trajectory.size(); ++i) {
    ASSERT_EQ(live->trajectory[i].timestamp_s, estimated->trajectory[i].timestamp_s);
    ASSERT_LT((live->trajectory[i].T_world_body.translation() -
               estimated->trajectory[i].T_world_body.translation())
                  .norm(),
              1e-9)
        << "frame set " << i;
  }
  EXPECT_GT(batch->keyframe_frames.size(), 5u);
  EXPECT_EQ(live->map.keyframe_frames, batch->keyframe_frames);
  EXPECT_EQ(live->map.rooms, batch->rooms);
  // The batch mapper integrates depth up to its last keyframe; the live loop goes on to the end
  // of the walk for the terrain window: it has exactly the depth frames after that keyframe more.
  const double last_keyframe_t =
      sequence_->Find("rgbd_d435i")->frames[batch->keyframe_frames.back()].timestamp_s;
  size_t after_last_keyframe = 0;
  for (const char* name : {"rgbd_d435i", "rgbd_d455"}) {
    for (const FrameRecord& f : sequence_->Find(name)->frames) {
      after_last_keyframe += f.timestamp_s > last_keyframe_t ? 1 : 0;
    }
  }
  EXPECT_EQ(live->map.terrain.frames, batch->terrain.frames + after_last_keyframe);
  EXPECT_EQ(live->map.loops.accepted, batch->loops.accepted);

  // The stored versions agree: keyframe poses, and every room's fused terrain cell for cell.
  const int64_t live_map = store_->FindMap("live")->id, batch_map = store_->FindMap("batch")->id;
  auto live_kfs = store_->ListKeyframes(live_map, std::nullopt);
  auto batch_kfs = store_->ListKeyframes(batch_map, std::nullopt);
  ASSERT_TRUE(live_kfs.ok() && batch_kfs.ok());
  ASSERT_EQ(live_kfs->size(), batch_kfs->size());
  for (size_t k = 0; k < live_kfs->size(); ++k) {
    EXPECT_LT(
        ((*live_kfs)[k].T_world_body.translation() - (*batch_kfs)[k].T_world_body.translation())
            .norm(),
        1e-9);
    EXPECT_TRUE((*live_kfs)[k].has_submap);
  }
  auto live_rooms = store_->ListRooms(live_map, std::nullopt);
  auto batch_rooms = store_->ListRooms(batch_map, std::nullopt);
  ASSERT_TRUE(live_rooms.ok() && batch_rooms.ok());
  ASSERT_EQ(live_rooms->size(), batch_rooms->size());
  for (size_t r = 0; r < live_rooms->size(); ++r) {
    auto a = store_->GetRoomTerrain(live_map, std::nullopt, (*live_rooms)[r].room_id);
    auto b = store_->GetRoomTerrain(batch_map, std::nullopt, (*batch_rooms)[r].room_id);
    ASSERT_EQ(a.ok(), b.ok());
    if (!a.ok()) continue;
    const auto& ea = a->layer("elevation");
    const auto& eb = b->layer("elevation");
    ASSERT_EQ(ea.size(), eb.size());
    for (int i = 0; i < ea.size(); ++i) {
      const float x = ea.data()[i], y = eb.data()[i];
      ASSERT_TRUE((std::isnan(x) && std::isnan(y)) || x == y) << "room " << r << " cell " << i;
    }
  }
}

// The two RGB-D cameras trigger together: their frames of one time are one frame set, however
// their threads interleave (a stream waiting for room once looked delivered to the odometry).
TEST_F(LiveLoopTest, FramesOfOneTimeFromTwoStreamsAreOneFrameSet) {
  StatusOr<LiveResult> live = RunAt(0.0, Live({"rgbd_d435i", "rgbd_d455"}));
  EXO_ASSERT_OK(live);
  std::set<double> times;
  for (const char* name : {"rgbd_d435i", "rgbd_d455"}) {
    for (const FrameRecord& f : sequence_->Find(name)->frames) times.insert(f.timestamp_s);
  }
  EXPECT_EQ(live->frame_sets, times.size());
  for (size_t i = 1; i < live->trajectory.size(); ++i) {
    ASSERT_LT(live->trajectory[i - 1].timestamp_s, live->trajectory[i].timestamp_s) << i;
  }
}

TEST_F(LiveLoopTest, InRealTimeASlowTerrainStageDropsDepthNotPoses) {
  LiveLoopOptions options = Live(kRgbdOnly);
  options.stage_hook = [](const char* stage) {
    if (std::string(stage) == "terrain") {
      std::this_thread::sleep_for(Stretched(120));
    }
  };
  StatusOr<LiveResult> live = RunAt(kRealTime, options);
  EXO_ASSERT_OK(live);
  // Two 15 Hz depth streams into a stage that takes 120 ms a frame: most depth is dropped...
  EXPECT_GT(live->depth_dropped, live->map.terrain.frames);
  // ... but no keyframe loses its submap (markers are never dropped) ...
  auto keyframes = store_->ListKeyframes(store_->FindMap("live")->id, std::nullopt);
  EXO_ASSERT_OK(keyframes);
  EXPECT_GT(keyframes->size(), 3u);
  for (const storage::KeyframeRecord& k : *keyframes) EXPECT_TRUE(k.has_submap) << k.seq;
  // ... and the pose path went on: poses up to the end of the walk, without a gap.
  ASSERT_FALSE(live->trajectory.empty());
  EXPECT_GT(live->trajectory.back().timestamp_s, EndOfRecording() - 0.5);
  EXPECT_LT(LargestGap(live->trajectory), 0.5);
}

TEST_F(LiveLoopTest, InRealTimeASlowOdometryDropsOldFramesAndStaysCurrent) {
  LiveLoopOptions options = Live(kRgbdOnly);
  options.stage_hook = [](const char* stage) {
    if (std::string(stage) == "odometry") {
      std::this_thread::sleep_for(Stretched(250));
    }
  };
  StatusOr<LiveResult> live = RunAt(kRealTime, options);
  EXO_ASSERT_OK(live);
  // 250 ms a frame set against 15 Hz frames: the queue keeps the newest, the oldest go.
  EXPECT_GT(Dropped(*live), 10u);
  EXPECT_LT(live->frame_sets, 30u);
  // Staying current: the last pose is of the walk's last moments, not seconds behind.
  ASSERT_FALSE(live->trajectory.empty());
  EXPECT_GT(live->trajectory.back().timestamp_s, EndOfRecording() - 1.0);
  EXPECT_GT(live->map.version_id, 0);
}

TEST_F(LiveLoopTest, AnImuThatStopsMidWalkEndsItsStreamAndTheWalkGoesOn) {
  StatusOr<LiveResult> live = RunAt(0.0, Live(kRgbdOnly), "live", nullptr, "imu0", 2.0);
  EXO_ASSERT_OK(live);
  // Without the IMU the frame sets after 2 s are degraded, not lost, and the session commits.
  EXPECT_GT(live->degraded, 0u);
  ASSERT_FALSE(live->trajectory.empty());
  EXPECT_GT(live->trajectory.back().timestamp_s, EndOfRecording() - 0.2);
  EXPECT_GT(live->map.version_id, 0);
  for (const StreamCounts& s : live->streams) {
    if (s.name == "imu0") {
      EXPECT_LT(s.delivered, sequence_->Find("imu0")->imu.size());
    }
  }
}

TEST_F(LiveLoopTest, StreamsToAServerThatGoesAwayMidWalkAndLosesNothing) {
  const std::string token = server::GenerateToken();
  ASSERT_TRUE(store_
                  ->CreateToken({.name = "unit",
                                 .kind = storage::TokenKind::kDevice,
                                 .map_names = {"home"},
                                 .secret_hash = server::HashToken(token)})
                  .ok());
  std::unique_ptr<server::MapServer> server;
  int port = 0;
  auto start_server = [&] {
    server::ServerOptions options;
    options.port = port;
    options.keep_alive_timeout_s = 1;
    server = std::make_unique<server::MapServer>(store_.get(), options);
    EXO_ASSERT_OK(server->Start());
    port = server->port();
  };
  start_server();
  client::DeviceClientOptions client_options;
  client_options.server = "http://127.0.0.1:" + std::to_string(port);
  client_options.token = token;
  client_options.max_attempts = 2;
  client_options.backoff_initial_s = 0.01;
  client_options.backoff_max_s = 0.02;
  client_options.connect_timeout_s = 0.5;
  auto client = client::DeviceClient::Create(client_options);
  EXO_ASSERT_OK(client);
  client::HttpMapSink sink(client->get(), (*dir_ / "queue").string());

  LiveLoopOptions options = Live(kRgbdOnly);
  options.mapper.keyframes_per_chunk = 2;
  options.mapper.commit_graph_edges = false;  // The server's upload takes poses and rooms.
  // The server is away from 1.5 s to 3.5 s of the 5 s walk.
  std::thread outage([&] {
    std::this_thread::sleep_for(Stretched(1500));
    server.reset();
    std::this_thread::sleep_for(Stretched(2000));
    start_server();
  });
  StatusOr<LiveResult> live = RunAt(kRealTime, options, "home", &sink);
  outage.join();
  EXO_ASSERT_OK(live);
  EXPECT_GT(client->get()->retries(), 0);  // The outage was seen.
  EXPECT_EQ(sink.queued(live->map.session_id), 0u);
  // The pose stream had no gap while the server was away.
  EXPECT_LT(LargestGap(live->trajectory), 0.5);
  // Every keyframe landed, in order, in the committed version.
  auto keyframes = store_->ListKeyframes(store_->FindMap("home")->id, live->map.version_id);
  EXO_ASSERT_OK(keyframes);
  ASSERT_EQ(keyframes->size(), live->map.keyframe_frames.size());
  for (size_t k = 0; k < keyframes->size(); ++k) {
    EXPECT_EQ((*keyframes)[k].seq, static_cast<int32_t>(k));
    EXPECT_TRUE((*keyframes)[k].has_submap);
  }
}

// Localisation mode against a prior map of the same home made from the ground truth: fixes are
// fused while walking, and a slow relocaliser never holds the pose path.
class LiveLocalisationTest : public LiveLoopTest {
 protected:
  void SetUp() override {
    LiveLoopTest::SetUp();
    OfflineMapperOptions prior = Mapper();
    prior.terrain = false;
    EXO_ASSERT_OK(MapSequence(*sequence_, "prior", prior, store_.get()));
    auto relocaliser = server::LoadRelocaliser(store_.get(), store_->FindMap("prior")->id,
                                               std::nullopt, *vocabulary_, {});
    EXO_ASSERT_OK(relocaliser);
    relocaliser_ = *std::move(relocaliser);
  }

  RelocaliseFn Relocalise(std::chrono::milliseconds delay = {}) {
    return [this, delay](const core::RgbdFrame& frame,
                         const core::SE3& T_body_camera) -> StatusOr<std::optional<core::SE3>> {
      std::this_thread::sleep_for(delay);
      place::RelocalisationQuery query;
      query.color = &frame.color;
      query.depth = &frame.depth;
      query.depth_scale_m = frame.depth_scale_m;
      query.intrinsics = frame.intrinsics;
      EXO_ASSIGN_OR_RETURN(place::RelocalisationResult r, relocaliser_->Localise(query));
      if (!r.localised) return std::optional<core::SE3>();
      return std::optional<core::SE3>(r.T_world_camera * T_body_camera.Inverse());
    };
  }

  std::unique_ptr<place::Relocaliser> relocaliser_;
};

TEST_F(LiveLocalisationTest, FixesAreFusedWhileWalking) {
  LiveLoopOptions options = Live(kRgbdOnly);
  options.relocalise = Relocalise();
  StatusOr<LiveResult> live = RunAt(0.0, options);
  EXO_ASSERT_OK(live);
  const LocalisationCounts& l = live->localisation;
  EXPECT_EQ(l.queries, live->map.keyframe_frames.size());
  EXPECT_GE(l.accepted, l.queries / 2);
  ASSERT_FALSE(l.map_poses.empty());
  // The prior map's frame is the ground truth's: the fused poses are the 5 cm from it
  // (RMSE), and no accepted fix is wrong (> 25 cm).
  double sq = 0.0;
  for (const core::StampedPose& p : l.map_poses) {
    StatusOr<core::SE3> gt = core::InterpolatePose(sequence_->groundtruth, p.timestamp_s);
    EXO_ASSERT_OK(gt);
    sq += (gt->translation() - p.T_world_body.translation()).squaredNorm();
  }
  EXPECT_LT(std::sqrt(sq / l.map_poses.size()), 0.05);
  for (const core::StampedPose& fix : l.fixes) {
    StatusOr<core::SE3> gt = core::InterpolatePose(sequence_->groundtruth, fix.timestamp_s);
    EXO_ASSERT_OK(gt);
    EXPECT_LT((gt->translation() - fix.T_world_body.translation()).norm(), 0.25);
  }
}

TEST_F(LiveLocalisationTest, ASlowRelocaliserNeverHoldsThePosePath) {
  LiveLoopOptions options = Live(kRgbdOnly);
  options.relocalise = Relocalise(Stretched(700));
  StatusOr<LiveResult> live = RunAt(kRealTime, options);
  EXO_ASSERT_OK(live);
  // Keyframes come faster than 700 ms answers: waiting queries are replaced by newer ones ...
  EXPECT_GT(live->localisation.replaced, 0u);
  EXPECT_LT(live->localisation.queries, live->map.keyframe_frames.size());
  // ... and the poses went on meanwhile, to the end of the walk.
  EXPECT_LT(LargestGap(live->trajectory), 0.5);
  EXPECT_GT(live->trajectory.back().timestamp_s, EndOfRecording() - 0.5);
}

}  // namespace
}  // namespace exo::pipeline::live
