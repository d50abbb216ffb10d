// The device client against a real map server on a real socket, with a real SQLite store: upload,
// idempotent resend, a server restart mid-session, the offline queue, and what it refuses.
#include "clients/device/device_client.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "server/auth.h"
#include "server/map_server.h"
#include "storage/map_store.h"

namespace exo::client {
namespace {

namespace fs = std::filesystem;

core::KeyframeData Keyframe(int seq) {
  core::KeyframeData kf;
  kf.seq = seq;
  kf.timestamp_s = seq * 0.5;
  kf.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.3 * seq, 0, 0));
  kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240);
  kf.color = {"jpeg", "jpeg-bytes-" + std::to_string(seq), 640, 480};
  return kf;
}

class DeviceClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("exo_device_client_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto store = storage::OpenSqliteMapStore((dir_ / "server.db").string());
    EXO_ASSERT_OK(store);
    store_ = std::move(store).value();
    token_ = server::GenerateToken();
    ASSERT_TRUE(store_
                    ->CreateToken({.name = "unit-03",
                                   .kind = storage::TokenKind::kDevice,
                                   .map_names = {"home"},
                                   .secret_hash = server::HashToken(token_)})
                    .ok());
    StartServer(0);
    DeviceClientOptions options;
    options.server = "http://127.0.0.1:" + std::to_string(port_);
    options.token = token_;
    options.backoff_initial_s = 0.01;
    options.backoff_max_s = 0.02;
    options.max_attempts = 3;
    options.connect_timeout_s = 1.0;
    auto client = DeviceClient::Create(options);
    EXO_ASSERT_OK(client);
    client_ = std::move(client).value();
  }
  void TearDown() override {
    server_.reset();
    store_.reset();
    fs::remove_all(dir_);
  }

  void StartServer(int port) {
    server::ServerOptions options;
    options.port = port;
    options.keep_alive_timeout_s = 1;  // Stop() waits for idle connections to time out.
    server_ = std::make_unique<server::MapServer>(store_.get(), options);
    EXO_ASSERT_OK(server_->Start());
    port_ = server_->port();
  }

  fs::path dir_;
  std::unique_ptr<storage::MapStore> store_;
  std::unique_ptr<server::MapServer> server_;
  std::unique_ptr<DeviceClient> client_;
  std::string token_;
  int port_ = 0;
};

