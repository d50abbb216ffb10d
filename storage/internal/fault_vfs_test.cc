#include "storage/internal/fault_vfs.h"

#include <sqlite3.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::storage::internal {
namespace {

namespace fs = std::filesystem;

constexpr int kBaseRows = 24;         // Committed before any fault; batch 0.
constexpr int kInsertedRows = 8;      // Per faulted transaction; batch N + 1.
constexpr int kMaxFaultIndex = 2000;  // Far above the ~40 write-like calls of one transaction.

int PrimaryCode(int rc) { return rc & 0xff; }

int ExpectedPrimaryCode(FaultKind kind) {
  return kind == FaultKind::kDiskFull ? SQLITE_FULL : SQLITE_IOERR;
}

std::string KindName(FaultKind kind) {
  return kind == FaultKind::kDiskFull ? "DiskFull" : "IoError";
}

int Exec(sqlite3* db, const std::string& sql) {
  return sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr);
}

// First column of the first row as text; "<error: ...>" or "<no row>" otherwise.
std::string QueryText(sqlite3* db, const std::string& sql) {
  sqlite3_stmt* stmt = nullptr;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr) != SQLITE_OK) {
    return std::string("<error: ") + sqlite3_errmsg(db) + ">";
  }
  std::string result = "<no row>";
  const int rc = sqlite3_step(stmt);
  if (rc == SQLITE_ROW) {
    const unsigned char* text = sqlite3_column_text(stmt, 0);
    result = text == nullptr ? "<null>" : reinterpret_cast<const char*>(text);
  } else if (rc != SQLITE_DONE) {
    result = std::string("<error: ") + sqlite3_errmsg(db) + ">";
  }
  sqlite3_finalize(stmt);
  return result;
}

// The whole table as one string, so "previous version intact" compares every byte.
std::string Fingerprint(sqlite3* db) {
  return QueryText(db,
                   "SELECT count(*) || '|' || coalesce(group_concat(id || ':' || batch || ':' || "
                   "hex(payload), ','), '') FROM (SELECT * FROM kv ORDER BY id)");
}

int64_t RowsOfBatch(sqlite3* db, int batch) {
  return std::stoll(
      QueryText(db, "SELECT count(*) FROM kv WHERE batch = " + std::to_string(batch)));
}

// The statements of the transaction under test: it rewrites and deletes committed rows (so a
// torn commit would damage the previous version) and inserts rows larger than a quarter page.
std::vector<std::string> TransactionBody(int batch) {
  const std::string b = std::to_string(batch);
  return {
      "UPDATE kv SET payload = randomblob(900) WHERE batch = 0 AND id % 3 = 0",
      "DELETE FROM kv WHERE batch = 0 AND id % 5 = 0",
      "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < " +
          std::to_string(kInsertedRows) + ") INSERT INTO kv (batch, payload) SELECT " + b +
          ", randomblob(1200) FROM n",
  };
}

// Outcome of running BEGIN; body; COMMIT the way a careful client does: stop at the first error
// and roll back if SQLite left the transaction open.
struct TxnResult {
  int rc = SQLITE_OK;      // First failing statement's result code, or SQLITE_OK.
  bool at_commit = false;  // Whether that statement was the COMMIT.
  std::string error;       // Its statement and message.
};

TxnResult RunTransaction(sqlite3* db, int batch) {
  std::vector<std::string> statements = {"BEGIN IMMEDIATE"};
  for (std::string& sql : TransactionBody(batch)) statements.push_back(std::move(sql));
  statements.push_back("COMMIT");
  TxnResult result;
  for (const std::string& sql : statements) {
    const int rc = Exec(db, sql);
    if (rc != SQLITE_OK) {
      result.rc = rc;
      result.at_commit = sql == "COMMIT";
      result.error = sql.substr(0, 30) + ": " + sqlite3_errmsg(db);
      break;
    }
  }
  // A failed COMMIT may leave the transaction open; ROLLBACK then may fail too if SQLite already
  // rolled back, which is harmless (sqlite.org/lang_transaction.html).
  if (!sqlite3_get_autocommit(db)) Exec(db, "ROLLBACK");
  return result;
}

class FaultVfsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto vfs = RegisterFaultVfs();
    EXO_ASSERT_OK(vfs);
    vfs_ = *vfs;
    ClearFaultPlan();
    std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    for (char& c : name) {
      if (c == '/') c = '_';
    }
    dir_ = fs::temp_directory_path() /
           ("exo_fault_vfs_test_" + std::to_string(::getpid()) + "_" + name);
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "crash");
    path_ = (dir_ / "map.db").string();
  }
  void TearDown() override {
    ClearFaultPlan();
    // In case a test that made the fault VFS the default stopped early.
    EXO_EXPECT_OK(SetFaultVfsAsDefault(false));
    fs::remove_all(dir_);
  }

  // Opens path_ through `vfs` (nullptr: SQLite's default) in WAL mode with synchronous=FULL.
  // cache_pages bounds the page cache, so that large transactions spill to the WAL before COMMIT.
  sqlite3* Open(const char* vfs, int cache_pages = 2000) {
    sqlite3* db = nullptr;
    const int rc =
        sqlite3_open_v2(path_.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, vfs);
    EXPECT_EQ(rc, SQLITE_OK) << sqlite3_errmsg(db);
    sqlite3_extended_result_codes(db, 1);
    EXPECT_EQ(QueryText(db, "PRAGMA journal_mode = WAL"), "wal");
    EXPECT_EQ(Exec(db, "PRAGMA synchronous = FULL"), SQLITE_OK);
    EXPECT_EQ(Exec(db, "PRAGMA cache_size = " + std::to_string(cache_pages)), SQLITE_OK);
    return db;
  }

  // Creates the table with kBaseRows committed rows (batch 0) through the default VFS and returns
  // the connection, still open. While it stays open, closing another connection does not
  // checkpoint or delete the WAL, as in the store's connection pool.
  sqlite3* CreateBaseDatabase() {
    sqlite3* db = Open(nullptr);
    EXPECT_EQ(Exec(db,
                   "CREATE TABLE kv (id INTEGER PRIMARY KEY, batch INTEGER NOT NULL, "
                   "payload BLOB NOT NULL);"
                   "CREATE INDEX kv_batch ON kv (batch);"
                   "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < " +
                       std::to_string(kBaseRows) +
                       ") INSERT INTO kv (batch, payload) SELECT 0, randomblob(700) FROM n"),
              SQLITE_OK)
        << sqlite3_errmsg(db);
    return db;
  }

  // Copies the database and its WAL as they are now (the OS's view, which is what survives the
  // process being killed; a power cut is not modelled) and opens the copy read-only through the
  // default VFS, so that it recovers from the WAL exactly as the next process would.
  sqlite3* OpenCrashCopy() {
    const fs::path crash = dir_ / "crash";
    fs::remove_all(crash);
    fs::create_directories(crash);
    for (const char* suffix : {"", "-wal"}) {
      const fs::path from = path_ + suffix;
      if (fs::exists(from)) fs::copy_file(from, crash / ("map.db" + std::string(suffix)));
    }
    sqlite3* db = nullptr;
    const std::string copy = (crash / "map.db").string();
    EXPECT_EQ(sqlite3_open_v2(copy.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK)
        << sqlite3_errmsg(db);
    return db;
  }

  // Checks the file through a new connection on the default VFS: structurally sound and holding
  // exactly `expected`.
  void ExpectStoredState(const std::string& expected) {
    sqlite3* db = Open(nullptr);
    EXPECT_EQ(QueryText(db, "PRAGMA integrity_check"), "ok");
    EXPECT_EQ(Fingerprint(db), expected);
    sqlite3_close(db);
  }

  const char* vfs_ = nullptr;
  fs::path dir_;
  std::string path_;
};

