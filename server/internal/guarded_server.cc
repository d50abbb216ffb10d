#include "server/internal/guarded_server.h"

#include <arpa/inet.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <optional>

namespace exo::server::internal {
namespace {

using Clock = std::chrono::steady_clock;

// Waits up to `timeout_ms` for `events` on `fd`: > 0 ready (or closed/failed, which the next call
// reports), 0 timed out, < 0 error.
int PollFor(int fd, short events, int timeout_ms) {
  pollfd entry{fd, events, 0};
  int result = 0;
  do {
    result = ::poll(&entry, 1, std::max(0, timeout_ms));
  } while (result < 0 && errno == EINTR);
  return result;
}

void AddressOf(const sockaddr_storage& address, std::string& ip, int& port) {
  char text[INET6_ADDRSTRLEN] = "";
  if (address.ss_family == AF_INET) {
    const auto& v4 = reinterpret_cast<const sockaddr_in&>(address);
    ::inet_ntop(AF_INET, &v4.sin_addr, text, sizeof(text));
    port = ntohs(v4.sin_port);
  } else if (address.ss_family == AF_INET6) {
    const auto& v6 = reinterpret_cast<const sockaddr_in6&>(address);
    ::inet_ntop(AF_INET6, &v6.sin6_addr, text, sizeof(text));
    port = ntohs(v6.sin6_port);
  }
  ip = text;
}

// One connection's byte stream for the library's parser and writer, with the head limits.
class ConnectionStream final : public httplib::Stream {
 public:
  ConnectionStream(int fd, const ConnectionLimits& limits) : fd_(fd), limits_(limits) {}

  void StartRequest() {
    in_head_ = true;
    head_bytes_ = 0;
    head_deadline_.reset();
  }
  void EndHead() { in_head_ = false; }
  bool in_head() const { return in_head_; }
  void RequestClose() { close_requested_ = true; }
  bool close_requested() const { return close_requested_; }
  bool HasBufferedBytes() const { return offset_ < size_; }

  bool is_readable() const override {
    return HasBufferedBytes() || PollFor(fd_, POLLIN, limits_.read_timeout_s * 1000) > 0;
  }
  bool is_writable() const override {
    return PollFor(fd_, POLLOUT, limits_.write_timeout_s * 1000) > 0;
  }

  ssize_t read(char* ptr, size_t size) override {
    if (size == 0) return 0;
    if (in_head_) {
      if (head_bytes_ >= limits_.max_head_bytes) {
        // The end of the stream as far as the parser can tell: it answers 414 or 400 on what it
        // has, and the connection closes.
        close_requested_ = true;
        return 0;
      }
      size = std::min(size, limits_.max_head_bytes - head_bytes_);
    }
    if (!HasBufferedBytes() && !Fill()) return -1;
    if (size_ == 0) return 0;  // The peer closed.
    const size_t n = std::min(size, size_ - offset_);
    std::memcpy(ptr, buffer_.data() + offset_, n);
    offset_ += n;
    if (in_head_) head_bytes_ += n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, size_t size) override {
    if (!is_writable()) return -1;
    ssize_t n = 0;
    do {
      n = ::send(fd_, ptr, size, MSG_NOSIGNAL);
    } while (n < 0 && errno == EINTR);
    return n;
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    sockaddr_storage address{};
    socklen_t length = sizeof(address);
    if (::getpeername(fd_, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
      AddressOf(address, ip, port);
    }
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    sockaddr_storage address{};
    socklen_t length = sizeof(address);
    if (::getsockname(fd_, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
      AddressOf(address, ip, port);
    }
  }
  socket_t socket() const override { return fd_; }

 private:
  // Reads what has arrived into the buffer (size_ = 0 when the peer closed). False on a read
  // timeout, an error, or a head past its deadline (then the connection closes).
  bool Fill() {
    int timeout_ms = limits_.read_timeout_s * 1000;
    if (in_head_) {
      const Clock::time_point now = Clock::now();
      if (!head_deadline_) head_deadline_ = now + std::chrono::seconds(limits_.head_timeout_s);
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(*head_deadline_ - now).count();
      if (left <= 0) {
        close_requested_ = true;
        return false;
      }
      timeout_ms = std::min<int>(timeout_ms, static_cast<int>(left));
    }
    if (PollFor(fd_, POLLIN, timeout_ms) <= 0) {
      if (in_head_) close_requested_ = true;
      return false;
    }
    ssize_t n = 0;
    do {
      n = ::recv(fd_, buffer_.data(), buffer_.size(), 0);
    } while (n < 0 && errno == EINTR);
    if (n < 0) return false;
    offset_ = 0;
    size_ = static_cast<size_t>(n);
    return true;
  }

  const int fd_;
  const ConnectionLimits& limits_;
  std::array<char, 16 * 1024> buffer_{};
  size_t offset_ = 0;
  size_t size_ = 0;
  bool in_head_ = true;
  size_t head_bytes_ = 0;
  std::optional<Clock::time_point> head_deadline_;
  bool close_requested_ = false;
};

// The connection the calling worker thread serves (requests on a connection run on its thread).
thread_local ConnectionStream* current_connection = nullptr;

}  // namespace

void HeadComplete() {
  if (current_connection != nullptr) current_connection->EndHead();
}

void CloseConnectionAfterThisRequest() {
  if (current_connection != nullptr) current_connection->RequestClose();
}

void GuardedServer::Shutdown() {
  stopping_ = true;
  stop();
}

bool GuardedServer::WaitForRequest(int fd) const {
  const Clock::time_point deadline =
      Clock::now() + std::chrono::seconds(limits_.keep_alive_timeout_s);
  while (!stopping_) {
    const int ready = PollFor(fd, POLLIN, 50);
    if (ready != 0) return ready > 0;
    if (Clock::now() >= deadline) return false;
  }
  return false;
}

bool GuardedServer::process_and_close_socket(socket_t sock) {
  ConnectionStream stream(sock, limits_);
  current_connection = &stream;
  bool ok = false;
  for (int left = limits_.keep_alive_max_requests; left > 0 && !stopping_; --left) {
    if (!stream.HasBufferedBytes() && !WaitForRequest(sock)) break;
    stream.StartRequest();
    bool connection_closed = false;
    ok = process_request(stream, /*close_connection=*/left == 1, connection_closed, nullptr);
    // Answered without our handlers (the library refused a malformed request line or header):
    // what follows on the connection has no trustworthy framing.
    if (stream.in_head()) stream.RequestClose();
    if (!ok || connection_closed || stream.close_requested()) break;
  }
  current_connection = nullptr;
  if (stream.close_requested()) LingeringClose(sock);
  ::shutdown(sock, SHUT_RDWR);
  ::close(sock);
  return ok;
}

void GuardedServer::LingeringClose(int fd) {
  // Closing with unread bytes makes the kernel send a reset, which can destroy the answer before
  // the peer reads it (the peer is often still sending the body we refused). As nginx does
  // (lingering_close): end our side, then read and discard for a while.
  ::shutdown(fd, SHUT_WR);
  const Clock::time_point deadline = Clock::now() + std::chrono::seconds(1);
  std::array<char, 16 * 1024> discard;
  while (!stopping_) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (left <= 0 || PollFor(fd, POLLIN, static_cast<int>(std::min<int64_t>(left, 50))) < 0) {
      break;
    }
    const ssize_t n = ::recv(fd, discard.data(), discard.size(), MSG_DONTWAIT);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) break;
  }
}

}  // namespace exo::server::internal
