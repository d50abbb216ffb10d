// Merge jobs end to end (issue 9) on simulated recordings: a second session of the same flat,
// recorded in a frame shifted by a known yaw and translation, is folded into the map (through the
// CLI with --dataset, the library, and the server's job endpoint); a session of another home is
// refused with nothing written; a merge killed half-way leaves no version and reruns.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "core/status_testing.h"
#include "core/trajectory.h"
#include "pipeline/place/vocabulary.h"
#include "server/auth.h"
#include "server/map_server.h"
#include "server/merge_job.h"
#include "storage/map_store.h"
#include "tests/subprocess.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo {
namespace {

namespace fs = std::filesystem;

const std::string kBinary = std::string(EXO_BINARY_DIR) + "/bin/exosense";

// The frame the second session's poses are given in: yaw 40 degrees, (3, -2, 0) m from the map's.
core::SE3 Offset() {
  return core::SE3(
      Eigen::Quaterniond(Eigen::AngleAxisd(40.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ())),
      Eigen::Vector3d(3.0, -2.0, 0.0));
}

class MergeTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("exo_merge_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // a: the flat's living room. b: the same route walked slower, further and with other noise.
    // o: another home (the lab with stairs).
    // m: b's walk after the 1 m x 0.7 m, 40 cm high box by the sofa was moved where both walks
    // see the floor.
    const std::vector<std::vector<std::string>> sims = {
        {"--scene", "flat-small", "--duration", "5", "--out", Path("a")},
        {"--scene", "flat-small", "--duration", "7", "--speed", "0.45", "--seed", "2", "--out",
         Path("b")},
        {"--scene", "lab-stairs", "--duration", "3", "--out", Path("o")},
        {"--scene", "MOVED", "--duration", "7", "--speed", "0.45", "--seed", "2", "--out",
         Path("m")}};
    for (std::vector<std::string> args : sims) {
      if (args[1] == "MOVED") args[1] = MovedScene();  // From a's scene file, so after a.
      args.insert(args.begin(), {kBinary, "sim"});
      args.insert(args.end(), {"--no-point-cloud", "--quiet"});
      ASSERT_EQ(testing::RunCommand(args, Path("sim.log")).exit_code, 0) << Log("sim.log");
    }
    // b's poses in the shifted frame, as an external odometry would give them.
    auto truth = core::ReadTumTrajectory(Path("b") + "/groundtruth.txt");
    EXO_ASSERT_OK(truth);
    core::Trajectory shifted = *truth;
    for (auto& pose : shifted) pose.T_world_body = Offset() * pose.T_world_body;
    EXO_ASSERT_OK(core::WriteTumTrajectory(Path("b_shifted.txt"), shifted));
    ASSERT_EQ(testing::RunCommand({kBinary, "map", "--dataset", Path("a"), "--db", Path("base.db"),
                                   "--map", "flat", "--poses", "groundtruth", "--quiet"},
                                  Path("map.log"))
                  .exit_code,
              0)
        << Log("map.log");
    auto vocabulary = pipeline::place::Vocabulary::Load(pipeline::place::DefaultVocabularyPath());
    EXO_ASSERT_OK(vocabulary);
    vocabulary_ = std::make_shared<const pipeline::place::Vocabulary>(*std::move(vocabulary));
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  static std::string Path(const std::string& name) { return (dir_ / name).string(); }

  // a's scene (flat-small) with its second piece of furniture moved to kMovedBox; returns the
  // scene file.
  static std::string MovedScene() {
    std::ifstream in(Path("a") + "/scene.json");
    nlohmann::json j = nlohmann::json::parse(in);
    j["furniture"][1]["min_xy"] = {kMovedBoxMin.x(), kMovedBoxMin.y()};
    j["furniture"][1]["max_xy"] = {kMovedBoxMax.x(), kMovedBoxMax.y()};
    std::ofstream(Path("moved.json")) << j.dump();
    return Path("moved.json");
  }
  static inline const Eigen::Vector2d kMovedBoxMin{2.4, 0.9}, kMovedBoxMax{3.4, 1.6};
  static std::string Log(const std::string& name) {
    std::ifstream in(Path(name));
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  // A copy of the base store (map "flat", session 1, version 1) with the recording `dataset`
  // mapped as session 2 (poses from `poses`); returns its path.
  static std::string StoreWith(const std::string& name, const std::string& dataset,
                               const std::string& poses) {
    const std::string db = Path(name);
    fs::copy_file(Path("base.db"), db, fs::copy_options::overwrite_existing);
    EXPECT_EQ(testing::RunCommand({kBinary, "map", "--dataset", Path(dataset), "--db", db, "--map",
                                   "flat", "--poses", poses, "--quiet"},
                                  Path("map.log"))
                  .exit_code,
              0)
        << Log("map.log");
    return db;
  }

  // Runs merge job `job_id` of store `db` in a child process that dies (SIGKILL) once the merge
  // has relocalised, optimised and is re-fusing terrain: the last step before the version is
  // written.
  static void KillMergeHalfWay(const std::string& db, int64_t job_id) {
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      auto store = storage::OpenSqliteMapStore(db);
      if (!store.ok()) ::_exit(3);
      (void)server::RunMergeJob(store->get(), job_id, vocabulary_, {},
                                [](const std::string& stage, double) {
                                  if (stage == "rooms and terrain") ::raise(SIGKILL);
                                });
      ::_exit(4);  // Not reached when the kill happened.
    }
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "status " << status;
  }

  static std::unique_ptr<storage::MapStore> Open(const std::string& db) {
    auto store = storage::OpenSqliteMapStore(db);
    EXO_EXPECT_OK(store);
    return store.ok() ? std::move(store).value() : nullptr;
  }

  static fs::path dir_;
  static std::shared_ptr<const pipeline::place::Vocabulary> vocabulary_;
};

fs::path MergeTest::dir_;
std::shared_ptr<const pipeline::place::Vocabulary> MergeTest::vocabulary_;

TEST_F(MergeTest, ShiftedSessionOfTheSameHomeIsAlignedAndFolded) {
  const std::string db = Path("cli.db");
  fs::copy_file(Path("base.db"), db, fs::copy_options::overwrite_existing);
  const testing::CommandResult merged =
      testing::RunCommand({kBinary, "merge", "--db", db, "--map", "flat", "--dataset", Path("b"),
                           "--poses", Path("b_shifted.txt"), "--json", "--quiet"},
                          Path("merge.log"));
  ASSERT_EQ(merged.exit_code, 0) << merged.out << Log("merge.log");
  const nlohmann::json job = nlohmann::json::parse(merged.out);
  ASSERT_EQ(job["state"], "succeeded") << job.dump(2);
  const nlohmann::json& r = job["result"];
  // The new version's parents: the base (1) and the version b's commit wrote (2).
  EXPECT_EQ(r["parents"], nlohmann::json::array({1, 2}));
  const int64_t version = job["version_id"].get<int64_t>();
  EXPECT_EQ(version, 3);

  // The alignment found (from the fixes alone, before the joint graph) is the inverse of the
  // shift to 1 degree, and it misplaces no position of b's walk by more than 3 cm (measured:
  // 0.33 degrees, 1.4 cm; the graph then brings the ATE to 2 mm, below).
  const nlohmann::json& t = r["consensus"]["T_base_incoming"];
  const core::SE3 found(Eigen::Quaterniond(t[6], t[3], t[4], t[5]),
                        Eigen::Vector3d(t[0], t[1], t[2]));
  const core::SE3 error = found * Offset();
  EXPECT_LT(core::RotationAngle(error.rotation()) * 180.0 / M_PI, 1.0);
  auto truth = core::ReadTumTrajectory(Path("b") + "/groundtruth.txt");
  EXO_ASSERT_OK(truth);
  double worst = 0.0;
  for (const auto& pose : *truth) {
    const Eigen::Vector3d p = pose.T_world_body.translation();
    worst = std::max(worst, (error * p - p).norm());
  }
  EXPECT_LT(worst, 0.03);
  EXPECT_GE(r["consensus"]["fixes"].get<int>(), 5);

  auto store = Open(db);
  ASSERT_NE(store, nullptr);
  // Every keyframe of b, kept or absorbed, lies within the issue's 3 cm ATE of the truth in the
  // map frame (measured: 2.0 mm RMSE).
  auto poses = server::SessionPosesInVersion(store.get(), 1, version, 2);
  EXO_ASSERT_OK(poses);
  double sum2 = 0.0;
  size_t absorbed = 0;
  for (const server::SessionKeyframePose& p : *poses) {
    auto expected = core::InterpolatePose(*truth, p.timestamp_s);
    EXO_ASSERT_OK(expected);
    sum2 += (p.T_world_body.translation() - expected->translation()).squaredNorm();
    absorbed += p.absorbed ? 1 : 0;
  }
  EXPECT_LT(std::sqrt(sum2 / poses->size()), 0.03);
  std::cout << "alignment: " << core::RotationAngle(error.rotation()) * 180.0 / M_PI << " deg, "
            << worst << " m at most on the walk; ATE RMSE " << std::sqrt(sum2 / poses->size())
            << " m\n";
  EXPECT_EQ(poses->size(), r["incoming_keyframes"].get<size_t>());
  EXPECT_EQ(absorbed, r["keyframes_absorbed"].get<size_t>());

  // Bounded growth: b walks a's route and 0.6 m beyond, so most of its keyframes are absorbed
  // and the version grows only by those beyond.
  EXPECT_GT(absorbed, poses->size() / 2);
  EXPECT_GT(r["keyframes_kept"].get<int>(), 0);
  auto base = store->GetVersion(1, 1);
  auto merged_version = store->GetVersion(1, version);
  ASSERT_TRUE(base.ok() && merged_version.ok());
  EXPECT_EQ(merged_version->keyframe_count, base->keyframe_count + r["keyframes_kept"].get<int>());
  EXPECT_EQ(merged_version->parent_ids, (std::vector<int64_t>{1, 2}));
  // Same physical room: matched, not added; its terrain re-fused.
  EXPECT_EQ(r["rooms_added"], 0);
  EXPECT_EQ(merged_version->room_count, base->room_count);
  EXPECT_TRUE(r["terrain_changes"].empty()) << r["terrain_changes"].dump();  // Nothing moved.
  // Every kept keyframe of b is joined to the graph.
  auto edges = store->ListEdges(1, version);
  EXO_ASSERT_OK(edges);
  size_t inter_session = 0;
  for (const storage::EdgeRecord& e : *edges) {
    inter_session += e.edge.kind == core::EdgeKind::kInterSession ? 1 : 0;
  }
  EXPECT_GT(inter_session, 0u);
  for (const server::SessionKeyframePose& p : *poses) {
    if (p.absorbed) continue;
    const bool joined =
        std::any_of(edges->begin(), edges->end(), [&](const storage::EdgeRecord& e) {
          return e.edge.from == p.keyframe || e.edge.to == p.keyframe;
        });
    EXPECT_TRUE(joined) << "keyframe " << p.keyframe.seq << " has no edge";
  }
  auto check = store->Check(storage::CheckLevel::kQuick);
  EXO_ASSERT_OK(check);
  EXPECT_TRUE(check->ok());

  // The same merge again is the version already written, not another one.
  server::MergeSpec spec{.map_id = 1, .session_id = 2};
  auto again = server::RunMerge(store.get(), spec, vocabulary_, {}, {});
  EXO_ASSERT_OK(again);
  EXPECT_TRUE(again->reused);
  EXPECT_EQ(again->version_id, version);
  EXPECT_EQ(store->ListVersions(1)->size(), 3u);
}

TEST_F(MergeTest, MovedFurnitureFollowsTheNewestSessionAndIsRecorded) {
  const std::string db = StoreWith("moved.db", "m", "groundtruth");
  auto store = Open(db);
  ASSERT_NE(store, nullptr);
  auto outcome = server::RunMerge(store.get(), {.map_id = 1, .session_id = 2}, vocabulary_, {}, {});
  EXO_ASSERT_OK(outcome);
  // One change: the box's new place, 40 cm higher than the floor the base saw there (measured:
  // 155 cells, 0.403 m, on the box's side nearest the walk: only there did both walks see a level
  // surface). The box's old place was seen by neither walk.
  auto version = store->GetVersion(1, outcome->version_id);
  EXO_ASSERT_OK(version);
  const nlohmann::json changes =
      nlohmann::json::parse(version->parameters_json)["merge"]["terrain_changes"];
  ASSERT_EQ(changes.size(), 1u) << changes.dump();
  const nlohmann::json& change = changes[0];
  EXPECT_NEAR(change["max_abs_change_m"].get<double>(), 0.4, 0.03);
  EXPECT_GE(change["cells"].get<int>(), 25);
  const Eigen::Vector2d lo(change["min_xy"][0], change["min_xy"][1]);
  const Eigen::Vector2d hi(change["max_xy"][0], change["max_xy"][1]);
  EXPECT_TRUE((lo.array() >= kMovedBoxMin.array() - 0.03).all()) << lo.transpose();
  EXPECT_TRUE((hi.array() <= kMovedBoxMax.array() + 0.03).all()) << hi.transpose();
  // The merged room has the box there; the base has floor.
  const int32_t room = change["room_id"].get<int32_t>();
  const Eigen::Vector2d centre = 0.5 * (lo + hi);
  auto merged = store->GetRoomTerrain(1, outcome->version_id, room);
  auto base = store->GetRoomTerrain(1, 1, room);
  ASSERT_TRUE(merged.ok() && base.ok());
  EXPECT_NEAR(merged->ValueAt("elevation", centre), 0.4, 0.03);
  EXPECT_NEAR(base->ValueAt("elevation", centre), 0.0, 0.03);
}

TEST_F(MergeTest, SessionOfAnotherHomeIsRefusedAndNothingIsWritten) {
  const std::string db = StoreWith("other.db", "o", "groundtruth");
  auto store = Open(db);
  ASSERT_NE(store, nullptr);
  const size_t versions = store->ListVersions(1)->size();
  // The foreign recording is stored, pending: the home's map served is still the base alone.
  auto pending = store->ListVersions(1)->back();
  EXPECT_TRUE(pending.pending());
  EXPECT_EQ(pending.session_id, 2);
  auto served = store->GetVersion(1, std::nullopt);
  EXO_ASSERT_OK(served);
  EXPECT_EQ(served->id, 1);
  const int32_t served_keyframes = served->keyframe_count;
  EXPECT_EQ(store->FindMap("flat")->latest_version_id, 1);
  auto job_id = store->CreateJob(1, "merge", server::MergeSpecJson({.map_id = 1, .session_id = 2}));
  EXO_ASSERT_OK(job_id);
  auto job = server::RunMergeJob(store.get(), *job_id, vocabulary_, {});
  EXO_ASSERT_OK(job);
  EXPECT_EQ(job->state, storage::JobState::kFailed);
  EXPECT_NE(job->error.find("too few verified matches"), std::string::npos) << job->error;
  EXPECT_FALSE(job->result_version_id.has_value());
  EXPECT_EQ(store->ListVersions(1)->size(), versions);
  // Refused: what is served is exactly as it was.
  EXPECT_EQ(store->GetVersion(1, std::nullopt)->id, 1);
  EXPECT_EQ(store->ListKeyframes(1, std::nullopt)->size(), static_cast<size_t>(served_keyframes));
  // The figures of the refusal are kept with the job.
  const nlohmann::json result = nlohmann::json::parse(job->result_json);
  EXPECT_EQ(result["incoming_keyframes"].get<int>(), store->GetSession(2)->keyframe_count);
}

TEST_F(MergeTest, MergeKilledHalfWayLeavesNoVersionAndReruns) {
  const std::string db = StoreWith("crash.db", "b", Path("b_shifted.txt"));
  const std::string spec = server::MergeSpecJson({.map_id = 1, .session_id = 2});
  int64_t first_job = 0;
  {
    auto store = Open(db);
    ASSERT_NE(store, nullptr);
    first_job = *store->CreateJob(1, "merge", spec);
  }
  KillMergeHalfWay(db, first_job);
  if (HasFatalFailure()) return;

  auto store = Open(db);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->ListVersions(1)->size(), 2u);  // Base and b's commit: no merge version.
  EXPECT_EQ(store->GetJob(first_job)->state, storage::JobState::kRunning);  // Left by the crash.
  auto check = store->Check(storage::CheckLevel::kQuick);
  EXO_ASSERT_OK(check);
  EXPECT_TRUE(check->ok());
  // The rerun writes the version and marks the dead job interrupted.
  const int64_t rerun = *store->CreateJob(1, "merge", spec);
  auto job = server::RunMergeJob(store.get(), rerun, vocabulary_, {}, {}, /*stale_after_s=*/0.0);
  EXO_ASSERT_OK(job);
  EXPECT_EQ(job->state, storage::JobState::kSucceeded) << job->error;
  EXPECT_EQ(store->ListVersions(1)->size(), 3u);
  auto dead = store->GetJob(first_job);
  EXPECT_EQ(dead->state, storage::JobState::kFailed);
  EXPECT_NE(dead->error.find("interrupted"), std::string::npos) << dead->error;
}