TEST_F(FaultVfsTest, WithoutPlanForwardsAndCounts) {
  sqlite3* db = Open(vfs_);
  char* vfs_name = nullptr;
  ASSERT_EQ(sqlite3_file_control(db, "main", SQLITE_FCNTL_VFSNAME, &vfs_name), SQLITE_OK);
  EXPECT_EQ(std::string(vfs_name), std::string(kFaultVfsName) + "/unix");
  sqlite3_free(vfs_name);

  ASSERT_EQ(Exec(db, "CREATE TABLE t (x)"), SQLITE_OK) << sqlite3_errmsg(db);
  const int64_t after_create = FaultVfsWriteCount();
  EXPECT_GT(after_create, 0);
  ASSERT_EQ(Exec(db, "INSERT INTO t VALUES (1), (2), (3)"), SQLITE_OK) << sqlite3_errmsg(db);
  EXPECT_GT(FaultVfsWriteCount(), after_create);
  EXPECT_FALSE(FaultVfsTriggered());
  EXPECT_EQ(FaultVfsInjectedCount(), 0);
  EXPECT_EQ(QueryText(db, "SELECT sum(x) FROM t"), "6");
  sqlite3_close(db);

  ClearFaultPlan();
  EXPECT_EQ(FaultVfsWriteCount(), 0);
  sqlite3* plain = Open(nullptr);
  EXPECT_EQ(QueryText(plain, "SELECT sum(x) FROM t"), "6");
  sqlite3_close(plain);
  EXPECT_EQ(FaultVfsWriteCount(), 0) << "a connection on the default VFS went through the shim";
}

TEST_F(FaultVfsTest, FirstWriteFailsWithDiskFull) {
  sqlite3* db = Open(vfs_);
  ScopedFaultPlan plan({.fail_after_writes = 0, .kind = FaultKind::kDiskFull});
  EXPECT_EQ(PrimaryCode(Exec(db, "CREATE TABLE t (x)")), SQLITE_FULL);
  EXPECT_TRUE(FaultVfsTriggered());
  sqlite3_close(db);
}

TEST_F(FaultVfsTest, MemoryMappedReadsAreForwarded) {
  // Exercises xFetch/xUnfetch (io methods version 3): after a TRUNCATE checkpoint the WAL is
  // empty, so a connection with a cold cache reads every page from the mapped database file.
  sqlite3* writer = Open(vfs_);
  ASSERT_EQ(Exec(writer,
                 "CREATE TABLE t (x); WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 "
                 "FROM n WHERE i < 5000) INSERT INTO t SELECT i FROM n"),
            SQLITE_OK)
      << sqlite3_errmsg(writer);
  ASSERT_EQ(sqlite3_wal_checkpoint_v2(writer, "main", SQLITE_CHECKPOINT_TRUNCATE, nullptr, nullptr),
            SQLITE_OK);
  sqlite3* reader = Open(vfs_);
  ASSERT_EQ(QueryText(reader, "PRAGMA mmap_size = 1048576"), "1048576");
  EXPECT_EQ(QueryText(reader, "SELECT sum(x) FROM t"), "12502500");
  EXPECT_EQ(QueryText(reader, "PRAGMA integrity_check"), "ok");
  sqlite3_close(reader);
  sqlite3_close(writer);
}

class FaultVfsKindTest : public FaultVfsTest, public ::testing::WithParamInterface<FaultKind> {};

