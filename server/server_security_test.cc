// The server as the network sees it: who may call what (the auth matrix over every route), rate
// limits, auth before the body, response headers and bounded work. The connection-level attacks
// and the bad-input suite have files of their own.
#include "server/server_security_fixture.h"

namespace exo::server::security_test {
namespace {

TEST_F(ServerSecurityTest, AuthMatrixOverEveryRoute) {
  // What each caller gets. "ok" = the route ran (any status but 401/403, and not the 404 that
  // hides another home); 401, 403, 404 = refused by the access check.
  constexpr int kRan = 0;
  struct Route {
    std::string method, path, body;
    int none, wrong_home_device, clinician, revoked, admin, device;
  };
  const std::string s = std::to_string(open_session_);
  const std::vector<Route> routes = {
      {"GET", "/healthz", "", kRan, kRan, kRan, kRan, kRan, kRan},
      {"GET", "/metrics", "", 401, 403, 403, 401, kRan, 403},
      {"GET", "/v1/maps", "", 401, kRan, kRan, 401, kRan, kRan},
      {"GET", "/v1/maps/1", "", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/v1/maps/1/rooms", "", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/v1/maps/1/rooms/0/terrain", "", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/v1/maps/1/keyframes/1/image", "", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/v1/maps/1/versions", "", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/v1/maps/1/versions/latest/keyframes", "", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/v1/maps/1/versions/latest/trajectory", "", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/v1/maps/1/versions/latest/graph", "", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/v1/maps/1/versions/1/diff/latest", "", 401, 403, kRan, 401, kRan, 403},
      {"POST", "/v1/maps/1/relocalise", "{}", 401, 404, 403, 401, kRan, kRan},
      {"POST", "/v1/sessions", R"({"map_name":"home"})", 401, 403, 403, 401, kRan, kRan},
      {"GET", "/v1/sessions/" + s, "", 401, 404, 403, 401, kRan, kRan},
      {"PUT", "/v1/sessions/" + s + "/chunks/c1", "{}", 401, 404, 403, 401, kRan, kRan},
      {"POST", "/v1/sessions/" + s + "/abort", "", 401, 404, 403, 401, kRan, kRan},
      {"POST", "/v1/sessions/" + s + "/commit", "{}", 401, 404, 403, 401, kRan, kRan},
      {"POST", "/v1/maps/1/merges", "{}", 401, 403, 403, 401, kRan, 403},
      {"GET", "/v1/maps/1/jobs", "", 401, 403, 403, 401, kRan, 403},
      {"GET", "/v1/jobs/" + std::to_string(job_), "", 401, 403, 403, 401, kRan, 403},
      {"GET", "/v1/maps/1/profile", "", 401, 403, kRan, 401, kRan, 403},
      {"PUT", "/v1/maps/1/profile", R"({"stride_m":0.2,"step_height_m":0.15})", 401, 403, kRan, 401,
       kRan, 403},
      {"PUT", "/v1/maps/1/rooms/0/label", R"({"label":"kitchen"})", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/v1/maps/1/accessibility", "", 401, 403, kRan, 401, kRan, 403},
      {"GET", "/", "", kRan, kRan, kRan, kRan, kRan, kRan},
      {"GET", "/ui", "", kRan, kRan, kRan, kRan, kRan, kRan},
      {"GET", "/ui/", "", kRan, kRan, kRan, kRan, kRan, kRan},
      {"GET", "/ui/app.js", "", kRan, kRan, kRan, kRan, kRan, kRan},
  };
  // Every route the server has is in the table.
  for (const MapServer::Route& served : server_->Routes()) {
    bool covered = false;
    for (const Route& route : routes) {
      // Paths with a query string match on their path.
      covered |= route.method == served.method && served.Matches(route.path);
    }
    EXPECT_TRUE(covered) << served.method << " " << served.pattern << " is not in the matrix";
  }
  const std::vector<std::pair<std::string, std::string>> callers = {
      {"none", ""},
      {"wrong-home device", other_device_},
      {"clinician", clinician_},
      {"revoked", revoked_},
      {"admin", admin_},
      {"device", device_}};
  for (const Route& route : routes) {
    const int expected[] = {route.none,      route.wrong_home_device,
                            route.clinician, route.revoked,
                            route.admin,     route.device};
    for (size_t c = 0; c < callers.size(); ++c) {
      // Abort and commit change the session: each caller that may do so gets a fresh one.
      std::string path = route.path;
      if (expected[c] == kRan &&
          (path.find("/abort") != std::string::npos || path.find("/commit") != std::string::npos)) {
        const int64_t fresh = *store_->BeginSession("home", {});
        path.replace(path.find(s), s.size(), std::to_string(fresh));
      }
      auto client = Client(callers[c].second);
      httplib::Result result = route.method == "GET" ? client->Get(path)
                               : route.method == "PUT"
                                   ? client->Put(path, route.body, "application/json")
                                   : client->Post(path, route.body, "application/json");
      ASSERT_TRUE(result) << route.method << " " << path;
      const std::string where = route.method + " " + path + " as " + callers[c].first + ": " +
                                std::to_string(result->status) + " " + result->body.substr(0, 160);
      if (expected[c] == kRan) {
        EXPECT_NE(result->status, 401) << where;
        EXPECT_NE(result->status, 403) << where;
        EXPECT_EQ(result->body.find("no such resource"), std::string::npos) << where;
      } else {
        EXPECT_EQ(result->status, expected[c]) << where;
      }
    }
  }
  // The map list shows only the caller's homes.
  api::v1::MapList list;
  EXO_ASSERT_OK(api::FromJson(Client(other_device_)->Get("/v1/maps")->body, &list));
  ASSERT_EQ(list.maps_size(), 1);
  EXPECT_EQ(list.maps(0).name(), "other");
  EXO_ASSERT_OK(api::FromJson(Client(admin_)->Get("/v1/maps")->body, &list));
  EXPECT_EQ(list.maps_size(), 2);
  // HEAD runs the GET handler, so it gets the GET route's checks.
  auto head = Client(other_device_)->Head("/v1/maps/1/keyframes/1/image");
  ASSERT_TRUE(head);
  EXPECT_EQ(head->status, 403);
  EXPECT_EQ(Client(clinician_)->Head("/v1/maps/1/keyframes/1/image")->status, 200);
  // Another home's id answers exactly like an id that does not exist.
  auto hidden = Client(other_device_)->Get("/v1/sessions/" + s);
  auto absent = Client(other_device_)->Get("/v1/sessions/999");
  EXPECT_EQ(hidden->status, absent->status);
  EXPECT_NE(absent->body.find("no such resource"), std::string::npos);
}

TEST_F(ServerSecurityTest, EachTokenIsRateLimitedOnItsOwn) {
  ServerOptions options;
  options.port = 0;
  options.rate_limit_per_s = 1.0;
  options.rate_limit_burst = 5.0;
  MapServer limited(store_.get(), options);
  EXO_ASSERT_OK(limited.Start());
  httplib::Client flooding("127.0.0.1", limited.port());
  flooding.set_bearer_token_auth(clinician_.c_str());
  int ok = 0, refused = 0;
  for (int i = 0; i < 12; ++i) {
    auto r = flooding.Get("/v1/maps");
    ASSERT_TRUE(r);
    (r->status == 200 ? ok : refused) += 1;
    if (r->status != 200) {
      EXPECT_EQ(r->status, 429);
    }
  }
  EXPECT_GE(ok, 5);  // The burst, and what one second refills while the loop runs.
  EXPECT_LE(ok, 7);
  EXPECT_GE(refused, 5);
  // Another token is not slowed by the first one's flood.
  httplib::Client other("127.0.0.1", limited.port());
  other.set_bearer_token_auth(admin_.c_str());
  EXPECT_EQ(other.Get("/v1/maps")->status, 200);
}

TEST_F(ServerSecurityTest, AuthIsCheckedBeforeTheBodyIsRead) {
  // Headers promise 512 kB that never come: a caller without a valid token is answered at once
  // (with the body unread, the connection is closed), not after the read timeout.
  const auto t0 = std::chrono::steady_clock::now();
  const std::string answer =
      RawExchange(server_->port(),
                  "PUT /v1/sessions/" + std::to_string(open_session_) +
                      "/chunks/c9 HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-protobuf\r\n"
                      "Content-Length: 524288\r\nAuthorization: Bearer " +
                      revoked_ + "\r\n\r\n",
                  5);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(StatusOfRaw(answer), 401) << answer.substr(0, 200);
  EXPECT_LT(seconds, 1.5) << "waited for the body";
  EXPECT_NE(answer.find("Connection: close"), std::string::npos);
}

// Attacks on the connection itself, which cpp-httplib 0.11.4 alone lets through: a body on a GET
// taken for the next request (smuggling), a refused request's connection kept open, bodies without
// a length, `100 Continue` before the token is checked, endless or slow headers.

TEST_F(ServerSecurityTest, AnswersAreNeitherSniffedNorKeptInSharedCaches) {
  auto client = Client(admin_);
  for (const char* path : {"/v1/maps", "/healthz", "/v1/maps/1", "/nope"}) {
    auto answer = client->Get(path);
    ASSERT_TRUE(answer) << path;
    EXPECT_EQ(answer->get_header_value("X-Content-Type-Options"), "nosniff") << path;
    EXPECT_EQ(answer->get_header_value("Cache-Control"), "no-store") << path;
    EXPECT_EQ(answer->get_header_value_count("Cache-Control"), 1u) << path;
  }
  // A photo of the home: the clinician's browser may keep it for a visit, no shared cache at all.
  auto photo = client->Get("/v1/maps/1/keyframes/1/image");
  ASSERT_TRUE(photo);
  ASSERT_EQ(photo->status, 200) << photo->body;
  EXPECT_EQ(photo->get_header_value("Cache-Control"), "private, max-age=3600");
  EXPECT_EQ(photo->get_header_value_count("Cache-Control"), 1u);
  EXPECT_EQ(photo->get_header_value("X-Content-Type-Options"), "nosniff");
}

// A room whose terrain was stored at 2 mm cells (through the local mapper, not the API's bounds):
// a stride of 0.5 m would be 250 cells, whose square is each cell's work. Refused, naming why; a
// short stride is served.
TEST_F(ServerSecurityTest, TraversabilityWorkIsBoundedInCells) {
  auto session = store_->BeginSession("fine", {});
  EXO_ASSERT_OK(session);
  core::KeyframeData kf;
  kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240);
  kf.color = {"jpeg", "not-really-a-jpeg", 640, 480};
  EXO_ASSERT_OK(store_->AppendChunk(*session, {.chunk_id = "c0", .keyframes = {kf}}));
  auto grid = core::GridMap::Create(0.002, 100, 100, {-0.1, -0.1});
  EXO_ASSERT_OK(grid);
  EXO_ASSERT_OK(grid->SetLayer("elevation", core::GridMap::Layer::Zero(100, 100)));
  core::VersionRequest commit;
  commit.rooms.push_back(
      {.room_id = 0, .label = "hall", .keyframes = {{*session, 0}}, .terrain = *grid});
  EXO_ASSERT_OK(store_->CommitSession(*session, commit));
  const int64_t map = store_->FindMap("fine")->id;
  const std::string base = "/v1/maps/" + std::to_string(map);

  auto client = Client(admin_);
  for (const std::string& path : {base + "/rooms/0/terrain?layer=traversability&stride=0.5",
                                  base + "/accessibility?stride=0.5"}) {
    auto refused = client->Get(path);
    ASSERT_TRUE(refused) << path;
    EXPECT_EQ(refused->status, 400) << path << ": " << refused->body;
    EXPECT_NE(refused->body.find("250 cells"), std::string::npos) << refused->body;
  }
  auto served = client->Get(base + "/rooms/0/terrain?layer=traversability&stride=0.1");
  ASSERT_TRUE(served);
  EXPECT_EQ(served->status, 200) << served->body;
}

}  // namespace
}  // namespace exo::server::security_test
