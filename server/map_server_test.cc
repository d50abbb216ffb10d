#include "server/map_server.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "core/status_testing.h"
#include "server/auth.h"
#include "server/metrics.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo::server {
namespace {

namespace fs = std::filesystem;

class MapServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("exo_server_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto store = storage::OpenSqliteMapStore((dir_ / "map.db").string());
    EXO_ASSERT_OK(store);
    store_ = std::move(store).value();
    auto session = store_->BeginSession("home", {});
    core::KeyframeData kf;
    kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240);
    kf.color = {"jpeg", "not-really-a-jpeg", 640, 480};
    kf.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 2, 3));
    EXO_ASSERT_OK(store_->AppendChunk(*session, {.chunk_id = "c0", .keyframes = {kf}}));
    EXO_ASSERT_OK(store_->CommitSession(*session, {}));
    EXO_ASSERT_OK(store_->BeginSession("empty", {}));

    ServerOptions options;
    options.port = 0;
    server_ = std::make_unique<MapServer>(store_.get(), options);
    EXO_ASSERT_OK(server_->Start());
    admin_token_ = NewToken(storage::TokenKind::kAdmin, {});
    client_ = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
    client_->set_bearer_token_auth(admin_token_.c_str());
  }

  // A new token of `kind` for `homes`, as `exosense token create` makes it.
  std::string NewToken(storage::TokenKind kind, std::vector<std::string> homes) {
    const std::string token = GenerateToken();
    EXPECT_TRUE(store_
                    ->CreateToken({.name = "test",
                                   .kind = kind,
                                   .map_names = std::move(homes),
                                   .secret_hash = HashToken(token)})
                    .ok());
    return token;
  }
  void TearDown() override {
    server_.reset();
    store_.reset();
    fs::remove_all(dir_);
  }

  api::v1::Error ErrorOf(const httplib::Result& result) {
    api::v1::Error error;
    EXO_EXPECT_OK(api::FromJson(result->body, &error)) << result->body;
    return error;
  }

  fs::path dir_;
  std::unique_ptr<storage::MapStore> store_;
  std::unique_ptr<MapServer> server_;
  std::unique_ptr<httplib::Client> client_;
  std::string admin_token_;
};

TEST_F(MapServerTest, NegotiatesJsonAndProtobuf) {
  auto json = client_->Get("/v1/maps/1");
  ASSERT_TRUE(json);
  ASSERT_EQ(json->status, 200);
  api::v1::MapDetail from_json;
  EXO_ASSERT_OK(api::FromJson(json->body, &from_json));
  auto binary = client_->Get("/v1/maps/1", {{"Accept", "application/x-protobuf"}});
  ASSERT_TRUE(binary);
  api::v1::MapDetail from_binary;
  EXO_ASSERT_OK(api::FromBinary(binary->body, &from_binary));
  EXPECT_EQ(from_json.SerializeAsString(), from_binary.SerializeAsString());
  ASSERT_EQ(from_binary.trajectory_size(), 1);
  EXPECT_DOUBLE_EQ(from_binary.trajectory(0).t_world_body().ty(), 2.0);
  EXPECT_EQ(from_binary.summary().name(), "home");
}

TEST_F(MapServerTest, MapWithoutVersionsHasEmptyDetail) {
  auto response = client_->Get("/v1/maps/2");
  ASSERT_TRUE(response);
  ASSERT_EQ(response->status, 200);
  api::v1::MapDetail detail;
  EXO_ASSERT_OK(api::FromJson(response->body, &detail));
  EXPECT_EQ(detail.summary().name(), "empty");
  EXPECT_EQ(detail.keyframes_size(), 0);
  EXPECT_EQ(client_->Get("/v1/maps/2?version=1")->status, 404);
}

