// The routes behind the web viewer (issue 10) over a real socket: the patient profile, label
// corrections as new versions, the accessibility report's plumbing, terrain overlays and the
// viewer's own files.
#include <unistd.h>

#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "core/status_testing.h"
#include "server/auth.h"
#include "server/map_server.h"
#include "storage/map_store.h"
// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo::server {
namespace {

namespace fs = std::filesystem;

class ViewerRoutesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("exo_viewer_routes_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    store_ = std::move(storage::OpenSqliteMapStore((dir_ / "map.db").string())).value();
    // One room 1.6 x 0.8 m: floor at 0 for x < 0.8, a 0.3 m platform beyond, unknown at the far
    // end; the walker stood on the floor.
    auto session = store_->BeginSession("home", {});
    core::KeyframeData kf;
    kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240);
    kf.color = {"jpeg", "not-really-a-jpeg", 640, 480};
    kf.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.3, 0.4, 0.6));
    EXO_ASSERT_OK(store_->AppendChunk(*session, {.chunk_id = "c0", .keyframes = {kf}}));
    core::GridMap grid(0.02, 80, 40, Eigen::Vector2d::Zero());
    grid.AddLayer("elevation", 0.0f);
    for (int i = 40; i < 80; ++i) {
      for (int j = 0; j < 40; ++j) grid.layer("elevation")(i, j) = i < 75 ? 0.3f : NAN;
    }
    core::VersionRequest request;
    request.rooms.push_back({0, "kitchen", 0, {{*session, 0}}, grid});
    EXO_ASSERT_OK(store_->CommitSession(*session, request));
    map_id_ = store_->FindMap("home")->id;
    base_ = "/v1/maps/" + std::to_string(map_id_);

    ServerOptions options;
    options.port = 0;
    server_ = std::make_unique<MapServer>(store_.get(), options);
    EXO_ASSERT_OK(server_->Start());
    const std::string token = GenerateToken();
    ASSERT_TRUE(store_
                    ->CreateToken({.name = "dr-lee",
                                   .kind = storage::TokenKind::kClinician,
                                   .map_names = {"home"},
                                   .secret_hash = HashToken(token)})
                    .ok());
    client_ = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
    client_->set_bearer_token_auth(token.c_str());
  }
  void TearDown() override {
    server_.reset();
    store_.reset();
    fs::remove_all(dir_);
  }

  template <typename Message>
  Message Json(const httplib::Result& r, int status = 200) {
    Message m;
    EXPECT_TRUE(r);
    EXPECT_EQ(r->status, status) << r->body;
    EXO_EXPECT_OK(api::FromJson(r->body, &m)) << r->body;
    return m;
  }

  fs::path dir_;
  std::unique_ptr<storage::MapStore> store_;
  std::unique_ptr<MapServer> server_;
  std::unique_ptr<httplib::Client> client_;
  int64_t map_id_ = 0;
  std::string base_;
};