// The Nth write-like call fails, for every N until the transaction fits. The caller gets the
// injected error; the connection that saw it, a new connection and a copy of the files taken at
// the moment of the error (a crash) all find the previous version intact.
TEST_P(FaultVfsKindTest, NthWriteFailsAndPreviousVersionSurvives) {
  const FaultKind kind = GetParam();
  sqlite3* keeper = CreateBaseDatabase();
  const std::string base = Fingerprint(keeper);
  // The ids a committed transaction leaves (the same for every batch: it deletes the same rows
  // and appends after the same last id), computed on the keeper and rolled back.
  ASSERT_EQ(Exec(keeper, "BEGIN"), SQLITE_OK);
  for (const std::string& sql : TransactionBody(1)) {
    ASSERT_EQ(Exec(keeper, sql), SQLITE_OK) << sqlite3_errmsg(keeper);
  }
  const std::string committed_ids = QueryText(keeper, "SELECT group_concat(id) FROM kv");
  ASSERT_EQ(Exec(keeper, "ROLLBACK"), SQLITE_OK);
  ASSERT_NE(committed_ids, QueryText(keeper, "SELECT group_concat(id) FROM kv"));

  int failures = 0;
  int failures_at_commit = 0;
  int replayed_after_crash = 0;
  bool committed = false;
  for (int n = 0; n <= kMaxFaultIndex; ++n) {
    SCOPED_TRACE("fail_after_writes = " + std::to_string(n));
    const int batch = n + 1;
    sqlite3* db = Open(vfs_, /*cache_pages=*/4);
    SetFaultPlan({.fail_after_writes = n, .kind = kind, .sticky = true});
    const TxnResult result = RunTransaction(db, batch);
    const bool triggered = FaultVfsTriggered();
    if (result.rc == SQLITE_OK) {
      ClearFaultPlan();
      EXPECT_FALSE(triggered) << "a fault was injected but the transaction reported success";
      EXPECT_EQ(RowsOfBatch(db, batch), kInsertedRows);
      EXPECT_EQ(QueryText(db, "SELECT group_concat(id) FROM kv"), committed_ids);
      committed = true;
      sqlite3_close(db);
      break;
    }
    ++failures;
    if (result.at_commit) ++failures_at_commit;
    EXPECT_TRUE(triggered) << result.error;
    EXPECT_EQ(PrimaryCode(result.rc), ExpectedPrimaryCode(kind)) << result.error;

    // Crash now, with the disk still full. The transaction must be atomic. It may be present:
    // when the fault hit the fsync that ends the commit, the commit frame is already in the WAL
    // file and recovery replays it -- an fsync error means "durability unknown", not "absent".
    sqlite3* crash = OpenCrashCopy();
    EXPECT_EQ(QueryText(crash, "PRAGMA integrity_check"), "ok");
    if (RowsOfBatch(crash, batch) == 0) {
      EXPECT_EQ(Fingerprint(crash), base) << result.error;
    } else {
      ++replayed_after_crash;
      EXPECT_EQ(RowsOfBatch(crash, batch), kInsertedRows) << result.error;
      EXPECT_EQ(QueryText(crash, "SELECT group_concat(id) FROM kv"), committed_ids);
    }
    sqlite3_close(crash);

    // Without a crash, the failed transaction is absent: for the connection that saw the error
    // (after its rollback) and for a new one, once space is back.
    ClearFaultPlan();
    EXPECT_EQ(Fingerprint(db), base);
    sqlite3_close(db);
    ExpectStoredState(base);
  }
  EXPECT_TRUE(committed) << "no transaction completed within " << kMaxFaultIndex << " writes";
  // Enough distinct failure points: the 4-page cache spills to the WAL inside the statements,
  // the rest is written by COMMIT.
  EXPECT_GT(failures, 20);
  EXPECT_GT(failures_at_commit, 0);
  EXPECT_GT(failures - failures_at_commit, 0) << "no fault hit a cache spill";
  // Exactly one failure point, the commit's WAL fsync, leaves a complete transaction behind.
  EXPECT_EQ(replayed_after_crash, 1);
  sqlite3_close(keeper);

  // Everything closed (the last close checkpoints into the database file) and reopened.
  sqlite3* db = Open(nullptr);
  EXPECT_EQ(QueryText(db, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(RowsOfBatch(db, failures + 1), kInsertedRows);
  EXPECT_EQ(QueryText(db, "SELECT count(*) FROM kv WHERE batch NOT IN (0, " +
                              std::to_string(failures + 1) + ")"),
            "0");
  sqlite3_close(db);
}

// A checkpoint copies committed pages from the WAL into the database file: the riskiest writes.
// Failing any of them (or the syncs, or the WAL truncation) must leave the committed data
// readable, both live and after a crash at that point.
TEST_P(FaultVfsKindTest, FailedCheckpointKeepsCommittedData) {
  const FaultKind kind = GetParam();
  sqlite3* keeper = CreateBaseDatabase();
  const std::string base = Fingerprint(keeper);
  ASSERT_GT(fs::file_size(path_ + "-wal"), 0u);

  int failures = 0;
  bool checkpointed = false;
  for (int n = 0; n <= kMaxFaultIndex && !checkpointed; ++n) {
    SCOPED_TRACE("fail_after_writes = " + std::to_string(n));
    sqlite3* db = Open(vfs_);
    SetFaultPlan({.fail_after_writes = n, .kind = kind, .sticky = true});
    const int rc =
        sqlite3_wal_checkpoint_v2(db, "main", SQLITE_CHECKPOINT_TRUNCATE, nullptr, nullptr);
    if (rc == SQLITE_OK) {
      EXPECT_FALSE(FaultVfsTriggered());
      checkpointed = true;
    } else {
      ++failures;
      EXPECT_EQ(PrimaryCode(rc), ExpectedPrimaryCode(kind)) << sqlite3_errmsg(db);
      sqlite3* crash = OpenCrashCopy();
      EXPECT_EQ(QueryText(crash, "PRAGMA integrity_check"), "ok");
      EXPECT_EQ(Fingerprint(crash), base);
      sqlite3_close(crash);
    }
    ClearFaultPlan();
    EXPECT_EQ(Fingerprint(db), base);
    sqlite3_close(db);
    ExpectStoredState(base);
  }
  EXPECT_TRUE(checkpointed);
  EXPECT_GT(failures, 3);  // Page writes, database fsync, WAL truncation.
  EXPECT_EQ(fs::file_size(path_ + "-wal"), 0u);
  sqlite3_close(keeper);
}

// A transient fault fails one call; the client's retry of the whole transaction on the same
// connection then succeeds, and the result holds the retried rows exactly once.
TEST_P(FaultVfsKindTest, TransientFaultThenRetrySucceeds) {
  const FaultKind kind = GetParam();
  sqlite3* keeper = CreateBaseDatabase();
  for (int n : {0, 5, 17, 40}) {
    SCOPED_TRACE("fail_after_writes = " + std::to_string(n));
    const int batch = n + 1;
    sqlite3* db = Open(vfs_, /*cache_pages=*/4);
    ScopedFaultPlan plan({.fail_after_writes = n, .kind = kind, .sticky = false});
    const TxnResult first = RunTransaction(db, batch);
    if (first.rc == SQLITE_OK) {
      EXPECT_FALSE(FaultVfsTriggered());
    } else {
      EXPECT_EQ(PrimaryCode(first.rc), ExpectedPrimaryCode(kind)) << first.error;
      EXPECT_EQ(FaultVfsInjectedCount(), 1);
      EXPECT_EQ(RowsOfBatch(db, batch), 0);
      const TxnResult retry = RunTransaction(db, batch);
      EXPECT_EQ(retry.rc, SQLITE_OK) << retry.error;
      EXPECT_EQ(FaultVfsInjectedCount(), 1) << "a non-sticky plan failed a second call";
    }
    EXPECT_EQ(RowsOfBatch(db, batch), kInsertedRows);
    sqlite3_close(db);
    EXPECT_EQ(RowsOfBatch(keeper, batch), kInsertedRows);
  }
  sqlite3_close(keeper);
  sqlite3* check = Open(nullptr);
  EXPECT_EQ(QueryText(check, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(QueryText(check, "SELECT count(*) FROM kv WHERE batch > 0"),
            std::to_string(4 * kInsertedRows));
  sqlite3_close(check);
}

INSTANTIATE_TEST_SUITE_P(Kinds, FaultVfsKindTest,
                         ::testing::Values(FaultKind::kDiskFull, FaultKind::kIoError),
                         [](const ::testing::TestParamInfo<FaultKind>& param_info) {
                           return KindName(param_info.param);
                         });

// Code that opens with the default VFS (as storage::internal::Connection does) can be faulted.
TEST_F(FaultVfsTest, CanBecomeTheDefaultVfs) {
  EXO_ASSERT_OK(SetFaultVfsAsDefault(true));
  EXPECT_STREQ(sqlite3_vfs_find(nullptr)->zName, kFaultVfsName);
  sqlite3* db = Open(nullptr);
  ASSERT_EQ(Exec(db, "CREATE TABLE t (x); INSERT INTO t VALUES (1)"), SQLITE_OK);
  EXPECT_GT(FaultVfsWriteCount(), 0);
  {
    ScopedFaultPlan plan({.fail_after_writes = 0, .kind = FaultKind::kIoError});
    EXPECT_EQ(Exec(db, "INSERT INTO t VALUES (2)"), SQLITE_IOERR_WRITE);
  }
  sqlite3_close(db);
  EXO_ASSERT_OK(SetFaultVfsAsDefault(false));
  EXPECT_STRNE(sqlite3_vfs_find(nullptr)->zName, kFaultVfsName);
  // Still registered under its name.
  EXPECT_NE(sqlite3_vfs_find(kFaultVfsName), nullptr);

  ClearFaultPlan();
  sqlite3* plain = Open(nullptr);
  EXPECT_EQ(QueryText(plain, "SELECT group_concat(x) FROM t"), "1");
  sqlite3_close(plain);
  EXPECT_EQ(FaultVfsWriteCount(), 0);
}

}  // namespace
}  // namespace exo::storage::internal
