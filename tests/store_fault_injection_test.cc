// Fault injection (issue 4): through the fault VFS (storage/internal/fault_vfs.h) the Nth
// write-like file operation fails -- disk full or I/O error, sticky or transient -- while a session
// is begun, a chunk appended and the session committed, for every N until an attempt gets through
// untouched. Each failing call must return an error (not crash), and the file, reopened through
// the default VFS, must pass Check(kFull) with the earlier version intact and the new one complete
// or absent.
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <ostream>
#include <string>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "storage/internal/fault_vfs.h"
#include "storage/map_store.h"
#include "tests/store_reliability.h"
#include "tests/store_test_data.h"

namespace exo::testing {
namespace {

namespace fs = std::filesystem;
using storage::CheckLevel;
using storage::MapStore;
using storage::SessionRecord;
using storage::VersionRecord;

using storage::internal::FaultKind;
using storage::internal::FaultPlan;

struct FaultCase {
  FaultKind kind;
  bool sticky;
};

std::string FaultCaseName(const FaultCase& fault) {
  return std::string(fault.kind == FaultKind::kDiskFull ? "DiskFull" : "IoError") +
         (fault.sticky ? "Sticky" : "Transient");
}
std::string FaultCaseParamName(const ::testing::TestParamInfo<FaultCase>& info) {
  return FaultCaseName(info.param);
}
// For GoogleTest's and ctest's test names (instead of the struct's raw bytes).
void PrintTo(const FaultCase& fault, std::ostream* out) { *out << FaultCaseName(fault); }

class FaultInjectionTest : public StoreReliabilityTest,
                           public ::testing::WithParamInterface<FaultCase> {
 protected:
  static constexpr int kMaxFaultIndex = 400;  // Far above the writes of one attempt (~30-60).
  static constexpr char kMap[] = "faulty";
  const ChunkShape shape_{.keyframes_per_chunk = 3, .color_bytes = 1500, .depth_bytes = 700};

  void SetUp() override {
    StoreReliabilityTest::SetUp();
    StatusOr<const char*> vfs = storage::internal::RegisterFaultVfs();
    EXO_ASSERT_OK(vfs);
    vfs_ = *vfs;
    storage::internal::ClearFaultPlan();
  }
  void TearDown() override {
    storage::internal::ClearFaultPlan();
    StoreReliabilityTest::TearDown();
  }

  StatusOr<std::unique_ptr<MapStore>> OpenFaulty() {
    storage::SqliteMapStoreOptions options;
    options.vfs = vfs_;
    return storage::OpenSqliteMapStore(Path("map.db"), options);
  }

  // Through the default VFS: the file as the next process would see it. Checks the store and
  // that every version in `known` (id -> fingerprint) is unchanged; adds new versions to it.
  // Returns how many versions are new.
  int VerifyAndLearn(std::map<int64_t, std::string>* known) {
    StatusOr<std::unique_ptr<MapStore>> opened = storage::OpenSqliteMapStore(Path("map.db"));
    EXO_EXPECT_OK(opened);
    if (!opened.ok()) return -1;
    MapStore* store = opened->get();
    const std::vector<std::string> problems = CheckProblems(store, CheckLevel::kFull);
    EXPECT_TRUE(problems.empty()) << Join(problems);
    StatusOr<storage::MapSummary> map = store->FindMap(kMap);
    EXO_EXPECT_OK(map);
    if (!map.ok()) return -1;
    const std::vector<std::string> version_problems = CheckAllVersions(store, map->id);
    EXPECT_TRUE(version_problems.empty()) << Join(version_problems);
    StatusOr<std::vector<VersionRecord>> versions = store->ListVersions(map->id);
    EXO_EXPECT_OK(versions);
    if (!versions.ok()) return -1;
    int added = 0;
    for (const VersionRecord& v : *versions) {
      StatusOr<std::string> fingerprint = VersionFingerprint(store, map->id, v.id);
      EXO_EXPECT_OK(fingerprint);
      if (!fingerprint.ok()) continue;
      auto [it, inserted] = known->emplace(v.id, *fingerprint);
      if (inserted) {
        ++added;
      } else {
        EXPECT_EQ(it->second, *fingerprint) << "version " << v.id << " changed";
      }
    }
    EXPECT_EQ(versions->size(), known->size()) << "a version disappeared";
    // Sessions that a fault left open hold whole chunks only (AppendChunk is atomic).
    StatusOr<std::vector<SessionRecord>> sessions = store->ListSessions(map->id);
    EXO_EXPECT_OK(sessions);
    if (sessions.ok()) {
      for (const SessionRecord& s : *sessions) {
        EXPECT_EQ(s.keyframe_count, s.chunk_count * shape_.keyframes_per_chunk)
            << "session " << s.id << " holds a partial chunk";
      }
    }
    return added;
  }

  std::string vfs_;
};

// The expected StatusCode of a failed write: SQLITE_FULL is ResourceExhausted
// (storage/internal/sqlite_db.cc); an I/O error has no closer code than Internal.
StatusCode ExpectedCode(FaultKind kind) {
  return kind == FaultKind::kDiskFull ? StatusCode::kResourceExhausted : StatusCode::kInternal;
}

TEST_P(FaultInjectionTest, NthWriteFailsCleanlyAndNewVersionIsCompleteOrAbsent) {
  const FaultCase fault = GetParam();
  {
    StatusOr<std::unique_ptr<MapStore>> store = OpenFaulty();
    EXO_ASSERT_OK(store);
    StatusOr<std::pair<int64_t, int64_t>> good = WriteSession(store->get(), kMap, 1, shape_);
    EXO_ASSERT_OK(good);
  }
  // Every attempt starts from this file (closed, WAL folded in): the same state, so the same
  // sequence of write calls, and the loop ends exactly when N passes their number. (Stacking the
  // attempts would grow every commit's copy of its parent and chase N forever.)
  const std::string db = Path("map.db");
  ASSERT_FALSE(fs::exists(db + "-wal") && fs::file_size(db + "-wal") > 0);
  const std::string base = ReadFile(db);
  std::map<int64_t, std::string> base_versions;
  ASSERT_EQ(VerifyAndLearn(&base_versions), 1);

  bool succeeded_untouched = false;
  int failed_attempts = 0;
  int versions_despite_error = 0;  // The commit reported an error but its version is there.
  int retries = 0;
  int64_t writes_of_clean_attempt = 0;
  for (int n = 0; n < kMaxFaultIndex && !succeeded_untouched; ++n) {
    SCOPED_TRACE("fault at write " + std::to_string(n));
    fs::remove(db + "-wal");
    fs::remove(db + "-shm");
    WriteFile(db, base);
    StatusOr<std::unique_ptr<MapStore>> opened = OpenFaulty();  // Before the plan: no fault.
    EXO_ASSERT_OK(opened);
    MapStore* store = opened->get();
    storage::internal::SetFaultPlan(
        FaultPlan{.fail_after_writes = n, .kind = fault.kind, .sticky = fault.sticky});

    // The device's sequence. With a sticky fault it stops at the first error (the disk stays
    // full); with a transient one it retries the failed call once, as a resuming device does.
    Status first_error;
    bool commit_failed = false;
    const auto attempt = [&](const auto& call) {
      Status status = call();
      if (status.ok()) return true;
      if (first_error.ok()) first_error = status;
      if (fault.sticky) return false;
      ++retries;
      status = call();
      EXO_EXPECT_OK(status) << "retry after a transient fault: " << status.ToString();
      return status.ok();
    };
    int64_t session = 0;
    std::optional<int64_t> version;
    bool ok = attempt([&] {
      StatusOr<int64_t> begun = store->BeginSession(kMap, {});
      if (begun.ok()) session = *begun;
      return begun.ok() ? Status::Ok() : begun.status();
    });
    ok = ok && attempt([&] {
           return store->AppendChunk(session, testing::MakeChunk(session, 0, shape_));
         });
    ok = ok && attempt([&] {
           StatusOr<int64_t> committed = store->CommitSession(session, {});
           if (committed.ok()) version = *committed;
           if (!committed.ok()) commit_failed = true;
           return committed.ok() ? Status::Ok() : committed.status();
         });
    const bool triggered = storage::internal::FaultVfsTriggered();
    const int64_t writes = storage::internal::FaultVfsWriteCount();
    storage::internal::ClearFaultPlan();
    opened->reset();  // Close with the fault gone (the close checkpoints the WAL).

    if (!triggered) {
      ASSERT_TRUE(ok && first_error.ok()) << first_error.ToString();
      succeeded_untouched = true;
      writes_of_clean_attempt = writes;
    } else {
      ++failed_attempts;
      // The fault must surface as an error of the call that hit it, with SQLite's code mapped.
      ASSERT_FALSE(first_error.ok()) << "a write failed but every call returned OK";
      EXPECT_EQ(first_error.code(), ExpectedCode(fault.kind)) << first_error.ToString();
      if (!fault.sticky) {
        EXPECT_TRUE(ok) << "the retried call did not recover";
      }
    }
    std::map<int64_t, std::string> known = base_versions;
    const int added = VerifyAndLearn(&known);
    ASSERT_GE(added, 0);
    if (ok) {
      EXPECT_EQ(added, 1) << "the successful commit's version " << version.value_or(-1);
    } else {
      EXPECT_LE(added, 1);
      // A commit whose WAL frames reached the OS before its fsync "failed" is complete on disk:
      // allowed (complete or absent), and counted to show it happens.
      if (added == 1) {
        EXPECT_TRUE(commit_failed);
        ++versions_despite_error;
      }
    }
    if (::testing::Test::HasFatalFailure()) return;
  }
  ASSERT_TRUE(succeeded_untouched) << "no attempt got past " << kMaxFaultIndex << " writes";
  // Every write call of the attempt was failed once: attempts 0..W-1 hit one, attempt W none.
  EXPECT_EQ(failed_attempts, writes_of_clean_attempt);
  // Each of BeginSession, AppendChunk and CommitSession writes and syncs the WAL at least once.
  EXPECT_GE(failed_attempts, 6);
  std::printf(
      "[fault %s] %d failed attempts, clean attempt made %lld write calls, %d retries, %d "
      "versions present despite a commit error\n",
      FaultCaseName(fault).c_str(), failed_attempts,
      static_cast<long long>(writes_of_clean_attempt), retries, versions_despite_error);
}

INSTANTIATE_TEST_SUITE_P(Faults, FaultInjectionTest,
                         ::testing::Values(FaultCase{FaultKind::kDiskFull, true},
                                           FaultCase{FaultKind::kIoError, true},
                                           FaultCase{FaultKind::kDiskFull, false},
                                           FaultCase{FaultKind::kIoError, false}),
                         FaultCaseParamName);

}  // namespace
}  // namespace exo::testing