TEST_F(ViewerRoutesTest, PatientProfileDefaultsThenIsStoredAndBadValuesChangeNothing) {
  auto fresh = Json<api::v1::PatientProfile>(client_->Get(base_ + "/profile"));
  EXPECT_TRUE(fresh.is_default());
  EXPECT_DOUBLE_EQ(fresh.step_height_m(), 0.20);  // The paper's default h*.
  auto saved = Json<api::v1::PatientProfile>(client_->Put(
      base_ + "/profile", R"({"stride_m": 0.25, "step_height_m": 0.12})", "application/json"));
  EXPECT_FALSE(saved.is_default());
  EXPECT_DOUBLE_EQ(saved.step_height_m(), 0.12);
  EXPECT_NE(saved.updated_by().find("dr-lee"), std::string::npos);
  for (const char* bad :
       {R"({"stride_m": 0.25, "step_height_m": 0.9})", R"({"stride_m": 0, "step_height_m": 0.1})",
        R"({"stride_m": "x"})", R"({"stride_m": 0.2, "step_height_m": "NaN"})", "[]"}) {
    auto r = client_->Put(base_ + "/profile", bad, "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << bad << ": " << r->body;
  }
  EXPECT_DOUBLE_EQ(store_->GetPatientProfile(map_id_)->step_height_m, 0.12);
}

TEST_F(ViewerRoutesTest, ALabelCorrectionIsANewEditVersionAndTheOldOneStays) {
  auto v2 = Json<api::v1::Version>(
      client_->Put(base_ + "/rooms/0/label", R"({"label": "pantry"})", "application/json"), 201);
  EXPECT_EQ(v2.kind(), "edit");
  ASSERT_EQ(v2.parent_ids_size(), 1);
  EXPECT_EQ(v2.parent_ids(0), 1);
  EXPECT_NE(v2.description().find("'kitchen' -> 'pantry'"), std::string::npos);
  auto now = Json<api::v1::RoomList>(client_->Get(base_ + "/rooms"));
  ASSERT_EQ(now.rooms_size(), 1);
  EXPECT_EQ(now.rooms(0).label(), "pantry");
  EXPECT_EQ(now.rooms(0).terrain().size_x(), 80);  // Its terrain came along.
  EXPECT_EQ(now.rooms(0).keyframe_ids_size(), 1);
  EXPECT_EQ(Json<api::v1::RoomList>(client_->Get(base_ + "/rooms?version=1")).rooms(0).label(),
            "kitchen");
  auto diff = Json<api::v1::VersionDiff>(client_->Get(base_ + "/versions/1/diff/latest"));
  ASSERT_EQ(diff.rooms_size(), 1);
  EXPECT_EQ(diff.rooms(0).label_b(), "pantry");
  EXPECT_EQ(diff.added_keyframe_ids_size() + diff.moved_size(), 0);

  // The same label again: nothing new.
  auto same = Json<api::v1::Version>(
      client_->Put(base_ + "/rooms/0/label", R"({"label": "pantry"})", "application/json"));
  EXPECT_EQ(same.id(), v2.id());
  for (const char* bad : {R"({"label": "Living Room"})", R"({"label": ""})",
                          R"({"label": "kitchen", "version_id": -1})"}) {
    auto r = client_->Put(base_ + "/rooms/0/label", bad, "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << bad << ": " << r->body;
  }
  // Correcting an old version would drop what came after it from the latest: refused.
  auto stale = client_->Put(base_ + "/rooms/0/label", R"({"label": "larder", "version_id": 1})",
                            "application/json");
  ASSERT_TRUE(stale);
  EXPECT_EQ(stale->status, 409) << stale->body;
  EXPECT_NE(stale->body.find("not the latest"), std::string::npos);
  auto unknown = client_->Put(base_ + "/rooms/5/label", R"({"label": "x"})", "application/json");
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 404) << unknown->body;
  EXPECT_EQ(store_->ListVersions(map_id_)->size(), 2u);
  auto audit = store_->ListAudit(map_id_, 5);
  EXO_ASSERT_OK(audit);
  EXPECT_EQ(audit->front().action, "room.relabel");
  EXPECT_NE(audit->front().actor.find("dr-lee"), std::string::npos);
}

TEST_F(ViewerRoutesTest, AccessibilityDefaultsToTheProfileAndTheFirstRoom) {
  // h* 0.2 cannot get onto the 0.3 m platform; 0.35 can. The platform was never walked on, so it
  // is no blocking place either way.
  auto low = Json<api::v1::AccessibilityReport>(client_->Get(base_ + "/accessibility"));
  EXPECT_DOUBLE_EQ(low.step_height_m(), 0.20);
  EXPECT_EQ(low.start_room_id(), 0);
  ASSERT_EQ(low.rooms_size(), 1);
  EXPECT_TRUE(low.rooms(0).reachable());
  EXPECT_EQ(low.blocking_size(), 0);
  ASSERT_TRUE(store_
                  ->SetPatientProfile(
                      map_id_, {.stride_m = 0.1, .step_height_m = 0.35, .updated_by = "test"})
                  .ok());
  auto high = Json<api::v1::AccessibilityReport>(client_->Get(base_ + "/accessibility?start=0"));
  EXPECT_DOUBLE_EQ(high.step_height_m(), 0.35);
  EXPECT_DOUBLE_EQ(high.stride_m(), 0.1);
  EXPECT_GT(high.rooms(0).reached_area_m2(), low.rooms(0).reached_area_m2());
  for (const char* bad : {"?step=0.9", "?stride=-1", "?start=x", "?version=abc"}) {
    auto r = client_->Get(base_ + "/accessibility" + bad);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << bad << ": " << r->body;
  }
  auto missing = client_->Get(base_ + "/accessibility?start=9");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404) << missing->body;
}

