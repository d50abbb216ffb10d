// The bad-input suite: each hostile or broken request gets its 4xx naming the problem, the server
// stays up, memory stays bounded and nothing stored changes.
#include "server/server_security_fixture.h"

namespace exo::server::security_test {
namespace {

TEST_F(ServerSecurityTest, BadInputSuite) {
  const long rss_before = ResidentKb();
  const std::string s = std::to_string(open_session_);
  const std::string chunk = "/v1/sessions/" + s + "/chunks/";
  const std::string relocalise = "/v1/maps/1/relocalise";
  auto proto = [](const google::protobuf::Message& m) { return api::ToBinary(m); };
  // A relocalisation request around a colour image (and optionally depth), 640 x 480 intrinsics.
  auto query = [&](const std::string& color, const std::string& depth = "",
                   std::function<void(api::v1::RelocaliseRequest*)> edit = nullptr) {
    api::v1::RelocaliseRequest r;
    r.set_color(color);
    r.set_depth(depth);
    r.set_depth_scale_m(1e-3);
    *r.mutable_intrinsics() =
        api::ToProto(core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240));
    if (edit) edit(&r);
    return api::ToBinary(r);
  };
  auto keyframe_chunk = [](std::function<void(api::v1::SessionChunk*)> edit) {
    api::v1::SessionChunk c;
    api::v1::KeyframeUpload* kf = c.add_keyframes();
    kf->set_seq(0);
    *kf->mutable_t_world_body() = api::ToProto(core::SE3());
    *kf->mutable_intrinsics() =
        api::ToProto(core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240));
    kf->mutable_color()->set_codec("jpeg");
    kf->mutable_color()->set_data("jpeg");
    kf->set_depth_scale_m(1e-3);
    edit(&c);
    return api::ToBinary(c);
  };
  auto grid_chunk = [&](int size_x, int size_y, int values) {
    return keyframe_chunk([=](api::v1::SessionChunk* c) {
      api::v1::SubmapUpload* submap = c->add_submaps();
      submap->mutable_grid()->mutable_info()->set_resolution_m(0.02);
      submap->mutable_grid()->mutable_info()->set_size_x(size_x);
      submap->mutable_grid()->mutable_info()->set_size_y(size_y);
      api::v1::GridLayer* layer = submap->mutable_grid()->add_layers();
      layer->set_name("elevation");
      for (int i = 0; i < values; ++i) layer->add_values(0.0f);
    });
  };
  std::string nested_groups;  // An unknown field of 100 nested groups (field 15).
  for (int i = 0; i < 100; ++i) nested_groups += static_cast<char>((15 << 3) | 3);
  for (int i = 0; i < 100; ++i) nested_groups += static_cast<char>((15 << 3) | 4);
  std::string deep_json = R"({"keyframes":[)";
  for (int i = 0; i < 40; ++i) deep_json += "[";
  for (int i = 0; i < 40; ++i) deep_json += "]";
  deep_json += "]}";
  const std::string pb = "application/x-protobuf";
  const std::string json = "application/json";

