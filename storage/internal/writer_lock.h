// A cross-process writer lock for one store file: an advisory flock on "<store>-writer".
//
// Why: SQLite 3.40 (Debian 12) has the WAL-reset race (fixed in 3.51.3): a store can be corrupted
// when two connections checkpoint and write at the same moment. Within a process the store
// funnels every write and checkpoint through one writer connection; this lock extends that to
// other processes (e.g. `exosense db gc` while `exosense serve` runs), so at any moment at most
// one connection in the whole system writes or checkpoints. Readers never take it: read-only
// connections cannot checkpoint.
#ifndef EXO_STORAGE_INTERNAL_WRITER_LOCK_H_
#define EXO_STORAGE_INTERNAL_WRITER_LOCK_H_

#include <string>

#include "core/status.h"

namespace exo::storage::internal {

class WriterLock {
 public:
  // Opens (creating) the lock file beside `store_path`. Does not lock.
  static StatusOr<WriterLock> Open(const std::string& store_path);
  WriterLock(WriterLock&& other) noexcept;
  WriterLock& operator=(WriterLock&& other) noexcept;
  WriterLock(const WriterLock&) = delete;
  WriterLock& operator=(const WriterLock&) = delete;
  ~WriterLock();

  // Takes the lock, waiting up to `timeout_ms` for another process to release it (Unavailable
  // after that). Not reentrant: the caller serialises its own threads.
  Status Lock(int timeout_ms);
  void Unlock();

 private:
  WriterLock(int fd, std::string path) : fd_(fd), path_(std::move(path)) {}
  int fd_ = -1;
  std::string path_;
};

}  // namespace exo::storage::internal

#endif  // EXO_STORAGE_INTERNAL_WRITER_LOCK_H_