TEST_F(ViewerRoutesTest, OverlaysArePixelPerCellWithUnknownCellsTransparent) {
  auto rooms = Json<api::v1::RoomList>(client_->Get(base_ + "/rooms"));
  ASSERT_EQ(rooms.rooms_size(), 1);
  EXPECT_NEAR(rooms.rooms(0).terrain_low_m(), 0.0, 1e-6);
  EXPECT_NEAR(rooms.rooms(0).terrain_high_m(), 0.3, 1e-6);
  const std::string url = rooms.rooms(0).terrain_url() + "&format=overlay";
  for (const char* layer : {"&layer=elevation&min=0&max=0.5", "&layer=traversability"}) {
    auto r = client_->Get(url + layer);
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "image/png");
    const cv::Mat image =
        cv::imdecode(std::vector<uchar>(r->body.begin(), r->body.end()), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(image.type(), CV_8UC4) << layer;
    EXPECT_EQ(image.cols, 80);
    EXPECT_EQ(image.rows, 40);
    EXPECT_EQ(image.at<cv::Vec4b>(10, 77)[3], 0) << "unknown: transparent";
    EXPECT_EQ(image.at<cv::Vec4b>(10, 10)[3], 255);
  }
  auto bad = client_->Get(url + "&min=1&max=0.5");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400) << bad->body;
}

TEST_F(ViewerRoutesTest, TheViewerIsServedWithoutATokenFromFilesCompiledIn) {
  httplib::Client anyone("127.0.0.1", server_->port());
  auto page = anyone.Get("/ui/");
  ASSERT_TRUE(page);
  ASSERT_EQ(page->status, 200);
  EXPECT_EQ(page->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_NE(page->body.find("<script src=\"app.js\""), std::string::npos);
  EXPECT_NE(page->get_header_value("Content-Security-Policy").find("default-src 'self'"),
            std::string::npos);
  EXPECT_EQ(page->get_header_value("X-Content-Type-Options"), "nosniff");
  auto script = anyone.Get("/ui/app.js");
  ASSERT_TRUE(script);
  EXPECT_EQ(script->status, 200);
  EXPECT_EQ(script->get_header_value("Content-Type"), "text/javascript; charset=utf-8");
  auto root = anyone.Get("/");
  ASSERT_TRUE(root);
  EXPECT_EQ(root->status, 302);
  EXPECT_EQ(root->get_header_value("Location"), "/ui/");
  for (const char* path : {"/ui/missing.js", "/ui/..%2Fmap.db", "/ui/%2e%2e", "/ui/a/b"}) {
    auto r = anyone.Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_TRUE(r->status == 404 || r->status == 401) << path << ": " << r->status;
    EXPECT_EQ(r->body.find("SQLite"), std::string::npos) << path;
  }
  // Browsers accept brotli, which the library would spend 40 ms on for the script: gzip instead.
  anyone.set_decompress(false);
  auto packed = anyone.Get("/ui/app.js", {{"Accept-Encoding", "gzip, deflate, br"}});
  ASSERT_TRUE(packed);
  EXPECT_EQ(packed->get_header_value("Content-Encoding"), "gzip");
  EXPECT_LT(packed->body.size(), script->body.size() / 2);
  auto br_only = anyone.Get("/ui/app.js", {{"Accept-Encoding", "br"}});
  ASSERT_TRUE(br_only);
  EXPECT_EQ(br_only->get_header_value("Content-Encoding"), "");
  EXPECT_EQ(br_only->body, script->body);
  // The API still needs a token.
  auto maps = anyone.Get("/v1/maps");
  ASSERT_TRUE(maps);
  EXPECT_EQ(maps->status, 401);
}

}  // namespace
}  // namespace exo::server
