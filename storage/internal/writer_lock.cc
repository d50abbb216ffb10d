#include "storage/internal/writer_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <thread>
#include <utility>

namespace exo::storage::internal {

StatusOr<WriterLock> WriterLock::Open(const std::string& store_path) {
  const std::string path = store_path + "-writer";
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) {
    return UnavailableError("cannot open writer lock '" + path + "': " + std::strerror(errno));
  }
  return WriterLock(fd, path);
}

WriterLock::WriterLock(WriterLock&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)), path_(std::move(other.path_)) {}

WriterLock& WriterLock::operator=(WriterLock&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(other.fd_, -1);
    path_ = std::move(other.path_);
  }
  return *this;
}

WriterLock::~WriterLock() {
  if (fd_ >= 0) ::close(fd_);  // Closing releases a held lock.
}

Status WriterLock::Lock(int timeout_ms) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  auto pause = std::chrono::microseconds(200);
  while (true) {
    if (::flock(fd_, LOCK_EX | LOCK_NB) == 0) return Status::Ok();
    if (errno != EWOULDBLOCK && errno != EINTR) {
      return UnavailableError("cannot lock '" + path_ + "': " + std::strerror(errno));
    }
    if (std::chrono::steady_clock::now() >= deadline) {
      return UnavailableError("map store is being written by another process (lock '" + path_ +
                              "' held for over " + std::to_string(timeout_ms) + " ms); try again");
    }
    std::this_thread::sleep_for(pause);
    pause = std::min(pause * 2, std::chrono::microseconds(10000));
  }
}

void WriterLock::Unlock() { ::flock(fd_, LOCK_UN); }

}  // namespace exo::storage::internal