TEST_F(MergeTest, ServerRunsMergeJobsForAdmins) {
  const std::string db = StoreWith("server.db", "b", Path("b_shifted.txt"));
  auto store = Open(db);
  ASSERT_NE(store, nullptr);
  const std::string admin = server::GenerateToken();
  ASSERT_TRUE(store
                  ->CreateToken({.name = "ops",
                                 .kind = storage::TokenKind::kAdmin,
                                 .secret_hash = server::HashToken(admin)})
                  .ok());
  server::ServerOptions options;
  options.port = 0;
  server::MapServer server(store.get(), options);
  EXO_ASSERT_OK(server.Start());
  httplib::Client client("127.0.0.1", server.port());
  client.set_bearer_token_auth(admin.c_str());
  client.set_read_timeout(30, 0);

  // Refused requests name the problem and queue nothing.
  auto both =
      client.Post("/v1/maps/1/merges", R"({"session_id": 2, "version_id": 1})", "application/json");
  ASSERT_TRUE(both);
  EXPECT_EQ(both->status, 400);
  EXPECT_NE(both->body.find("exactly one of session_id and version_id"), std::string::npos);
  auto unknown = client.Post("/v1/maps/1/merges", R"({"session_id": 99})", "application/json");
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 404);
  EXPECT_TRUE(store->ListJobs(1)->empty());

  auto created = client.Post("/v1/maps/1/merges", R"({"session_id": 2})", "application/json");
  ASSERT_TRUE(created);
  ASSERT_EQ(created->status, 202) << created->body;
  const std::string location = created->get_header_value("Location");
  ASSERT_EQ(location.rfind("/v1/jobs/", 0), 0u) << location;
  api::v1::Job job;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  do {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    auto polled = client.Get(location.c_str(), {{"Accept", "application/x-protobuf"}});
    ASSERT_TRUE(polled);
    ASSERT_EQ(polled->status, 200);
    ASSERT_TRUE(job.ParseFromString(polled->body));
  } while ((job.state() == "queued" || job.state() == "running") &&
           std::chrono::steady_clock::now() < deadline);
  ASSERT_EQ(job.state(), "succeeded") << job.error();
  EXPECT_EQ(job.result_version_id(), 3);
  EXPECT_EQ(std::vector<int64_t>(job.merge().parent_ids().begin(), job.merge().parent_ids().end()),
            (std::vector<int64_t>{1, 2}));
  EXPECT_GT(job.merge().consensus_fixes(), 4);
  EXPECT_EQ(job.merge().keyframes_kept() + job.merge().keyframes_absorbed(),
            job.merge().incoming_keyframes());
  auto latest = store->GetVersion(1, std::nullopt);
  EXO_ASSERT_OK(latest);
  EXPECT_EQ(latest->id, 3);
  EXPECT_EQ(latest->kind, "merge");
  auto listed = client.Get("/v1/maps/1/jobs");
  ASSERT_TRUE(listed);
  EXPECT_EQ(listed->status, 200);
  EXPECT_NE(listed->body.find("\"succeeded\""), std::string::npos) << listed->body;
  server.Stop();
}

