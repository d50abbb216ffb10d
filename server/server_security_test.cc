// The server as the network sees it: who may call what (the auth matrix over every route), and
// the bad-input suite — each hostile or broken request gets its 4xx naming the problem, the server
// stays up, memory stays bounded and nothing stored changes.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <vector>

#include <gtest/gtest.h>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "server/auth.h"
#include "server/map_server.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo::server {
namespace {

namespace fs = std::filesystem;

// Resident memory of this process [kB] (the server runs in it).
long ResidentKb() {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

// A new TCP connection to 127.0.0.1:port; -1 when it cannot be made.
int ConnectToLoopback(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

// Sends raw bytes on a new connection and returns what the server answers until it closes or
// `wait_s` passes (empty when nothing came).
std::string RawExchange(int port, const std::string& bytes, int wait_s = 3) {
  const int fd = ConnectToLoopback(port);
  if (fd < 0) return "(connect failed)";
  timeval timeout{wait_s, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout));
  size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;  // The server may close early, having answered.
    sent += static_cast<size_t>(n);
  }
  std::string answer;
  char buffer[4096];
  while (true) {
    const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
    if (n <= 0) break;
    answer.append(buffer, static_cast<size_t>(n));
    if (answer.find("\r\n\r\n") != std::string::npos && answer.size() > 4096) break;
  }
  ::close(fd);
  return answer;
}

// What one connection got back: its bytes, whether the server closed it (else `wait_s` passed),
// when the first byte came and when the last byte or the close came.
struct RawAnswer {
  std::string bytes;
  bool closed = false;
  double first_byte_s = -1.0;
  double seconds = 0.0;
  // The answers' status codes, in order (a 100 Continue counts).
  std::vector<int> Statuses() const {
    std::vector<int> codes;
    for (size_t at = bytes.find("HTTP/1.1 "); at != std::string::npos;
         at = bytes.find("HTTP/1.1 ", at + 1)) {
      codes.push_back(std::stoi(bytes.substr(at + 9, 3)));
    }
    return codes;
  }
};

// Sends `parts` on one connection, `gap_s` apart, then reads until the server closes or `wait_s`
// passes after the last part.
RawAnswer RawConversation(int port, const std::vector<std::string>& parts, double gap_s = 0.0,
                          double wait_s = 3.0) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  const auto since = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  RawAnswer answer;
  const int fd = ConnectToLoopback(port);
  if (fd < 0) return answer;
  char buffer[4096];
  const auto drain = [&](double until_s) {  // Reads what comes until `until_s` or the close.
    while (!answer.closed && since() < until_s) {
      pollfd entry{fd, POLLIN, 0};
      if (::poll(&entry, 1, 20) <= 0) continue;
      const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
      if (n <= 0) {
        answer.closed = true;
      } else {
        if (answer.bytes.empty()) answer.first_byte_s = since();
        answer.bytes.append(buffer, static_cast<size_t>(n));
      }
      answer.seconds = since();
    }
  };
  for (size_t i = 0; i < parts.size() && !answer.closed; ++i) {
    if (i > 0) drain(since() + gap_s);
    if (::send(fd, parts[i].data(), parts[i].size(), MSG_NOSIGNAL) < 0) break;
  }
  drain(since() + wait_s);
  ::close(fd);
  return answer;
}

int StatusOfRaw(const std::string& answer) {
  if (answer.rfind("HTTP/1.1 ", 0) != 0) return 0;
  return std::stoi(answer.substr(9, 3));
}

std::string Png(uint32_t width, uint32_t height, uint8_t depth, uint8_t colour) {
  std::string png("\x89PNG\r\n\x1a\n", 8);
  png += std::string("\0\0\0\x0dIHDR", 8);
  for (uint32_t v : {width, height}) {
    for (int shift = 24; shift >= 0; shift -= 8) png += static_cast<char>((v >> shift) & 0xff);
  }
  png += static_cast<char>(depth);
  png += static_cast<char>(colour);
  png += std::string(3, '\0');
  png += std::string(4, '\0');  // CRC (not checked before the size is).
  return png;
}

class ServerSecurityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("exo_server_security_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto store = storage::OpenSqliteMapStore((dir_ / "map.db").string());
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(store).value();
    // "home" (map 1) with one committed version; "other" (map 2) with an open session.
    auto session = store_->BeginSession("home", {});
    core::KeyframeData kf;
    kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240);
    kf.color = {"jpeg", "not-really-a-jpeg", 640, 480};
    ASSERT_TRUE(store_->AppendChunk(*session, {.chunk_id = "c0", .keyframes = {kf}}).ok());
    ASSERT_TRUE(store_->CommitSession(*session, {}).ok());
    open_session_ = *store_->BeginSession("home", {});
    other_session_ = *store_->BeginSession("other", {});

    admin_ = Token(storage::TokenKind::kAdmin, {});
    device_ = Token(storage::TokenKind::kDevice, {"home"});
    other_device_ = Token(storage::TokenKind::kDevice, {"other"});
    clinician_ = Token(storage::TokenKind::kClinician, {"home"});
    revoked_ = Token(storage::TokenKind::kAdmin, {});
    ASSERT_TRUE(store_->RevokeToken(store_->ListTokens()->back().id).ok());

    ServerOptions options;
    options.port = 0;
    options.max_body_bytes = 1 << 20;
    options.read_timeout_s = 2;
    options.keep_alive_timeout_s = 1;
    options.head_timeout_s = 2;
    server_ = std::make_unique<MapServer>(store_.get(), options);
    ASSERT_TRUE(server_->Start().ok());
    // A job of "home" (created after Start, so the merge worker never takes it).
    job_ = *store_->CreateJob(1, "merge", R"({"version_id": 1})");
  }
  void TearDown() override {
    server_.reset();
    store_.reset();
    fs::remove_all(dir_);
  }

  std::string Token(storage::TokenKind kind, std::vector<std::string> homes) {
    const std::string token = GenerateToken();
    EXPECT_TRUE(store_
                    ->CreateToken({.name = std::string(storage::TokenKindName(kind)),
                                   .kind = kind,
                                   .map_names = std::move(homes),
                                   .secret_hash = HashToken(token)})
                    .ok());
    return token;
  }

  std::unique_ptr<httplib::Client> Client(const std::string& token) {
    auto client = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
    client->set_read_timeout(5, 0);
    if (!token.empty()) client->set_bearer_token_auth(token.c_str());
    return client;
  }

  fs::path dir_;
  std::unique_ptr<storage::MapStore> store_;
  std::unique_ptr<MapServer> server_;
  int64_t open_session_ = 0, other_session_ = 0, job_ = 0;
  std::string admin_, device_, other_device_, clinician_, revoked_;
};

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
  ASSERT_TRUE(api::FromJson(Client(other_device_)->Get("/v1/maps")->body, &list).ok());
  ASSERT_EQ(list.maps_size(), 1);
  EXPECT_EQ(list.maps(0).name(), "other");
  ASSERT_TRUE(api::FromJson(Client(admin_)->Get("/v1/maps")->body, &list).ok());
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
  ASSERT_TRUE(limited.Start().ok());
  httplib::Client flooding("127.0.0.1", limited.port());
  flooding.set_bearer_token_auth(clinician_.c_str());
  int ok = 0, refused = 0;
  for (int i = 0; i < 12; ++i) {
    auto r = flooding.Get("/v1/maps");
    ASSERT_TRUE(r);
    (r->status == 200 ? ok : refused) += 1;
    if (r->status != 200) EXPECT_EQ(r->status, 429);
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
TEST_F(ServerSecurityTest, ConnectionLevelAttacksAreRefusedAndTheConnectionCloses) {
  const int port = server_->port();
  const std::string auth = "Authorization: Bearer " + admin_ + "\r\n";
  const std::string smuggled = "GET /v1/maps/2 HTTP/1.1\r\nHost: x\r\n" + auth + "\r\n";
  const std::string length = "Content-Length: " + std::to_string(smuggled.size()) + "\r\n";

  // A body on a bodiless method carries a second request: refused, closed, never answered. (The
  // next request a proxy forwards on the connection comes a little later.)
  for (const std::string method : {"GET", "HEAD", "OPTIONS", "TRACE"}) {
    const RawAnswer answer = RawConversation(
        port,
        {method + " /v1/maps HTTP/1.1\r\nHost: x\r\n" + auth + length + "\r\n" + smuggled,
         smuggled},
        0.2);
    EXPECT_EQ(answer.Statuses(), std::vector<int>{400}) << method << ": " << answer.bytes;
    EXPECT_TRUE(answer.closed) << method;
    if (method == "GET") {
      EXPECT_NE(answer.bytes.find("carries no body"), std::string::npos) << answer.bytes;
    }
  }
  const RawAnswer chunked_get =
      RawConversation(port, {"GET /v1/maps HTTP/1.1\r\nHost: x\r\n" + auth +
                             "Transfer-Encoding: chunked\r\n\r\n" + "0\r\n\r\n" + smuggled});
  EXPECT_EQ(chunked_get.Statuses(), std::vector<int>{400}) << chunked_get.bytes;
  EXPECT_TRUE(chunked_get.closed);
  // An empty body declared as such is no body.
  EXPECT_EQ(RawConversation(port, {"GET /v1/maps HTTP/1.1\r\nHost: x\r\n" + auth +
                                   "Content-Length: 0\r\nConnection: close\r\n\r\n"})
                .Statuses(),
            std::vector<int>{200});

  // Any refusal closes the connection: what follows it is never read as a request.
  const RawAnswer refused = RawConversation(
      port,
      {"GET /v1/maps HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer exo_wrong\r\n\r\n", smuggled},
      0.2);
  EXPECT_EQ(refused.Statuses(), std::vector<int>{401}) << refused.bytes;
  EXPECT_TRUE(refused.closed);
  // A request the HTTP library refuses itself (no handler of ours ran) closes the connection too.
  const RawAnswer malformed =
      RawConversation(port, {"NOT-HTTP\r\n\r\n", "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"}, 0.2);
  EXPECT_EQ(malformed.Statuses(), std::vector<int>{400}) << malformed.bytes;
  EXPECT_TRUE(malformed.closed);
  // Requests pipelined on a kept-alive connection are all answered, in order.
  const std::string health = "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n";
  const RawAnswer pipelined = RawConversation(port, {health + health + health}, 0.0, 1.5);
  EXPECT_EQ(pipelined.Statuses(), (std::vector<int>{200, 200, 200})) << pipelined.bytes;

  // POST, PUT and PATCH must say how long their body is; answered at once, not at the timeout.
  for (const std::string method : {"POST", "PUT", "PATCH"}) {
    const RawAnswer answer = RawConversation(
        port, {method + " /v1/sessions HTTP/1.1\r\nHost: x\r\n" + auth + "\r\n" + "{}"});
    EXPECT_EQ(answer.Statuses(), std::vector<int>{411}) << method << ": " << answer.bytes;
    EXPECT_TRUE(answer.closed) << method;
    EXPECT_LT(answer.first_byte_s, 0.5) << method;
  }
  // A DELETE without one has no body (RFC 9112 6.3): answered at once, not read until the close.
  const RawAnswer deleted =
      RawConversation(port, {"DELETE /v1/maps/1 HTTP/1.1\r\nHost: x\r\n" + auth + "\r\n"});
  EXPECT_EQ(deleted.Statuses(), std::vector<int>{404}) << deleted.bytes;
  EXPECT_LT(deleted.first_byte_s, 0.5);

  // `Expect: 100-continue` gets its 100 only when the request would be taken.
  const std::string expect =
      "POST /v1/sessions HTTP/1.1\r\nHost: x\r\nExpect: 100-continue\r\n"
      "Content-Type: application/json\r\n";
  const RawAnswer no_token =
      RawConversation(port, {expect + "Content-Length: 2\r\n\r\n"}, 0.0, 1.5);
  EXPECT_EQ(no_token.Statuses(), std::vector<int>{401}) << no_token.bytes;
  EXPECT_TRUE(no_token.closed);
  const RawAnswer too_large =
      RawConversation(port, {expect + auth + "Content-Length: 99999999\r\n\r\n"}, 0.0, 1.5);
  EXPECT_EQ(too_large.Statuses(), std::vector<int>{413}) << too_large.bytes;
  const RawAnswer continued = RawConversation(
      port, {expect + auth + "Content-Length: 2\r\nConnection: close\r\n\r\n", "{}"}, 0.3);
  ASSERT_EQ(continued.Statuses().size(), 2u) << continued.bytes;
  EXPECT_EQ(continued.Statuses()[0], 100);
  EXPECT_GE(continued.Statuses()[1], 200) << continued.bytes;

  // A request line or header without end: cut at the head limit (64 KiB), answered, closed, and
  // the memory it could take is bounded by that limit.
  // (0.11.4 alone grew by twice the line: 32 MiB for 16 MiB.)
  const std::vector<std::string> endless_line = {"GET /" + std::string(8 << 20, 'a')};
  const std::vector<std::string> endless_header = {"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Long: " +
                                                   std::string(8 << 20, 'b')};
  const long rss_before = ResidentKb();
  const RawAnswer long_line = RawConversation(port, endless_line, 0.0, 3.0);
  EXPECT_EQ(long_line.Statuses(), std::vector<int>{414}) << long_line.bytes.substr(0, 200);
  EXPECT_TRUE(long_line.closed);
  const RawAnswer long_header = RawConversation(port, endless_header, 0.0, 3.0);
  EXPECT_EQ(long_header.Statuses(), std::vector<int>{400}) << long_header.bytes;
  EXPECT_TRUE(long_header.closed);
  EXPECT_LT(ResidentKb() - rss_before, 6 * 1024);

  // Headers trickled a byte every 0.5 s (each read well inside the 2 s read timeout): the head is
  // cut at its 2 s deadline (head_timeout_s) instead of holding a worker for as long as it lasts.
  std::vector<std::string> trickle = {"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: "};
  for (int i = 0; i < 12; ++i) trickle.push_back("z");
  const RawAnswer slow = RawConversation(port, trickle, 0.5, 2.0);
  EXPECT_TRUE(slow.closed);
  EXPECT_LT(slow.seconds, 3.5) << slow.bytes;

  auto client = Client(admin_);
  auto alive = client->Get("/healthz");
  ASSERT_TRUE(alive);
  EXPECT_EQ(alive->status, 200);
}

TEST_F(ServerSecurityTest, AnswersAreNeitherSniffedNorKeptInSharedCaches) {
  auto client = Client(admin_);
  for (const std::string path : {"/v1/maps", "/healthz", "/v1/maps/1", "/nope"}) {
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
  ASSERT_TRUE(session.ok());
  core::KeyframeData kf;
  kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240);
  kf.color = {"jpeg", "not-really-a-jpeg", 640, 480};
  ASSERT_TRUE(store_->AppendChunk(*session, {.chunk_id = "c0", .keyframes = {kf}}).ok());
  auto grid = core::GridMap::Create(0.002, 100, 100, {-0.1, -0.1});
  ASSERT_TRUE(grid.ok());
  ASSERT_TRUE(grid->SetLayer("elevation", core::GridMap::Layer::Zero(100, 100)).ok());
  core::VersionRequest commit;
  commit.rooms.push_back(
      {.room_id = 0, .label = "hall", .keyframes = {{*session, 0}}, .terrain = *grid});
  ASSERT_TRUE(store_->CommitSession(*session, commit).ok());
  const int64_t map = store_->FindMap("fine")->id;
  const std::string base = "/v1/maps/" + std::to_string(map);

  auto client = Client(admin_);
  for (const std::string path : {base + "/rooms/0/terrain?layer=traversability&stride=0.5",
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
      ASSERT_TRUE(api::FromJson(result->body, &error).ok()) << c.name << ": " << result->body;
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
  ASSERT_TRUE(session.ok());
  EXPECT_EQ(session->keyframe_count, 0);
  EXPECT_EQ(session->chunk_count, 0);
  EXPECT_EQ(store_->ListVersions(1)->size(), 1u);
  EXPECT_TRUE(store_->Check(storage::CheckLevel::kQuick)->ok());
  // The cases send a few MB in all; the server may keep its thread stacks and caches, no more.
  EXPECT_LT(ResidentKb() - rss_before, 64 * 1024);
}

}  // namespace
}  // namespace exo::server
