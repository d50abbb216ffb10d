#include "storage/internal/fault_vfs.h"

#include <sqlite3.h>

#include <algorithm>
#include <mutex>
#include <string>

namespace exo::storage::internal {
namespace {

// ---------------------------------------------------------------------------------------------
// Plan and counters. One mutex for all of it: the decision "does this call fail?" reads the plan
// and advances the counter in one step, so a plan set concurrently applies to whole calls. The
// lock is a leaf (nothing is called while holding it), and SQLite's own I/O dominates its cost.

enum class WriteOp { kWrite, kTruncate, kSync };

struct FaultState {
  std::mutex mutex;
  FaultPlan plan;
  int64_t write_count = 0;
  int64_t injected_count = 0;
};

FaultState& State() {
  static FaultState* const state = new FaultState();  // Never destroyed: used from SQLite's
  return *state;                                      // callbacks until process exit.
}

// Counts one write-like call; returns SQLITE_OK to let it through or the error to report.
int CountAndMaybeFail(WriteOp op) {
  FaultState& state = State();
  std::lock_guard<std::mutex> lock(state.mutex);
  const int64_t index = state.write_count++;  // 0-based index of this call.
  const FaultPlan& plan = state.plan;
  if (plan.fail_after_writes < 0 || index < plan.fail_after_writes) return SQLITE_OK;
  if (!plan.sticky && index != plan.fail_after_writes) return SQLITE_OK;
  ++state.injected_count;
  if (plan.kind == FaultKind::kDiskFull) return SQLITE_FULL;
  switch (op) {
    case WriteOp::kWrite:
      return SQLITE_IOERR_WRITE;
    case WriteOp::kTruncate:
      return SQLITE_IOERR_TRUNCATE;
    case WriteOp::kSync:
      return SQLITE_IOERR_FSYNC;
  }
  return SQLITE_IOERR;
}

// ---------------------------------------------------------------------------------------------
// Files. SQLite allocates szOsFile bytes per file; ours are a FaultFile header followed by the
// wrapped VFS's file object, which is what every forwarded call receives.

struct FaultFile {
  sqlite3_file base;   // pMethods points at one of kIoMethods[]. Must come first.
  sqlite3_file* real;  // The wrapped file, stored right after this header.
};
// The wrapped file follows the header; SQLite's allocations are 8-byte aligned.
static_assert(sizeof(FaultFile) % 8 == 0);

sqlite3_file* Real(sqlite3_file* file) { return reinterpret_cast<FaultFile*>(file)->real; }
const sqlite3_io_methods* RealMethods(sqlite3_file* file) { return Real(file)->pMethods; }

int FileClose(sqlite3_file* file) {
  // The memory belongs to SQLite; only the wrapped file needs closing.
  const int rc = RealMethods(file)->xClose(Real(file));
  file->pMethods = nullptr;
  return rc;
}
int FileRead(sqlite3_file* file, void* buffer, int amount, sqlite3_int64 offset) {
  return RealMethods(file)->xRead(Real(file), buffer, amount, offset);
}
int FileWrite(sqlite3_file* file, const void* buffer, int amount, sqlite3_int64 offset) {
  // A failed call never reaches the disk: the file is left as it was (no torn write).
  const int rc = CountAndMaybeFail(WriteOp::kWrite);
  if (rc != SQLITE_OK) return rc;
  return RealMethods(file)->xWrite(Real(file), buffer, amount, offset);
}
int FileTruncate(sqlite3_file* file, sqlite3_int64 size) {
  const int rc = CountAndMaybeFail(WriteOp::kTruncate);
  if (rc != SQLITE_OK) return rc;
  return RealMethods(file)->xTruncate(Real(file), size);
}
int FileSync(sqlite3_file* file, int flags) {
  // Skipping the real sync does not undo earlier writes: they are in the OS cache and visible to
  // the next reader, as after a real fsync failure. Callers must not read an error from a commit
  // as "the transaction is absent"; only as "it is all there or not there at all".
  const int rc = CountAndMaybeFail(WriteOp::kSync);
  if (rc != SQLITE_OK) return rc;
  return RealMethods(file)->xSync(Real(file), flags);
}
int FileSize(sqlite3_file* file, sqlite3_int64* size) {
  return RealMethods(file)->xFileSize(Real(file), size);
}
int FileLock(sqlite3_file* file, int lock) { return RealMethods(file)->xLock(Real(file), lock); }
int FileUnlock(sqlite3_file* file, int lock) {
  return RealMethods(file)->xUnlock(Real(file), lock);
}
int FileCheckReservedLock(sqlite3_file* file, int* result) {
  return RealMethods(file)->xCheckReservedLock(Real(file), result);
}
int FileControl(sqlite3_file* file, int op, void* arg) {
  // Not counted: SQLITE_FCNTL_SIZE_HINT may extend the file, but SQLite ignores its result, so
  // failing it would consume a fault without any visible effect.
  const int rc = RealMethods(file)->xFileControl(Real(file), op, arg);
  if (op == SQLITE_FCNTL_VFSNAME && rc == SQLITE_OK) {
    // Show the stack ("exo-fault/unix") as other shim VFSes do; %z frees the inner name.
    char** name = static_cast<char**>(arg);
    *name = sqlite3_mprintf("%s/%z", kFaultVfsName, *name);
  }
  return rc;
}
int FileSectorSize(sqlite3_file* file) { return RealMethods(file)->xSectorSize(Real(file)); }
int FileDeviceCharacteristics(sqlite3_file* file) {
  return RealMethods(file)->xDeviceCharacteristics(Real(file));
}

// Version 2: the wal-index (-shm) used by WAL mode. Forwarded, not counted: xShmMap is called at
// the start of every read transaction too, so counting it would make N depend on reads, and the
// wal-index is shared memory rebuilt from the WAL file, not durable data.
int FileShmMap(sqlite3_file* file, int page, int page_size, int extend, void volatile** out) {
  return RealMethods(file)->xShmMap(Real(file), page, page_size, extend, out);
}
int FileShmLock(sqlite3_file* file, int offset, int n, int flags) {
  return RealMethods(file)->xShmLock(Real(file), offset, n, flags);
}
void FileShmBarrier(sqlite3_file* file) { RealMethods(file)->xShmBarrier(Real(file)); }
int FileShmUnmap(sqlite3_file* file, int delete_flag) {
  return RealMethods(file)->xShmUnmap(Real(file), delete_flag);
}

// Version 3: memory-mapped reads (PRAGMA mmap_size). Forwarded rather than hidden by reporting
// version 2: SQLite maps files read-only (this build lacks SQLITE_MMAP_READWRITE), so every
// change still goes through xWrite and is counted, and a store that enables mmap is tested on
// the same read path it uses in production.
int FileFetch(sqlite3_file* file, sqlite3_int64 offset, int amount, void** out) {
  return RealMethods(file)->xFetch(Real(file), offset, amount, out);
}
int FileUnfetch(sqlite3_file* file, sqlite3_int64 offset, void* pointer) {
  return RealMethods(file)->xUnfetch(Real(file), offset, pointer);
}

// Per wrapped file, the table whose iVersion matches that file's methods (capped at 3, the
// highest version this code knows): SQLite only calls the members that version has, and
// those are exactly the ones the wrapped file implements. The unix VFS uses different method
// tables per locking style, so this is decided per file, not per VFS.
constexpr sqlite3_io_methods MakeIoMethods(int version) {
  sqlite3_io_methods methods{};
  methods.iVersion = version;
  methods.xClose = FileClose;
  methods.xRead = FileRead;
  methods.xWrite = FileWrite;
  methods.xTruncate = FileTruncate;
  methods.xSync = FileSync;
  methods.xFileSize = FileSize;
  methods.xLock = FileLock;
  methods.xUnlock = FileUnlock;
  methods.xCheckReservedLock = FileCheckReservedLock;
  methods.xFileControl = FileControl;
  methods.xSectorSize = FileSectorSize;
  methods.xDeviceCharacteristics = FileDeviceCharacteristics;
  if (version >= 2) {
    methods.xShmMap = FileShmMap;
    methods.xShmLock = FileShmLock;
    methods.xShmBarrier = FileShmBarrier;
    methods.xShmUnmap = FileShmUnmap;
  }
  if (version >= 3) {
    methods.xFetch = FileFetch;
    methods.xUnfetch = FileUnfetch;
  }
  return methods;
}
constexpr sqlite3_io_methods kIoMethods[] = {MakeIoMethods(1), MakeIoMethods(2), MakeIoMethods(3)};

// ---------------------------------------------------------------------------------------------
// The VFS. pAppData is the wrapped VFS; everything but xOpen is a plain forward.

sqlite3_vfs* Base(sqlite3_vfs* vfs) { return static_cast<sqlite3_vfs*>(vfs->pAppData); }

int VfsOpen(sqlite3_vfs* vfs, sqlite3_filename name, sqlite3_file* file, int flags,
            int* out_flags) {
  FaultFile* fault_file = reinterpret_cast<FaultFile*>(file);
  fault_file->real = reinterpret_cast<sqlite3_file*>(fault_file + 1);
  fault_file->real->pMethods = nullptr;
  // `name` is passed on unchanged: the unix VFS reads URI parameters stored after it.
  const int rc = Base(vfs)->xOpen(Base(vfs), name, fault_file->real, flags, out_flags);
  const sqlite3_io_methods* real_methods = fault_file->real->pMethods;
  // Even a failed open must be closed when it set pMethods (sqlite3_io_methods contract), so wrap
  // whenever the wrapped file has methods and leave ours null otherwise.
  if (real_methods == nullptr) {
    file->pMethods = nullptr;
  } else {
    const int version = std::clamp(real_methods->iVersion, 1, 3);
    file->pMethods = &kIoMethods[version - 1];
  }
  return rc;
}
int VfsDelete(sqlite3_vfs* vfs, const char* name, int sync_dir) {
  // Not counted: deleting a file needs no space.
  return Base(vfs)->xDelete(Base(vfs), name, sync_dir);
}
int VfsAccess(sqlite3_vfs* vfs, const char* name, int flags, int* result) {
  return Base(vfs)->xAccess(Base(vfs), name, flags, result);
}
int VfsFullPathname(sqlite3_vfs* vfs, const char* name, int size, char* out) {
  return Base(vfs)->xFullPathname(Base(vfs), name, size, out);
}
void* VfsDlOpen(sqlite3_vfs* vfs, const char* filename) {
  return Base(vfs)->xDlOpen(Base(vfs), filename);
}
void VfsDlError(sqlite3_vfs* vfs, int size, char* message) {
  Base(vfs)->xDlError(Base(vfs), size, message);
}
void (*VfsDlSym(sqlite3_vfs* vfs, void* handle, const char* symbol))(void) {
  return Base(vfs)->xDlSym(Base(vfs), handle, symbol);
}
void VfsDlClose(sqlite3_vfs* vfs, void* handle) { Base(vfs)->xDlClose(Base(vfs), handle); }
int VfsRandomness(sqlite3_vfs* vfs, int size, char* out) {
  return Base(vfs)->xRandomness(Base(vfs), size, out);
}
int VfsSleep(sqlite3_vfs* vfs, int microseconds) {
  return Base(vfs)->xSleep(Base(vfs), microseconds);
}
int VfsCurrentTime(sqlite3_vfs* vfs, double* julian_day) {
  return Base(vfs)->xCurrentTime(Base(vfs), julian_day);
}
int VfsGetLastError(sqlite3_vfs* vfs, int size, char* out) {
  return Base(vfs)->xGetLastError(Base(vfs), size, out);
}
int VfsCurrentTimeInt64(sqlite3_vfs* vfs, sqlite3_int64* julian_day_ms) {
  return Base(vfs)->xCurrentTimeInt64(Base(vfs), julian_day_ms);
}
int VfsSetSystemCall(sqlite3_vfs* vfs, const char* name, sqlite3_syscall_ptr call) {
  return Base(vfs)->xSetSystemCall(Base(vfs), name, call);
}
sqlite3_syscall_ptr VfsGetSystemCall(sqlite3_vfs* vfs, const char* name) {
  return Base(vfs)->xGetSystemCall(Base(vfs), name);
}
const char* VfsNextSystemCall(sqlite3_vfs* vfs, const char* name) {
  return Base(vfs)->xNextSystemCall(Base(vfs), name);
}

// Builds the shim over `base`. The VFS structure has the same version as the wrapped one (capped
// at 3), so the optional members SQLite may call are exactly those `base` provides.
sqlite3_vfs MakeFaultVfs(sqlite3_vfs* base) {
  sqlite3_vfs vfs{};
  vfs.iVersion = std::min(base->iVersion, 3);
  vfs.szOsFile = static_cast<int>(sizeof(FaultFile)) + base->szOsFile;
  vfs.mxPathname = base->mxPathname;
  vfs.zName = kFaultVfsName;
  vfs.pAppData = base;
  vfs.xOpen = VfsOpen;
  vfs.xDelete = VfsDelete;
  vfs.xAccess = VfsAccess;
  vfs.xFullPathname = VfsFullPathname;
  vfs.xDlOpen = base->xDlOpen != nullptr ? VfsDlOpen : nullptr;
  vfs.xDlError = base->xDlError != nullptr ? VfsDlError : nullptr;
  vfs.xDlSym = base->xDlSym != nullptr ? VfsDlSym : nullptr;
  vfs.xDlClose = base->xDlClose != nullptr ? VfsDlClose : nullptr;
  vfs.xRandomness = VfsRandomness;
  vfs.xSleep = VfsSleep;
  vfs.xCurrentTime = VfsCurrentTime;
  vfs.xGetLastError = base->xGetLastError != nullptr ? VfsGetLastError : nullptr;
  if (vfs.iVersion >= 2 && base->xCurrentTimeInt64 != nullptr) {
    vfs.xCurrentTimeInt64 = VfsCurrentTimeInt64;
  }
  if (vfs.iVersion >= 3) {
    vfs.xSetSystemCall = base->xSetSystemCall != nullptr ? VfsSetSystemCall : nullptr;
    vfs.xGetSystemCall = base->xGetSystemCall != nullptr ? VfsGetSystemCall : nullptr;
    vfs.xNextSystemCall = base->xNextSystemCall != nullptr ? VfsNextSystemCall : nullptr;
  }
  return vfs;
}

struct Registration {
  Status status;
  sqlite3_vfs* vfs = nullptr;   // Ours, once registered; lives until process exit.
  sqlite3_vfs* base = nullptr;  // The VFS it wraps (the default at registration time).
};

const Registration& Register() {
  static const Registration* const registration = [] {
    auto* result = new Registration();
    const int init_rc = sqlite3_initialize();
    if (init_rc != SQLITE_OK) {
      result->status =
          InternalError(std::string("sqlite3_initialize failed: ") + sqlite3_errstr(init_rc));
      return result;
    }
    sqlite3_vfs* base = sqlite3_vfs_find(nullptr);
    if (base == nullptr) {
      result->status = InternalError("SQLite has no default VFS to wrap");
      return result;
    }
    // SQLite keeps the pointer, so the structure must outlive every connection: leak it.
    auto* vfs = new sqlite3_vfs(MakeFaultVfs(base));
    const int rc = sqlite3_vfs_register(vfs, /*makeDflt=*/0);
    if (rc != SQLITE_OK) {
      delete vfs;
      result->status = InternalError(std::string("cannot register VFS '") + kFaultVfsName +
                                     "': " + sqlite3_errstr(rc));
      return result;
    }
    result->vfs = vfs;
    result->base = base;
    return result;
  }();
  return *registration;
}

}  // namespace

StatusOr<const char*> RegisterFaultVfs() {
  const Registration& registration = Register();
  if (!registration.status.ok()) return registration.status;
  return registration.vfs->zName;
}

Status SetFaultVfsAsDefault(bool make_default) {
  const Registration& registration = Register();
  EXO_RETURN_IF_ERROR(registration.status);
  // Registering an already registered VFS only moves it in SQLite's list; makeDflt=1 puts it at
  // the head, which is what sqlite3_vfs_find(nullptr) returns.
  const int rc =
      sqlite3_vfs_register(make_default ? registration.vfs : registration.base, /*makeDflt=*/1);
  if (rc != SQLITE_OK) {
    return InternalError(std::string("cannot change the default VFS: ") + sqlite3_errstr(rc));
  }
  return Status::Ok();
}

void SetFaultPlan(const FaultPlan& plan) {
  FaultState& state = State();
  std::lock_guard<std::mutex> lock(state.mutex);
  state.plan = plan;
  state.write_count = 0;
  state.injected_count = 0;
}

void ClearFaultPlan() { SetFaultPlan(FaultPlan{}); }

int64_t FaultVfsWriteCount() {
  FaultState& state = State();
  std::lock_guard<std::mutex> lock(state.mutex);
  return state.write_count;
}

bool FaultVfsTriggered() { return FaultVfsInjectedCount() > 0; }

int64_t FaultVfsInjectedCount() {
  FaultState& state = State();
  std::lock_guard<std::mutex> lock(state.mutex);
  return state.injected_count;
}

}  // namespace exo::storage::internal
