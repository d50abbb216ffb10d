// MapStore operations: consistency check, garbage collection, online backup and statistics.
#include <sqlite3.h>

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>

#include "storage/internal/blob_hash.h"
#include "storage/internal/sqlite_store.h"

namespace exo::storage::internal {
namespace {

// Store invariants beyond SQLite's own checks: each query returns one row per violation, with a
// description in its only column.
constexpr const char* kInvariantQueries[] = {
    // A version holds only keyframes of its own map's committed sessions.
    "SELECT 'version ' || vk.version_id || ' names keyframe ' || vk.keyframe_id || "
    "' which does not exist' FROM version_keyframes vk LEFT JOIN keyframes k ON k.id = "
    "vk.keyframe_id WHERE k.id IS NULL",
    "SELECT 'version ' || v.id || ' of map ' || v.map_id || ' holds keyframe ' || k.id || "
    "' of map ' || s.map_id FROM version_keyframes vk JOIN versions v ON v.id = vk.version_id "
    "JOIN keyframes k ON k.id = vk.keyframe_id JOIN sessions s ON s.id = k.session_id "
    "WHERE s.map_id != v.map_id",
    "SELECT 'version ' || vk.version_id || ' holds keyframe ' || k.id || ' of ' || s.state || "
    "' session ' || s.id FROM version_keyframes vk JOIN keyframes k ON k.id = vk.keyframe_id "
    "JOIN sessions s ON s.id = k.session_id WHERE s.state != 'committed'",
    // Parents are older versions of the same map.
    "SELECT 'version ' || p.version_id || ' has parent ' || p.parent_id || "
    "' of another map or not older' FROM version_parents p JOIN versions v ON v.id = "
    "p.version_id JOIN versions q ON q.id = p.parent_id WHERE q.map_id != v.map_id OR "
    "q.id >= v.id",
    // A session's version adds a committed session of the same map.
    "SELECT 'version ' || v.id || ' adds session ' || s.id || ' which is ' || s.state "
    "FROM versions v JOIN sessions s ON s.id = v.session_id WHERE s.state != 'committed' OR "
    "s.map_id != v.map_id",
    // Edges and rooms name keyframes of their version.
    "SELECT 'version ' || e.version_id || ' edge ' || e.ordinal || ' joins a keyframe outside "
    "the version' FROM version_edges e WHERE NOT EXISTS (SELECT 1 FROM version_keyframes vk "
    "WHERE vk.version_id = e.version_id AND vk.keyframe_id = e.from_keyframe) OR NOT EXISTS "
    "(SELECT 1 FROM version_keyframes vk WHERE vk.version_id = e.version_id AND vk.keyframe_id "
    "= e.to_keyframe)",
    "SELECT 'version ' || rk.version_id || ' room ' || rk.room_id || ' holds keyframe ' || "
    "rk.keyframe_id || ' outside the version' FROM version_room_keyframes rk WHERE NOT EXISTS "
    "(SELECT 1 FROM version_keyframes vk WHERE vk.version_id = rk.version_id AND "
    "vk.keyframe_id = rk.keyframe_id)",
    // Blob rows describe their bytes.
    "SELECT 'blob ' || hash || ' records size ' || size || ' but holds ' || length(bytes) || "
    "' bytes' FROM blobs WHERE size != length(bytes)",
    // Every chunk's keyframes are there (a purged aborted session has none by design).
    "SELECT 'session ' || s.id || ' acknowledged ' || c.n || ' keyframes in chunks but holds ' "
    "|| (SELECT count(*) FROM keyframes k WHERE k.session_id = s.id) FROM sessions s JOIN "
    "(SELECT session_id, sum(keyframe_count) AS n FROM session_chunks GROUP BY session_id) c "
    "ON c.session_id = s.id WHERE s.state != 'aborted' AND c.n != (SELECT count(*) FROM "
    "keyframes k WHERE k.session_id = s.id)",
};

// Collects the rows of a one-column diagnostic query as problems (at most `limit`).
Status CollectRows(Connection* db, const std::string& sql, std::string_view prefix, int limit,
                   std::vector<std::string>* problems) {
  EXO_ASSIGN_OR_RETURN(Statement stmt, db->Prepare(sql));
  for (int n = 0; n < limit; ++n) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    const std::string text = stmt.ColumnText(0);
    if (text == "ok") continue;
    problems->push_back(std::string(prefix) + text);
  }
  return Status::Ok();
}

constexpr int kMaxProblemsPerCheck = 20;

// The blob-referencing columns, for garbage collection and statistics.
constexpr const char* kBlobReferences =
    "SELECT session_id, color_blob AS hash FROM keyframes "
    "UNION ALL SELECT session_id, depth_blob FROM keyframes WHERE depth_blob IS NOT NULL "
    "UNION ALL SELECT session_id, features_blob FROM keyframes WHERE features_blob IS NOT NULL "
    "UNION ALL SELECT session_id, bow_blob FROM keyframes WHERE bow_blob IS NOT NULL "
    "UNION ALL SELECT k.session_id, sm.grid_blob FROM submaps sm JOIN keyframes k ON k.id = "
    "sm.keyframe_id "
    "UNION ALL SELECT session_id, imu_blob FROM session_imu";

}  // namespace