  struct Case {
    std::string name, method, path, type, body;
    int status;
    std::string mention;  // In the error message.
    httplib::Headers headers = {};
  };
  const std::vector<Case> cases = {
      // Bodies that lie, or are too large.
      {"body over the limit", "PUT", chunk + "big", pb, std::string(2 << 20, 'x'), 413, ""},
      {"garbage protobuf", "PUT", chunk + "g", pb, "\xff\xff\xff\xff garbage", 400, "protobuf"},
      {"truncated protobuf", "PUT", chunk + "t", pb,
       keyframe_chunk([](api::v1::SessionChunk*) {}).substr(0, 20), 400, "protobuf"},
      {"protobuf nested past the limit", "PUT", chunk + "n", pb, nested_groups, 400, "nested"},
      {"JSON nested past the limit", "PUT", chunk + "j", json, deep_json, 400, "nests deeper"},
      {"JSON unknown field", "PUT", chunk + "u", json, R"({"keyframez":[]})", 400, "keyframez"},
      {"JSON wrong type", "PUT", chunk + "w", json, R"({"keyframes":7})", 400, "JSON"},
      {"JSON not JSON", "PUT", chunk + "x", json, "{{{", 400, "JSON"},
      {"unsupported Content-Type", "PUT", chunk + "ct", "text/plain", "hello", 400, "Content-Type"},
      {"zero-byte commit body", "POST", "/v1/sessions/999999/commit", pb, "", 404, ""},
      // Numbers that are not, and sizes that do not add up.
      {"NaN pose", "PUT", chunk + "nan", json,
       R"({"keyframes":[{"seq":0,"T_world_body":{"tx":"NaN","qw":1},
           "intrinsics":{"model":"pinhole-radtan","width":640,"height":480,"fx":500,"fy":500,
           "cx":320,"cy":240},"color":{"codec":"jpeg","data":"AA=="}}]})",
       400, "finite"},
      {"infinite timestamp", "PUT", chunk + "inf", pb, keyframe_chunk([](api::v1::SessionChunk* c) {
         c->mutable_keyframes(0)->set_timestamp_s(std::numeric_limits<double>::infinity());
       }),
       400, "timestamp"},
      {"zero quaternion", "PUT", chunk + "q0", pb, keyframe_chunk([](api::v1::SessionChunk* c) {
         c->mutable_keyframes(0)->mutable_t_world_body()->set_qw(0);
       }),
       400, "quaternion"},
      {"missing pose", "PUT", chunk + "mp", pb, keyframe_chunk([](api::v1::SessionChunk* c) {
         c->mutable_keyframes(0)->clear_t_world_body();
       }),
       400, "T_world_body"},
      {"zero intrinsics", "PUT", chunk + "zi", pb, keyframe_chunk([](api::v1::SessionChunk* c) {
         c->mutable_keyframes(0)->mutable_intrinsics()->set_width(0);
       }),
       400, "width"},
      {"grid whose size overflows", "PUT", chunk + "go", pb, grid_chunk(2147483647, 2147483647, 0),
       400, "cells"},
      {"grid negative size", "PUT", chunk + "gn", pb, grid_chunk(-4, 4, 0), 400, "positive"},
      {"grid values do not match size", "PUT", chunk + "gm", pb, grid_chunk(10, 10, 99), 400,
       "99 values"},
      // Bodies that parse to far more than their size (~100x: a message per two bytes).
      {"chunk of 400,000 empty keyframes", "PUT", chunk + "ek", pb,
       [] {
         std::string body;
         for (int i = 0; i < 400000; ++i) body += std::string("\x0a\x00", 2);
         return body;
       }(),
       400, "would take"},
      {"commit of 200,000 empty rooms as JSON", "POST", "/v1/sessions/" + s + "/commit", json,
       [] {
         std::string body = R"({"rooms":[{})";
         for (int i = 1; i < 200000; ++i) body += ",{}";
         return body + "]}";
       }(),
       400, "would take"},
      // Content every later read would pay for: cells of 0.1 mm, labels with markup.
      {"grid of 0.1 mm cells", "PUT", chunk + "gr", pb,
       keyframe_chunk([](api::v1::SessionChunk* c) {
         api::v1::Grid* grid = c->add_submaps()->mutable_grid();
         grid->mutable_info()->set_resolution_m(1e-4);
         grid->mutable_info()->set_size_x(2);
         grid->mutable_info()->set_size_y(2);
       }),
       400, "resolution"},
      {"keyframe room label with markup", "PUT", chunk + "lm", pb,
       keyframe_chunk([](api::v1::SessionChunk* c) {
         api::v1::LabelScore* label = c->mutable_keyframes(0)->add_room_labels();
         label->set_label("<img src=x onerror=alert(1)>");
         label->set_score(1.0f);
       }),
       400, "room label"},
      {"room label with markup", "POST", "/v1/sessions/" + s + "/commit", pb, proto([] {
         api::v1::CommitRequest commit;
         commit.add_rooms()->set_label("<script>alert(1)</script>");
         return commit;
       }()),
       400, "label of room 0"},
      {"room label too long", "POST", "/v1/sessions/" + s + "/commit", pb, proto([] {
         api::v1::CommitRequest commit;
         commit.add_rooms()->set_label(std::string(65, 'a'));
         return commit;
       }()),
       400, "at most 64"},
      {"room terrain of 0.1 mm cells", "POST", "/v1/sessions/" + s + "/commit", pb, proto([] {
         api::v1::CommitRequest commit;
         api::v1::Grid* grid = commit.add_rooms()->mutable_terrain();
         grid->mutable_info()->set_resolution_m(1e-4);
         grid->mutable_info()->set_size_x(2);
         grid->mutable_info()->set_size_y(2);
         return commit;
       }()),
       400, "resolution"},
      {"chunk id too long", "PUT", chunk + std::string(200, 'c'), pb,
       keyframe_chunk([](api::v1::SessionChunk*) {}), 400, "chunk id"},
      {"depth scale not positive", "PUT", chunk + "ds", pb,
       keyframe_chunk(
           [](api::v1::SessionChunk* c) { c->mutable_keyframes(0)->set_depth_scale_m(-1); }),
       400, "depth"},
      // Images.
      {"PNG declaring 40000 x 40000", "POST", relocalise, pb, query(Png(40000, 40000, 8, 2)), 400,
       "40000"},
      {"non-image bytes as colour", "POST", relocalise, pb, query("just some text, not a .png"),
       400, "not a PNG or JPEG"},
      {"zero-byte colour", "POST", relocalise, pb, query(""), 400, "empty"},
      {"truncated PNG header", "POST", relocalise, pb, query(Png(640, 480, 8, 2).substr(0, 14)),
       400, "truncated"},
      {"truncated JPEG", "POST", relocalise, pb, query("\xff\xd8\xff\xe0\x00\x10JFIF"), 400,
       "JPEG"},
      {"colour size differs from intrinsics", "POST", relocalise, pb, query(Png(320, 240, 8, 2)),
       400, "intrinsics say 640 x 480"},
      {"depth neither the colour's size nor 1/2 or 1/4 of it", "POST", relocalise, pb,
       query(Png(640, 480, 8, 2), Png(640, 240, 16, 0)), 400, "1/2 or 1/4"},
      {"8-bit depth", "POST", relocalise, pb, query(Png(640, 480, 8, 2), Png(640, 480, 8, 0)), 400,
       "16-bit"},
      {"PNG that does not decode", "POST", relocalise, pb, query(Png(640, 480, 8, 2)), 400,
       ""},  // Header fine, no data: refused by the decoder (or no features version: 412).
      {"negative prior radius", "POST", relocalise, pb,
       query(Png(640, 480, 8, 2), "",
             [](api::v1::RelocaliseRequest* r) { r->set_prior_radius_m(-1); }),
       400, "prior_radius_m"},
      {"unknown version", "POST", relocalise, pb,
       query(Png(640, 480, 8, 2), "", [](api::v1::RelocaliseRequest* r) { r->set_version_id(77); }),
       404, "77"},
      {"bad intrinsics", "POST", relocalise, pb,
       query(Png(640, 480, 8, 2), "",
             [](api::v1::RelocaliseRequest* r) { r->mutable_intrinsics()->set_fx(-5); }),
       400, "f"},
      // Paths, parameters and states.
      {"map id not a number", "GET", "/v1/maps/abc", "", "", 400, "map id"},
      {"map id overflows", "GET", "/v1/maps/99999999999999999999", "", "", 400, "map id"},
      {"unknown route", "GET", "/v1/secrets", "", "", 404, "no route"},
      {"unsupported method", "DELETE", "/v1/maps/1", "", "", 404, ""},
      {"stride out of range", "GET", "/v1/maps/1/rooms/0/terrain?stride=9", "", "", 400, "stride"},
      {"version garbage", "GET", "/v1/maps/1?version=1;DROP", "", "", 400, "version"},
      // Every id and number parses whole or is refused (a number prefix is not a number).
      {"version with SQL", "GET", "/v1/maps/1/rooms?version=1%20OR%201=1", "", "", 400, "version"},
      {"version with plus", "GET", "/v1/maps/1/rooms?version=1+OR+1=1", "", "", 400, "version"},
      {"version signed", "GET", "/v1/maps/1/rooms?version=+1", "", "", 400, "version"},
      {"version hex", "GET", "/v1/maps/1/rooms?version=0x1", "", "", 400, "version"},
      {"version exponent", "GET", "/v1/maps/1/rooms?version=1e0", "", "", 400, "version"},
      {"version empty", "GET", "/v1/maps/1/rooms?version=", "", "", 400, "version"},
      {"version zero", "GET", "/v1/maps/1/rooms?version=0", "", "", 400, "version"},
      {"version twice", "GET", "/v1/maps/1/rooms?version=1&version=2", "", "", 400, "twice"},
      {"map id with suffix", "GET", "/v1/maps/1abc/rooms", "", "", 400, "map id"},
      {"map id negative", "GET", "/v1/maps/-1", "", "", 400, "map id"},
      {"room id with SQL", "GET", "/v1/maps/1/rooms/0%20OR%201=1/terrain", "", "", 400, "room"},
      {"keyframe id with suffix", "GET", "/v1/maps/1/keyframes/1x/image", "", "", 400,
       "keyframe id"},
      {"stride with suffix", "GET", "/v1/maps/1/rooms/0/terrain?stride=0.2m", "", "", 400,
       "stride"},
      {"stride not finite", "GET", "/v1/maps/1/rooms/0/terrain?stride=nan", "", "", 400, "stride"},
      {"job id with suffix", "GET", "/v1/jobs/1;", "", "", 400, "job id"},
      {"commit unknown session", "POST", "/v1/sessions/424242/commit", pb, "", 404, ""},
      {"session create without home", "POST", "/v1/sessions", json, R"({"map_name":""})", 400,
       "map name"},
      {"session config not JSON", "POST", "/v1/sessions", json,
       R"({"map_name":"home","sensor_config_json":"{nope"})", 400, "sensor_config"},
      // Request shapes cpp-httplib 0.11 mishandles.
      {"chunked body",
       "PUT",
       chunk + "ch",
       pb,
       "5\r\nhello\r\n0\r\n\r\n",
       411,
       "chunked",
       {{"Transfer-Encoding", "chunked"}}},
      {"gzip body (bomb)",
       "PUT",
       chunk + "gz",
       pb,
       std::string(1000, '\0'),
       415,
       "compressed",
       {{"Content-Encoding", "gzip"}}},
      {"brotli body",
       "PUT",
       chunk + "br",
       pb,
       "x",
       415,
       "compressed",
       {{"Content-Encoding", "br"}}},
      {"range request",
       "GET",
       "/v1/maps/1/keyframes/1/image",
       "",
       "",
       416,
       "",
       {{"Range", "bytes=0-,0-,0-"}}},
  };
  auto client = Client(admin_);
  for (const Case& c : cases) {
    httplib::Headers headers = c.headers;
    httplib::Result result = c.method == "GET"      ? client->Get(c.path, headers)
                             : c.method == "DELETE" ? client->Delete(c.path, headers)
                             : c.method == "PUT"    ? client->Put(c.path, headers, c.body, c.type)
                                                    : client->Post(c.path, headers, c.body, c.type);
    if (!result && c.status == 413) {
      // Refused on the declared length and closed while the client was still writing the body
      // (nginx's lingering close would let it read the 413; the raw case below does).
      EXPECT_EQ(result.error(), httplib::Error::Write) << c.name;
      continue;
    }
    ASSERT_TRUE(result) << c.name << ": " << httplib::to_string(result.error());
    if (c.name == "PNG that does not decode") {
      EXPECT_TRUE(result->status == 400 || result->status == 412) << c.name << result->body;
    } else {
      EXPECT_EQ(result->status, c.status) << c.name << ": " << result->body.substr(0, 300);
    }
    if (!c.mention.empty()) {
      api::v1::Error error;
      EXO_ASSERT_OK(api::FromJson(result->body, &error)) << c.name << ": " << result->body;
      EXPECT_NE(error.message().find(c.mention), std::string::npos)
          << c.name << ": " << error.message();
    }
  }

  // Raw request shapes no well-behaved client library sends.
  const std::string auth = "Authorization: Bearer " + admin_ + "\r\n";
  std::string many_headers = "GET /v1/maps HTTP/1.1\r\nHost: x\r\n" + auth;
  for (int i = 0; i < 3000; ++i) many_headers += "X-H" + std::to_string(i) + ": v\r\n";
  many_headers += "\r\n";
  const int many = StatusOfRaw(RawExchange(server_->port(), many_headers));
  EXPECT_TRUE(many == 431 || many == 400) << many;
  EXPECT_EQ(
      StatusOfRaw(RawExchange(server_->port(), "PUT " + chunk + "cl HTTP/1.1\r\nHost: x\r\n" +
                                                   auth + "Content-Length: 999999999999\r\n\r\n")),
      413);
  EXPECT_EQ(StatusOfRaw(RawExchange(server_->port(), "PUT " + chunk + "cl HTTP/1.1\r\nHost: x\r\n" +
                                                         auth + "Content-Length: 12abc\r\n\r\n")),
            400);
  // A body shorter than its Content-Length, then silence: answered or dropped at the read
  // timeout, never hanging a worker for longer.
  const auto t0 = std::chrono::steady_clock::now();
  RawExchange(server_->port(),
              "PUT " + chunk + "short HTTP/1.1\r\nHost: x\r\n" + auth +
                  "Content-Type: application/x-protobuf\r\nContent-Length: 1000\r\n\r\nabc",
              4);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 4.5);
  // Chunked without an end: refused on the headers.
  EXPECT_EQ(StatusOfRaw(RawExchange(server_->port(),
                                    "PUT " + chunk + "ce HTTP/1.1\r\nHost: x\r\n" + auth +
                                        "Transfer-Encoding: chunked\r\n\r\nffffff\r\naaaa")),
            411);
  EXPECT_EQ(StatusOfRaw(RawExchange(server_->port(), "NOT-HTTP\r\n\r\n")), 400);
  EXPECT_EQ(
      StatusOfRaw(RawExchange(server_->port(),
                              "GET /v1/maps HTTP/1.1\r\nAuthorization: Bearer exo_short\r\n\r\n")),
      401);
  EXPECT_EQ(StatusOfRaw(RawExchange(server_->port(),
                                    "GET /v1/maps HTTP/1.1\r\nAuthorization: Basic YTpi\r\n\r\n")),
            401);

  // Still up, nothing stored changed, memory bounded.
  auto health = client->Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  StatusOr<storage::SessionRecord> session = store_->GetSession(open_session_);
  EXO_ASSERT_OK(session);
  EXPECT_EQ(session->keyframe_count, 0);
  EXPECT_EQ(session->chunk_count, 0);
  EXPECT_EQ(store_->ListVersions(1)->size(), 1u);
  EXPECT_TRUE(store_->Check(storage::CheckLevel::kQuick)->ok());
  // The cases send a few MB in all; the server may keep its thread stacks and caches, no more.
  EXPECT_LT(ResidentKb() - rss_before, 64 * 1024);
}

}  // namespace
}  // namespace exo::server::security_test