TEST_F(MapServerTest, BadInputGetsClearErrors) {
  struct Case {
    std::string path;
    int status;
    std::string mention;
  };
  const std::vector<Case> cases = {
      {"/v1/maps/abc", 400, "map id"},
      {"/v1/maps/99999999999999999999999", 400, "map id"},
      {"/v1/maps/0", 400, "map id"},
      {"/v1/maps/42", 404, "42"},
      {"/v1/maps/1?version=x", 400, "version"},
      {"/v1/maps/1?version=77", 404, "77"},
      {"/v1/maps/1/keyframes/1/image?kind=thermal", 400, "kind"},
      {"/v1/maps/1/keyframes/5/image", 404, "keyframe 5"},
      {"/v1/maps/1/keyframes/1/image?kind=depth", 404, "depth"},
      {"/v1/nothing-here", 404, "/v1/nothing-here"},
  };
  for (const Case& c : cases) {
    auto response = client_->Get(c.path);
    ASSERT_TRUE(response) << c.path;
    EXPECT_EQ(response->status, c.status) << c.path;
    const api::v1::Error error = ErrorOf(response);
    EXPECT_EQ(error.http_status(), c.status) << c.path;
    EXPECT_NE(error.message().find(c.mention), std::string::npos)
        << c.path << ": " << error.message();
  }
}

TEST_F(MapServerTest, ServesStoredImageBytes) {
  auto response = client_->Get("/v1/maps/1/keyframes/1/image");
  ASSERT_TRUE(response);
  ASSERT_EQ(response->status, 200);
  EXPECT_EQ(response->body, "not-really-a-jpeg");
  EXPECT_EQ(response->get_header_value("Content-Type"), "image/jpeg");
}

TEST_F(MapServerTest, OversizedBodyIsRejected) {
  ServerOptions options;
  options.port = 0;
  options.max_body_bytes = 1024;
  MapServer small(store_.get(), options);
  EXO_ASSERT_OK(small.Start());
  httplib::Client client("127.0.0.1", small.port());
  auto response = client.Post("/v1/maps", std::string(4096, 'x'), "application/json");
  ASSERT_TRUE(response);
  EXPECT_EQ(response->status, 413);
}

TEST_F(MapServerTest, UnsafeRequestShapesAreRefusedBeforeTheLibraryHandlesThem) {
  // Many overlapping ranges made cpp-httplib 0.11 buffer one body copy per range.
  auto ranged = client_->Get("/v1/maps/1/keyframes/1/image", {{"Range", "bytes=0-,0-,0-,0-"}});
  ASSERT_TRUE(ranged);
  EXPECT_EQ(ranged->status, 416);
  EXPECT_TRUE(ranged->body.empty()) << ranged->body.substr(0, 200);
  // A chunked body (no Content-Length) is refused before it is read.
  httplib::Headers chunked = {{"Transfer-Encoding", "chunked"}};
  auto response = client_->Post("/v1/maps", chunked, "5\r\nhello\r\n0\r\n\r\n", "application/json");
  ASSERT_TRUE(response);
  EXPECT_EQ(response->status, 411);
}

// A map "rooms" (id 3) with one room: floor at 0 m on x < 0.4 m, a 0.3 m platform beyond.
int64_t AddRoomWithTerrain(storage::MapStore* store) {
  auto session = store->BeginSession("rooms", {});
  EXO_EXPECT_OK(session);
  core::KeyframeData kf;
  kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240);
  kf.color = {"jpeg", "not-really-a-jpeg", 640, 480};
  kf.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.2, 0.4, 0.9));
  EXO_EXPECT_OK(store->AppendChunk(*session, {.chunk_id = "c0", .keyframes = {kf}}));
  core::GridMap grid(0.02, 40, 40, Eigen::Vector2d::Zero());
  grid.AddLayer("elevation", 0.0f);
  for (int i = 20; i < 40; ++i) {
    for (int j = 0; j < 40; ++j) grid.layer("elevation")(i, j) = 0.3f;
  }
  core::VersionRequest request;
  request.rooms.push_back({0, "kitchen", 0, {{*session, 0}}, grid});
  EXO_EXPECT_OK(store->CommitSession(*session, request));
  return store->FindMap("rooms")->id;
}