StatusOr<CheckReport> SqliteMapStore::Check(CheckLevel level) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  Connection* db = reader->get();
  ReadSnapshot snapshot(db);
  CheckReport report;
  // SQLite reports corruption either as rows of the check or as an error of the statement.
  const auto run = [&](const std::string& sql, std::string_view prefix) {
    Status status = CollectRows(db, sql, prefix, kMaxProblemsPerCheck, &report.problems);
    if (!status.ok()) report.problems.push_back(std::string(prefix) + status.message());
    return status;
  };
  const bool full = level == CheckLevel::kFull;
  const bool quick = level == CheckLevel::kQuick;
  Status sqlite_check = run(quick ? "PRAGMA quick_check(20)" : "PRAGMA integrity_check(20)",
                            quick ? "quick_check: " : "integrity_check: ");
  if (!sqlite_check.ok() || !report.ok()) return report;  // The rest would read garbage.
  EXO_ASSIGN_OR_RETURN(Statement fk, db->Prepare("PRAGMA foreign_key_check"));
  for (int n = 0; n < kMaxProblemsPerCheck; ++n) {
    StatusOr<bool> row = fk.Step();
    if (!row.ok()) {
      report.problems.push_back("foreign_key_check: " + row.status().message());
      break;
    }
    if (!*row) break;
    report.problems.push_back("foreign_key_check: row " + std::to_string(fk.ColumnInt(1)) + " of " +
                              fk.ColumnText(0) + " refers to a missing row of " + fk.ColumnText(2));
  }
  for (const char* query : kInvariantQueries) (void)run(query, "invariant: ");

  EXO_ASSIGN_OR_RETURN(Statement blobs, db->Prepare(full ? "SELECT hash, bytes FROM blobs"
                                                         : "SELECT count(*) FROM blobs"));
  while (true) {
    StatusOr<bool> row = blobs.Step();
    if (!row.ok()) {
      report.problems.push_back("blobs: " + row.status().message());
      break;
    }
    if (!*row) break;
    if (!full) {
      report.blobs_checked = blobs.ColumnInt(0);
      break;
    }
    ++report.blobs_checked;
    const std::string hash = blobs.ColumnText(0);
    if (Sha256Hex(blobs.ColumnBlob(1)) != hash &&
        report.problems.size() < 10 * kMaxProblemsPerCheck) {
      report.problems.push_back("blob " + hash + " does not match its hash");
    }
  }
  return report;
}

