// Attacks below the routes: malformed and smuggled requests, oversized and slow heads, bodies where
// none belong; each refused with its status and its connection closed.
#include "server/server_security_fixture.h"

namespace exo::server::security_test {
namespace {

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

}  // namespace
}  // namespace exo::server::security_test
