// The map store's jobs (merge jobs and their progress) and the audit log callers append to.
#include <nlohmann/json.hpp>

#include "storage/internal/sqlite_store.h"

namespace exo::storage::internal {

StatusOr<int64_t> SqliteMapStore::CreateJob(int64_t map_id, const std::string& kind,
                                            const std::string& parameters_json) {
  if (kind.empty() || kind.size() > 64) {
    return InvalidArgumentError("job kind must be 1-64 characters");
  }
  EXO_RETURN_IF_ERROR(ValidateJson(parameters_json, "job parameters"));
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  EXO_RETURN_IF_ERROR(RequireMap(db, map_id));
  const double now = NowUnixSeconds();
  EXO_RETURN_IF_ERROR(
      db->Run("INSERT INTO jobs (map_id, kind, state, parameters, created_at, updated_at) "
              "VALUES (?, ?, 'queued', ?, ?, ?)",
              map_id, kind, parameters_json, now, now));
  const int64_t job_id = db->LastInsertRowId();
  EXO_RETURN_IF_ERROR(
      InsertAudit(db, {.action = "job.create",
                       .map_id = map_id,
                       .details_json = nlohmann::json{{"job_id", job_id}, {"kind", kind}}.dump()}));
  EXO_RETURN_IF_ERROR(transaction.Commit());
  return job_id;
}

Status SqliteMapStore::UpdateJob(int64_t job_id, const JobUpdate& update) {
  if (!(update.progress >= 0.0 && update.progress <= 1.0)) {
    return InvalidArgumentError("job progress must be within [0, 1]");
  }
  if (!update.result_json.empty()) {
    EXO_RETURN_IF_ERROR(ValidateJson(update.result_json, "job result"));
  }
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  EXO_ASSIGN_OR_RETURN(Statement current,
                       db->Prepare("SELECT state, map_id FROM jobs WHERE id = ?"));
  current.Bind(1, job_id);
  EXO_ASSIGN_OR_RETURN(bool found, current.Step());
  if (!found) return NotFoundError("job " + std::to_string(job_id) + " does not exist");
  const std::string state = current.ColumnText(0);
  const int64_t map_id = current.ColumnInt(1);
  if (state == "succeeded" || state == "failed" || state == "cancelled") {
    return FailedPreconditionError("job " + std::to_string(job_id) + " already " + state);
  }
  if (update.state == JobState::kQueued && state != "queued") {
    return FailedPreconditionError("job " + std::to_string(job_id) + " cannot go back to queued");
  }
  if (update.result_version_id) {
    EXO_ASSIGN_OR_RETURN(Statement version,
                         db->Prepare("SELECT 1 FROM versions WHERE id = ? AND map_id = ?"));
    version.Bind(1, *update.result_version_id).Bind(2, map_id);
    EXO_ASSIGN_OR_RETURN(bool exists, version.Step());
    if (!exists) {
      return InvalidArgumentError("job result version " +
                                  std::to_string(*update.result_version_id) +
                                  " is not a version of the job's map");
    }
  }
  current.Reset();
  EXO_RETURN_IF_ERROR(
      db->Run("UPDATE jobs SET state = ?, progress = ?, result = ?, error = ?, "
              "result_version_id = ?, updated_at = ? WHERE id = ?",
              std::string(JobStateName(update.state)), update.progress,
              update.result_json.empty() ? std::optional<std::string>() : update.result_json,
              update.error.empty() ? std::optional<std::string>() : update.error,
              update.result_version_id, NowUnixSeconds(), job_id));
  const bool finished = update.state == JobState::kSucceeded || update.state == JobState::kFailed ||
                        update.state == JobState::kCancelled;
  if (finished) {
    EXO_RETURN_IF_ERROR(InsertAudit(
        db, {.action = std::string("job.") + JobStateName(update.state),
             .map_id = map_id,
             .details_json = nlohmann::json{{"job_id", job_id}, {"error", update.error}}.dump()}));
  }
  return transaction.Commit();
}

Status SqliteMapStore::AppendAudit(const AuditEntry& entry) {
  if (entry.action.empty() || entry.action.size() > 128) {
    return InvalidArgumentError("audit action must be 1-128 characters");
  }
  EXO_RETURN_IF_ERROR(
      ValidateJson(entry.details_json.empty() ? "{}" : entry.details_json, "audit details"));
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  return InsertAudit(db, entry);
}

}  // namespace exo::storage::internal
