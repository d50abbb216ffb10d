// A fault-injecting SQLite VFS for tests: "the Nth write fails with disk full / an I/O error".
//
// TEST-ONLY infrastructure. The VFS ("exo-fault") is a shim over the VFS that was the default
// when it was registered (normally "unix"): every call is forwarded unchanged, except that the
// write-like calls on open files -- xWrite, xTruncate and xSync, on every file SQLite opens
// through it (main database, WAL, rollback journal, temporary files) -- are counted, and the
// active FaultPlan may make one of them, or all of them from some point on, fail without
// reaching the disk.
//
// The plan and the counters are process-global, shared by every connection and thread using the
// VFS; they are guarded by a mutex, so setting a plan while other threads write is safe (each
// call sees either the old or the new plan). Tests that use the VFS must not run in parallel
// with each other in one process (GoogleTest runs tests sequentially by default).
//
// Usage with the raw C API:
//   sqlite3_open_v2(path, &db, flags, RegisterFaultVfs().value());
//   SetFaultPlan({.fail_after_writes = 3, .kind = FaultKind::kDiskFull});
// Code that opens its connections with the default VFS (storage::internal::Connection passes
// nullptr) can be tested by making this VFS the default with SetFaultVfsAsDefault(true).
#ifndef EXO_STORAGE_INTERNAL_FAULT_VFS_H_
#define EXO_STORAGE_INTERNAL_FAULT_VFS_H_

#include <cstdint>

#include "core/status.h"

namespace exo::storage::internal {

// The name the VFS is registered under (the argument to sqlite3_open_v2 / sqlite3_vfs_find).
inline constexpr const char kFaultVfsName[] = "exo-fault";

// What an injected fault returns to SQLite, and so (as the primary result code) to the caller.
enum class FaultKind {
  // SQLITE_FULL from every failing call: a disk with no space left refuses writes, size changes
  // and syncs alike. (The real unix VFS reports a failed fsync as SQLITE_IOERR_FSYNC; SQLITE_FULL
  // everywhere keeps the expected result code independent of which call was hit.)
  kDiskFull,
  // The extended I/O error the unix VFS reports for a failure of that call:
  // SQLITE_IOERR_WRITE (xWrite), SQLITE_IOERR_TRUNCATE (xTruncate), SQLITE_IOERR_FSYNC (xSync).
  // All have the primary code SQLITE_IOERR.
  kIoError,
};

struct FaultPlan {
  // Number of write-like calls (xWrite, xTruncate, xSync, counted together from the moment the
  // plan is set) that succeed; the next one fails. 0: the first one fails. Negative: nothing
  // fails, calls are only counted. Default: -1.
  int64_t fail_after_writes = -1;
  // Default: kDiskFull.
  FaultKind kind = FaultKind::kDiskFull;
  // true: every write-like call after the first failure fails too (a full disk stays full).
  // false: only that one call fails (a transient error); later calls go through.
  // Default: true.
  bool sticky = true;
};

// Registers the VFS with SQLite once, without making it the default, and returns its name
// (kFaultVfsName). Thread-safe; later calls return the result of the first. Fails only when
// SQLite has no default VFS to wrap or cannot initialise.
StatusOr<const char*> RegisterFaultVfs();

// true: makes the fault VFS SQLite's default, so every sqlite3_open_v2(..., nullptr) in the
// process goes through it (registers it first if needed). false: makes the wrapped VFS the
// default again. Not thread-safe against concurrent sqlite3_open calls; call it in test set-up
// and tear-down. Connections already open keep the VFS they were opened with.
Status SetFaultVfsAsDefault(bool make_default);

// Replaces the active plan and resets the counters (write count, triggered flag, fault count).
void SetFaultPlan(const FaultPlan& plan);
// Equivalent to SetFaultPlan(FaultPlan{}): nothing fails; resets the counters.
void ClearFaultPlan();

// Write-like calls made through the VFS since the last SetFaultPlan/ClearFaultPlan (or since
// start-up), including those that were failed.
int64_t FaultVfsWriteCount();
// Whether the active plan has failed at least one call.
bool FaultVfsTriggered();
// How many calls the active plan has failed (1 for a non-sticky plan that triggered).
int64_t FaultVfsInjectedCount();

// Sets a plan for the lifetime of a scope and clears it on exit, so that a failing assertion in
// a test does not leave the plan active for the next test.
class ScopedFaultPlan {
 public:
  explicit ScopedFaultPlan(const FaultPlan& plan) { SetFaultPlan(plan); }
  ScopedFaultPlan(const ScopedFaultPlan&) = delete;
  ScopedFaultPlan& operator=(const ScopedFaultPlan&) = delete;
  ~ScopedFaultPlan() { ClearFaultPlan(); }
};

}  // namespace exo::storage::internal

#endif  // EXO_STORAGE_INTERNAL_FAULT_VFS_H_