StatusOr<GcReport> SqliteMapStore::CollectGarbage() {
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  GcReport report;
  // Aborted sessions never become part of a version: their raw data goes. The session row and
  // its chunk records stay, so a resent chunk is still recognised.
  EXO_ASSIGN_OR_RETURN(
      Statement aborted,
      db->Prepare("SELECT count(DISTINCT k.session_id) FROM keyframes k JOIN sessions s ON s.id = "
                  "k.session_id WHERE s.state = 'aborted'"));
  EXO_ASSIGN_OR_RETURN(bool row, aborted.Step());
  report.sessions_purged = row ? static_cast<int32_t>(aborted.ColumnInt(0)) : 0;
  aborted.Reset();
  constexpr const char* kAbortedKeyframes =
      "SELECT k.id FROM keyframes k JOIN sessions s ON s.id = k.session_id WHERE s.state = "
      "'aborted'";
  EXO_RETURN_IF_ERROR(db->Exec(std::string("DELETE FROM submaps WHERE keyframe_id IN (") +
                               kAbortedKeyframes + ")"));
  EXO_RETURN_IF_ERROR(
      db->Exec(std::string("DELETE FROM keyframes WHERE id IN (") + kAbortedKeyframes + ")"));
  EXO_RETURN_IF_ERROR(
      db->Exec("DELETE FROM session_imu WHERE session_id IN (SELECT id FROM sessions WHERE "
               "state = 'aborted')"));

  const std::string orphans =
      std::string("FROM blobs WHERE hash NOT IN (SELECT hash FROM (") + kBlobReferences +
      ")) AND hash NOT IN (SELECT terrain_blob FROM version_rooms WHERE terrain_blob IS NOT NULL)";
  EXO_ASSIGN_OR_RETURN(Statement count,
                       db->Prepare("SELECT count(*), coalesce(sum(size), 0) " + orphans));
  EXO_ASSIGN_OR_RETURN(bool counted, count.Step());
  if (counted) {
    report.blobs_removed = count.ColumnInt(0);
    report.bytes_freed = count.ColumnInt(1);
  }
  count.Reset();
  EXO_RETURN_IF_ERROR(db->Exec("DELETE " + orphans));
  EXO_RETURN_IF_ERROR(
      InsertAudit(db, {.action = "gc",
                       .details_json = nlohmann::json{{"sessions_purged", report.sessions_purged},
                                                      {"blobs_removed", report.blobs_removed},
                                                      {"bytes_freed", report.bytes_freed}}
                                           .dump()}));
  EXO_RETURN_IF_ERROR(transaction.Commit());
  // Fold the WAL back into the database so freed pages are reusable at once.
  (void)db->Exec("PRAGMA wal_checkpoint(PASSIVE)");
  return report;
}

Status SqliteMapStore::Backup(const std::string& destination) {
  std::error_code error;
  if (std::filesystem::exists(destination, error)) {
    return AlreadyExistsError("backup destination '" + destination + "' already exists");
  }
  {
    EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
    ConnectionOptions target_options;
    target_options.create = true;
    EXO_ASSIGN_OR_RETURN(Connection target, Connection::Open(destination, target_options));
    // One step over all pages: the copy is the reader's snapshot, while writers go on in the WAL.
    sqlite3_backup* backup =
        sqlite3_backup_init(target.raw(), "main", reader->get()->raw(), "main");
    if (backup == nullptr) {
      const std::string message = sqlite3_errmsg(target.raw());
      std::filesystem::remove(destination, error);
      return InternalError("cannot start backup to '" + destination + "': " + message);
    }
    const int rc = sqlite3_backup_step(backup, -1);
    sqlite3_backup_finish(backup);
    if (rc != SQLITE_DONE) {
      std::filesystem::remove(destination, error);
      return InternalError("backup to '" + destination + "' failed: " + sqlite3_errstr(rc));
    }
  }
  // Verify the copy as a store of its own: opens, schema current, full check passes.
  SqliteMapStoreOptions verify_options;
  verify_options.read_only = true;
  StatusOr<std::unique_ptr<MapStore>> copy = OpenSqliteMapStore(destination, verify_options);
  Status verified = copy.ok() ? Status::Ok() : copy.status();
  if (verified.ok()) {
    StatusOr<CheckReport> check = (*copy)->Check(CheckLevel::kFull);
    if (!check.ok()) {
      verified = check.status();
    } else if (!check->ok()) {
      verified = DataLossError(check->problems.front());
    }
  }
  if (!verified.ok()) {
    if (copy.ok()) copy->reset();  // Close the copy before removing it.
    std::filesystem::remove(destination, error);
    return DataLossError("backup '" + destination +
                         "' failed verification and was removed: " + verified.message());
  }
  return Status::Ok();
}