TEST_F(MergeTest, ServerResumesAMergeLeftRunningByADeadProcess) {
  const std::string db = StoreWith("resume.db", "b", Path("b_shifted.txt"));
  int64_t job_id = 0;
  {
    auto store = Open(db);
    ASSERT_NE(store, nullptr);
    job_id = *store->CreateJob(1, "merge", server::MergeSpecJson({.map_id = 1, .session_id = 2}));
  }
  KillMergeHalfWay(db, job_id);
  if (HasFatalFailure()) return;
  auto store = Open(db);
  ASSERT_NE(store, nullptr);
  ASSERT_EQ(store->GetJob(job_id)->state, storage::JobState::kRunning);
  // The server finds the job with no progress (stale at once here; 120 s by default) and runs it
  // again from the start.
  server::ServerOptions options;
  options.port = 0;
  options.merge_job_stale_after_s = 0.0;
  server::MapServer server(store.get(), options);
  EXO_ASSERT_OK(server.Start());
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  storage::JobRecord job;
  do {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    job = *store->GetJob(job_id);
  } while (job.state == storage::JobState::kRunning && std::chrono::steady_clock::now() < deadline);
  server.Stop();
  EXPECT_EQ(job.state, storage::JobState::kSucceeded) << job.error;
  EXPECT_EQ(job.result_version_id, std::optional<int64_t>(3));
  EXPECT_EQ(store->ListVersions(1)->size(), 3u);
}

}  // namespace
}  // namespace exo