TEST_F(DeviceClientTest, UploadSurvivesResendsARestartAndAnOutageThenCommits) {
  HttpMapSink sink(client_.get(), (dir_ / "queue").string());
  StatusOr<int64_t> session = sink.BeginSession("home", {.device = "unit-03"});
  EXO_ASSERT_OK(session);
  ASSERT_TRUE(
      sink.AppendChunk(*session, {.chunk_id = "kf-0-1", .keyframes = {Keyframe(0), Keyframe(1)}})
          .ok());
  // The same chunk again (a retry whose first answer was lost) changes nothing.
  ASSERT_TRUE(
      sink.AppendChunk(*session, {.chunk_id = "kf-0-1", .keyframes = {Keyframe(0), Keyframe(1)}})
          .ok());
  // The same id with other content is the client's bug, and is refused.
  const Status conflicting =
      sink.AppendChunk(*session, {.chunk_id = "kf-0-1", .keyframes = {Keyframe(7)}});
  EXPECT_FALSE(conflicting.ok());
  EXPECT_NE(conflicting.code(), StatusCode::kUnavailable);

  // The server restarts: the session and its chunks are in the store, and upload goes on.
  server_.reset();
  StartServer(port_);
  StatusOr<api::v1::Session> resumed = client_->GetSession(*session);
  EXO_ASSERT_OK(resumed);
  EXPECT_EQ(resumed->state(), "open");
  ASSERT_EQ(resumed->chunk_ids_size(), 1);
  EXPECT_EQ(resumed->chunk_ids(0), "kf-0-1");
  EXO_ASSERT_OK(sink.AppendChunk(*session, {.chunk_id = "kf-2", .keyframes = {Keyframe(2)}}));

  // The server is gone: chunks go to the offline queue, in order, and commit cannot happen yet.
  server_.reset();
  EXO_ASSERT_OK(sink.AppendChunk(*session, {.chunk_id = "kf-3", .keyframes = {Keyframe(3)}}));
  EXO_ASSERT_OK(sink.AppendChunk(*session, {.chunk_id = "kf-4", .keyframes = {Keyframe(4)}}));
  EXPECT_EQ(sink.queued(*session), 2u);
  EXPECT_GT(client_->retries(), 0);
  EXPECT_EQ(sink.CommitSession(*session, {}).status().code(), StatusCode::kUnavailable);

  // Back: commit sends the queue first, then writes the version with every keyframe.
  StartServer(port_);
  StatusOr<int64_t> version = sink.CommitSession(*session, {.description = "walk"});
  EXO_ASSERT_OK(version);
  EXPECT_EQ(sink.queued(*session), 0u);
  StatusOr<std::vector<storage::KeyframeRecord>> keyframes =
      store_->ListKeyframes(store_->FindMap("home")->id, *version);
  EXO_ASSERT_OK(keyframes);
  ASSERT_EQ(keyframes->size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(keyframes->at(i).seq, i);
  // A second commit (as after a lost answer) reports the same version.
  StatusOr<api::v1::CommitResult> again = client_->Commit(*session, {});
  EXO_ASSERT_OK(again);
  EXPECT_EQ(again->version_id(), *version);
  // Who did it is in the audit log, by token, never the secret.
  StatusOr<std::vector<storage::AuditEntry>> audit = store_->ListAudit(std::nullopt, 50);
  EXO_ASSERT_OK(audit);
  bool commit_audited = false;
  for (const storage::AuditEntry& e : *audit) {
    EXPECT_EQ(e.details_json.find(token_), std::string::npos);
    EXPECT_EQ(e.actor.find(token_), std::string::npos);
    commit_audited |=
        e.action == "api.session.commit" && e.actor.find("unit-03") != std::string::npos;
  }
  EXPECT_TRUE(commit_audited);
}

TEST_F(DeviceClientTest, AQueuedChunkRefusedForGoodIsSetAsideAndDoesNotBlockTheQueue) {
  HttpMapSink sink(client_.get(), (dir_ / "queue").string());
  StatusOr<int64_t> session = sink.BeginSession("home", {});
  EXO_ASSERT_OK(session);
  EXO_ASSERT_OK(sink.AppendChunk(*session, {.chunk_id = "a", .keyframes = {Keyframe(0)}}));
  server_.reset();
  // Queued while the server is away: the same id with other content, which it will refuse.
  EXO_ASSERT_OK(sink.AppendChunk(*session, {.chunk_id = "a", .keyframes = {Keyframe(5)}}));
  ASSERT_EQ(sink.queued(*session), 1u);
  StartServer(port_);
  const Status refused = sink.AppendChunk(*session, {.chunk_id = "b", .keyframes = {Keyframe(1)}});
  EXPECT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find(".rejected"), std::string::npos) << refused.message();
  EXPECT_EQ(sink.queued(*session), 0u);
  // The queue goes on: the next chunk is sent, and commit holds keyframes 0 and 1.
  EXO_ASSERT_OK(sink.AppendChunk(*session, {.chunk_id = "b", .keyframes = {Keyframe(1)}}));
  StatusOr<int64_t> version = sink.CommitSession(*session, {});
  EXO_ASSERT_OK(version);
  EXPECT_EQ(store_->ListKeyframes(store_->FindMap("home")->id, *version)->size(), 2u);
}

TEST_F(DeviceClientTest, RefusalsAreNotRetriedAndNameTheProblem) {
  // Another home than the token's.
  StatusOr<api::v1::Session> other = client_->CreateSession([] {
    api::v1::SessionCreate create;
    create.set_map_name("neighbours-home");
    return create;
  }());
  EXPECT_EQ(other.status().code(), StatusCode::kPermissionDenied);
  EXPECT_NE(other.status().message().find("neighbours-home"), std::string::npos);
  EXPECT_EQ(client_->retries(), 0);
  // A revoked token stops at once.
  auto tokens = store_->ListTokens();
  EXO_ASSERT_OK(tokens);
  EXO_ASSERT_OK(store_->RevokeToken(tokens->front().id));
  EXPECT_EQ(client_->ListMaps().status().code(), StatusCode::kUnauthenticated);
  // Options are checked up front.
  EXPECT_FALSE(DeviceClient::Create({.server = "ftp://x", .token = "t"}).ok());
  EXPECT_FALSE(DeviceClient::Create({.server = "http://x"}).ok());
}

}  // namespace
}  // namespace exo::client