TEST_F(MapServerTest, ServesRoomsAndTheirTerrainForAPatientsStepHeight) {
  const int64_t map_id = AddRoomWithTerrain(store_.get());
  const std::string base = "/v1/maps/" + std::to_string(map_id);
  auto listed = client_->Get(base + "/rooms");
  ASSERT_TRUE(listed);
  ASSERT_EQ(listed->status, 200) << listed->body;
  api::v1::RoomList rooms;
  EXO_ASSERT_OK(api::FromJson(listed->body, &rooms));
  ASSERT_EQ(rooms.rooms_size(), 1);
  const api::v1::Room& room = rooms.rooms(0);
  EXPECT_EQ(room.label(), "kitchen");
  EXPECT_EQ(room.terrain().size_x(), 40);
  EXPECT_DOUBLE_EQ(room.terrain().resolution_m(), 0.02);
  ASSERT_FALSE(room.terrain_url().empty());

  auto png = client_->Get(room.terrain_url() + "&format=png&layer=traversability&step=0.35");
  ASSERT_TRUE(png);
  ASSERT_EQ(png->status, 200) << png->body;
  EXPECT_EQ(png->get_header_value("Content-Type"), "image/png");
  EXPECT_EQ(png->body.substr(1, 3), "PNG");
  auto ply = client_->Get(room.terrain_url() + "&format=ply");
  ASSERT_TRUE(ply);
  ASSERT_EQ(ply->status, 200) << ply->body;
  EXPECT_EQ(ply->body.substr(0, 4), "ply\n");

  // The cell at the platform's edge (i = 19, beside the 0.3 m rise): a patient who can step
  // 0.35 m can, one who can step 0.1 m cannot; the floor far from it is traversable for both.
  const auto traversability = [&](const std::string& step) {
    auto r = client_->Get(room.terrain_url() + "&format=grid&layer=traversability&step=" + step,
                          {{"Accept", "application/x-protobuf"}});
    EXPECT_TRUE(r);
    EXPECT_EQ(r->status, 200) << r->body;
    api::v1::TerrainGrid grid;
    EXO_EXPECT_OK(api::FromBinary(r->body, &grid));
    EXPECT_EQ(grid.values_size(), 40 * 40);
    return grid;
  };
  const api::v1::TerrainGrid able = traversability("0.35"), limited = traversability("0.1");
  const int edge = 20 * 40 + 19, far = 20 * 40 + 2;
  EXPECT_GT(able.values(edge), 0.9f);
  EXPECT_LT(limited.values(edge), 0.1f);
  EXPECT_GT(limited.values(far), 0.9f);
  EXPECT_DOUBLE_EQ(limited.step_height_m(), 0.1);

  // Bad parameters: 400 naming the parameter; unknown rooms 404.
  for (const char* bad : {"&stride=nan", "&stride=5", "&step=-1", "&step=0.2x", "&layer=colour",
                          "&format=svg", "&score=best", "&format=ply&layer=traversability"}) {
    auto r = client_->Get(room.terrain_url() + bad);
    ASSERT_TRUE(r) << bad;
    EXPECT_EQ(r->status, 400) << bad << ": " << r->body;
    EXPECT_FALSE(ErrorOf(r).message().empty()) << bad;
  }
  for (const std::string& path : {base + "/rooms/7/terrain", base + "/rooms/99999999999/terrain",
                                  std::string("/v1/maps/999/rooms")}) {
    auto r = client_->Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 404) << path << ": " << r->body;
  }
  auto bad_id = client_->Get(base + "/rooms/x/terrain");
  ASSERT_TRUE(bad_id);
  EXPECT_EQ(bad_id->status, 400);
}

