// What the server security tests share: raw-socket helpers, a PNG header of any size, and the
// fixture (a store with two homes, tokens of every kind, a running MapServer on a free port).
#ifndef EXO_SERVER_SERVER_SECURITY_FIXTURE_H_
#define EXO_SERVER_SERVER_SECURITY_FIXTURE_H_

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
#include "core/status_testing.h"
#include "server/auth.h"
#include "server/map_server.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo::server::security_test {

namespace fs = std::filesystem;

// Resident memory of this process [kB] (the server runs in it).
inline long ResidentKb() {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

// A new TCP connection to 127.0.0.1:port; -1 when it cannot be made.
inline int ConnectToLoopback(int port) {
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
inline std::string RawExchange(int port, const std::string& bytes, int wait_s = 3) {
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
inline RawAnswer RawConversation(int port, const std::vector<std::string>& parts,
                                 double gap_s = 0.0, double wait_s = 3.0) {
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

inline int StatusOfRaw(const std::string& answer) {
  if (answer.rfind("HTTP/1.1 ", 0) != 0) return 0;
  return std::stoi(answer.substr(9, 3));
}

inline std::string Png(uint32_t width, uint32_t height, uint8_t depth, uint8_t colour) {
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
    EXO_ASSERT_OK(store);
    store_ = std::move(store).value();
    // "home" (map 1) with one committed version; "other" (map 2) with an open session.
    auto session = store_->BeginSession("home", {});
    core::KeyframeData kf;
    kf.intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240);
    kf.color = {"jpeg", "not-really-a-jpeg", 640, 480};
    EXO_ASSERT_OK(store_->AppendChunk(*session, {.chunk_id = "c0", .keyframes = {kf}}));
    EXO_ASSERT_OK(store_->CommitSession(*session, {}));
    open_session_ = *store_->BeginSession("home", {});
    other_session_ = *store_->BeginSession("other", {});

    admin_ = Token(storage::TokenKind::kAdmin, {});
    device_ = Token(storage::TokenKind::kDevice, {"home"});
    other_device_ = Token(storage::TokenKind::kDevice, {"other"});
    clinician_ = Token(storage::TokenKind::kClinician, {"home"});
    revoked_ = Token(storage::TokenKind::kAdmin, {});
    EXO_ASSERT_OK(store_->RevokeToken(store_->ListTokens()->back().id));

    ServerOptions options;
    options.port = 0;
    options.max_body_bytes = 1 << 20;
    options.read_timeout_s = 2;
    options.keep_alive_timeout_s = 1;
    options.head_timeout_s = 2;
    server_ = std::make_unique<MapServer>(store_.get(), options);
    EXO_ASSERT_OK(server_->Start());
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

}  // namespace exo::server::security_test

#endif  // EXO_SERVER_SERVER_SECURITY_FIXTURE_H_