StatusOr<StoreStats> SqliteMapStore::Stats() {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  Connection* db = reader->get();
  ReadSnapshot snapshot(db);
  StoreStats stats;
  std::error_code error;
  for (const std::string& file : {path_, path_ + "-wal"}) {
    const auto size = std::filesystem::file_size(file, error);
    if (!error) stats.file_bytes += static_cast<int64_t>(size);
  }
  {
    EXO_ASSIGN_OR_RETURN(Statement stmt,
                         db->Prepare("SELECT count(*), coalesce(sum(size), 0) FROM blobs"));
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (row) {
      stats.blob_count = stmt.ColumnInt(0);
      stats.blob_bytes = stmt.ColumnInt(1);
    }
  }
  {
    // Page bytes per table, its indexes included (dbstat is compiled into Debian's SQLite).
    EXO_ASSIGN_OR_RETURN(
        Statement stmt,
        db->Prepare("SELECT t.name, (SELECT coalesce(sum(d.pgsize), 0) FROM dbstat d JOIN "
                    "sqlite_schema i ON i.name = d.name WHERE i.tbl_name = t.name) FROM "
                    "sqlite_schema t WHERE t.type = 'table' AND t.name NOT LIKE 'sqlite_%' "
                    "ORDER BY t.name"));
    while (true) {
      EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
      if (!row) break;
      stats.tables.push_back({stmt.ColumnText(0), 0, stmt.ColumnInt(1)});
    }
    for (StoreStats::Table& table : stats.tables) {
      EXO_ASSIGN_OR_RETURN(Statement rows,
                           db->Prepare("SELECT count(*) FROM \"" + table.name + "\""));
      EXO_ASSIGN_OR_RETURN(bool row, rows.Step());
      if (row) table.rows = rows.ColumnInt(0);
    }
  }
  std::map<int64_t, StoreStats::Session> sessions;
  {
    EXO_ASSIGN_OR_RETURN(
        Statement stmt,
        db->Prepare("SELECT s.id, s.map_id, s.state, (SELECT count(*) FROM keyframes k WHERE "
                    "k.session_id = s.id) FROM sessions s ORDER BY s.id"));
    while (true) {
      EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
      if (!row) break;
      StoreStats::Session& s = sessions[stmt.ColumnInt(0)];
      s.id = stmt.ColumnInt(0);
      s.map_id = stmt.ColumnInt(1);
      s.state = stmt.ColumnText(2);
      s.keyframes = static_cast<int32_t>(stmt.ColumnInt(3));
    }
  }
  {
    // A blob counts for the first session that referenced it: what that session added.
    EXO_ASSIGN_OR_RETURN(
        Statement stmt,
        db->Prepare(std::string("WITH refs AS (") + kBlobReferences +
                    "), owner AS (SELECT hash, min(session_id) AS session_id FROM refs GROUP BY "
                    "hash) SELECT o.session_id, sum(b.size) FROM owner o JOIN blobs b ON b.hash "
                    "= o.hash GROUP BY o.session_id"));
    while (true) {
      EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
      if (!row) break;
      if (auto it = sessions.find(stmt.ColumnInt(0)); it != sessions.end()) {
        it->second.bytes = stmt.ColumnInt(1);
      }
    }
  }
  {
    EXO_ASSIGN_OR_RETURN(Statement stmt,
                         db->Prepare("SELECT session_id, tx, ty, tz FROM keyframes ORDER BY "
                                     "session_id, seq"));
    int64_t previous_session = -1;
    Eigen::Vector3d previous = Eigen::Vector3d::Zero();
    while (true) {
      EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
      if (!row) break;
      const int64_t session = stmt.ColumnInt(0);
      const Eigen::Vector3d p(stmt.ColumnDouble(1), stmt.ColumnDouble(2), stmt.ColumnDouble(3));
      if (session == previous_session) sessions[session].walked_m += (p - previous).norm();
      previous_session = session;
      previous = p;
    }
  }
  {
    EXO_ASSIGN_OR_RETURN(
        Statement stmt,
        db->Prepare("SELECT m.id, m.name, (SELECT count(*) FROM versions v WHERE v.map_id = "
                    "m.id), (SELECT coalesce(sum(b.size), 0) FROM blobs b WHERE b.hash IN "
                    "(SELECT r.terrain_blob FROM version_rooms r JOIN versions v ON v.id = "
                    "r.version_id WHERE v.map_id = m.id)) FROM maps m ORDER BY m.id"));
    while (true) {
      EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
      if (!row) break;
      StoreStats::Map map;
      map.id = stmt.ColumnInt(0);
      map.name = stmt.ColumnText(1);
      map.versions = static_cast<int32_t>(stmt.ColumnInt(2));
      map.bytes = stmt.ColumnInt(3);
      for (const auto& [id, s] : sessions) {
        if (s.map_id != map.id) continue;
        ++map.sessions;
        map.bytes += s.bytes;
        map.walked_m += s.walked_m;
      }
      map.bytes_per_m = map.walked_m > 0.0 ? map.bytes / map.walked_m : 0.0;
      stats.maps.push_back(std::move(map));
    }
  }
  for (auto& [id, s] : sessions) stats.sessions.push_back(std::move(s));
  return stats;
}

}  // namespace exo::storage::internal