TEST_F(MapServerTest, MetricsCountRequestsByRouteAndStatus) {
  // Paths no route takes, any number of them, share one label; so do the routes below a map.
  for (const char* path : {"/v1/maps/1", "/v1/maps/1", "/v1/maps/x", "/nope", "/v1/maps/a%22b",
                           "/nope/2", "/v1/maps/1/rooms/0/label", "/v1/maps/1/profile"}) {
    ASSERT_TRUE(client_->Get(path)) << path;
  }
  // A request is counted by the logger, after its answer went out: on another worker thread
  // (a new connection per request) it can still be running when /metrics is answered.
  const std::string last = "route=\"/v1/maps/{id}/profile\"";
  httplib::Result metrics = client_->Get("/metrics");
  const std::string bad_ids = "route=\"/v1/maps/{id}\",status=\"400\"} 2";
  const std::string good_ids = "route=\"/v1/maps/{id}\",status=\"200\"} 2";
  const std::string no_route = "route=\"(no route)\",status=\"404\"} 2";
  auto complete = [&] {
    return metrics->body.find(last) != std::string::npos &&
           metrics->body.find(bad_ids) != std::string::npos &&
           metrics->body.find(good_ids) != std::string::npos &&
           metrics->body.find(no_route) != std::string::npos;
  };
  for (int i = 0; i < 100 && metrics && !complete(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    metrics = client_->Get("/metrics");
  }
  ASSERT_TRUE(metrics);
  ASSERT_EQ(metrics->status, 200);
  EXPECT_EQ(metrics->get_header_value("Content-Type"), "text/plain; version=0.0.4");
  const std::string& text = metrics->body;
  // Ids become {id}: two successes and two bad ids (one with a quote) on one route.
  EXPECT_NE(text.find("exosense_http_requests_total{method=\"GET\",route=\"/v1/maps/"
                      "{id}\",status=\"200\"} 2\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("exosense_http_requests_total{method=\"GET\",route=\"/v1/maps/"
                      "{id}\",status=\"400\"} 2\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("route=\"(no route)\",status=\"404\"} 2\n"), std::string::npos) << text;
  EXPECT_NE(text.find("route=\"/v1/maps/{id}/profile\""), std::string::npos) << text;
  EXPECT_EQ(text.find("/{id}/{id}\""), std::string::npos) << text;
  EXPECT_NE(text.find("exosense_http_request_duration_seconds_count{route=\"/v1/maps/{id}\"} 4\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("exosense_http_request_duration_seconds_bucket{route=\"/v1/maps/{id}\",le="
                      "\"+Inf\"} 4\n"),
            std::string::npos)
      << text;
  EXPECT_EQ(text.find("a\"b"), std::string::npos);  // No client text in a label.
}

TEST(ServerOptionsTest, Validates) {
  ServerOptions options;
  options.port = 70000;
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  options.port = 0;
  options.threads = 0;
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace exo::server

namespace exo::server {
namespace {

TEST_F(MapServerTest, ServesVersionsTheirContentAndTheirDifference) {
  // A second session on "home" adds a keyframe and moves nothing.
  auto session = store_->BeginSession("home", {});
  core::KeyframeData kf;
  kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240);
  kf.color = {"jpeg", "second", 640, 480};
  kf.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(4, 2, 3));
  EXO_ASSERT_OK(store_->AppendChunk(*session, {.chunk_id = "c0", .keyframes = {kf}}));
  StatusOr<int64_t> pending = store_->CommitSession(*session, {});
  EXO_ASSERT_OK(pending);
  // Pending until merged: a merge (here of the poses as they are) makes the served version.
  storage::VersionWrite merge;
  merge.parent_ids = {store_->GetVersion(1, std::nullopt)->id, *pending};
  const StatusOr<std::vector<storage::KeyframeRecord>> keyframes_of =
      store_->ListKeyframes(1, *pending);
  EXO_ASSERT_OK(keyframes_of);
  for (const storage::KeyframeRecord& k : *keyframes_of) {
    merge.content.poses.push_back({{k.session_id, k.seq}, k.T_world_body});
  }
  StatusOr<int64_t> second = store_->WriteVersion(1, merge);
  EXO_ASSERT_OK(second);

  api::v1::VersionList versions;
  EXO_ASSERT_OK(api::FromJson(client_->Get("/v1/maps/1/versions")->body, &versions));
  ASSERT_EQ(versions.versions_size(), 3);
  ASSERT_EQ(versions.versions(1).parent_ids_size(), 1);
  EXPECT_EQ(versions.versions(1).parent_ids(0), versions.versions(0).id());
  EXPECT_EQ(versions.versions(2).parent_ids_size(), 2);

  api::v1::KeyframeList keyframes;
  ASSERT_TRUE(
      api::FromJson(client_->Get("/v1/maps/1/versions/latest/keyframes")->body, &keyframes).ok());
  EXPECT_EQ(keyframes.version_id(), *second);
  EXPECT_EQ(keyframes.keyframes_size(), 2);

  api::v1::Trajectory trajectory;
  ASSERT_TRUE(
      api::FromJson(
          client_->Get("/v1/maps/1/versions/" + std::to_string(*second) + "/trajectory")->body,
          &trajectory)
          .ok());
  ASSERT_EQ(trajectory.sessions_size(), 2);  // One per session.
  EXPECT_DOUBLE_EQ(trajectory.sessions(1).poses(0).t_world_body().tx(), 4.0);

  api::v1::PoseGraph graph;
  EXO_ASSERT_OK(api::FromJson(client_->Get("/v1/maps/1/versions/latest/graph")->body, &graph));
  EXPECT_EQ(graph.nodes_size(), 2);

  const std::string first = std::to_string(versions.versions(0).id());
  api::v1::VersionDiff diff;
  ASSERT_TRUE(
      api::FromJson(client_->Get("/v1/maps/1/versions/" + first + "/diff/latest")->body, &diff)
          .ok());
  ASSERT_EQ(diff.added_keyframe_ids_size(), 1);
  EXPECT_EQ(diff.removed_keyframe_ids_size(), 0);
  EXPECT_EQ(diff.moved_size(), 0);
  // The other way round, the keyframe is removed.
  ASSERT_TRUE(
      api::FromJson(client_->Get("/v1/maps/1/versions/latest/diff/" + first)->body, &diff).ok());
  EXPECT_EQ(diff.removed_keyframe_ids_size(), 1);

  EXPECT_EQ(client_->Get("/v1/maps/1/versions/99/keyframes")->status, 404);
  EXPECT_EQ(client_->Get("/v1/maps/1/versions/x/graph")->status, 400);
}

}  // namespace
}  // namespace exo::server

namespace exo::server {
namespace {

// "/v1/maps/([^/]+)/rooms" and "/v1/maps/{map_id}/rooms" -> "/v1/maps/{}/rooms".
std::string RouteShape(std::string path) {
  for (const std::string& capture : {std::string("([^/]+)")}) {
    for (size_t at; (at = path.find(capture)) != std::string::npos;) {
      path.replace(at, capture.size(), "{}");
    }
  }
  std::string out;
  for (size_t i = 0; i < path.size(); ++i) {
    if (path[i] == '{') {
      out += "{}";
      i = path.find('}', i);
    } else {
      out += path[i];
    }
  }
  return out;
}

TEST_F(MapServerTest, OpenApiDocumentMatchesTheRoutes) {
  std::ifstream in(std::string(EXO_SOURCE_DIR) + "/api/openapi.json");
  ASSERT_TRUE(in) << "api/openapi.json missing";
  const nlohmann::json doc = nlohmann::json::parse(in);
  std::set<std::string> documented, served;
  for (const auto& [path, operations] : doc["paths"].items()) {
    for (const auto& [method, operation] : operations.items()) {
      std::string m = method;
      std::transform(m.begin(), m.end(), m.begin(), ::toupper);
      documented.insert(m + " " + RouteShape(path));
      // Public operations say so; every other one has the error responses of the access check.
      const bool is_public = operation.contains("security") && operation["security"].empty();
      if (!is_public) {
        for (const char* code : {"401", "403", "404"}) {
          EXPECT_TRUE(operation["responses"].contains(code)) << m << " " << path << " " << code;
        }
      }
    }
  }
  for (const MapServer::Route& route : server_->Routes()) {
    served.insert(route.method + " " + RouteShape(route.pattern));
    // Public: liveness and the web viewer's files (whose API calls carry the token).
    if (!route.needs_token) {
      EXPECT_TRUE(route.pattern == "/healthz" || route.pattern == "/" ||
                  route.pattern.rfind("/ui", 0) == 0)
          << route.pattern;
    }
  }
  EXPECT_EQ(documented, served);
}

}  // namespace
}  // namespace exo::server

namespace exo::server {
namespace {

TEST(RouteMatchTest, MatchesLikeHttplibsRegexForOurPatterns) {
  const MapServer::Route rooms{"GET", "/v1/maps/([^/]+)/rooms/([^/]+)/terrain"};
  EXPECT_TRUE(rooms.Matches("/v1/maps/1/rooms/0/terrain"));
  EXPECT_TRUE(rooms.Matches("/v1/maps/abc/rooms/x y/terrain"));  // Ids are checked later.
  EXPECT_FALSE(rooms.Matches("/v1/maps//rooms/0/terrain"));      // Empty segment.
  EXPECT_FALSE(rooms.Matches("/v1/maps/1/rooms/0/terrain/"));
  EXPECT_FALSE(rooms.Matches("/v1/maps/1/rooms/0"));
  EXPECT_FALSE(rooms.Matches("/v1/maps/1/2/rooms/0/terrain"));
  EXPECT_FALSE(rooms.Matches("v1/maps/1/rooms/0/terrain"));
  const MapServer::Route health{"GET", "/healthz"};
  EXPECT_TRUE(health.Matches("/healthz"));
  EXPECT_FALSE(health.Matches("/healthz/x"));
  EXPECT_FALSE(health.Matches("/"));
}

}  // namespace
}  // namespace exo::server
