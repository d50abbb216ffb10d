// The map store's patient profiles: one stride and step height per home.
#include <cmath>
#include <nlohmann/json.hpp>

#include "storage/internal/sqlite_store.h"

namespace exo::storage::internal {

StatusOr<PatientProfile> SqliteMapStore::GetPatientProfile(int64_t map_id) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  EXO_ASSIGN_OR_RETURN(Statement select,
                       reader->get()->Prepare("SELECT stride_m, step_height_m, updated_at, "
                                              "updated_by FROM patient_profiles WHERE map_id = ?"));
  select.Bind(1, map_id);
  EXO_ASSIGN_OR_RETURN(bool found, select.Step());
  if (!found) {
    return NotFoundError("map " + std::to_string(map_id) + " has no patient profile");
  }
  PatientProfile profile;
  profile.stride_m = select.ColumnDouble(0);
  profile.step_height_m = select.ColumnDouble(1);
  profile.updated_at_s = select.ColumnDouble(2);
  profile.updated_by = select.ColumnText(3);
  return profile;
}

Status SqliteMapStore::SetPatientProfile(int64_t map_id, const PatientProfile& profile) {
  // The same ranges as the server's traversability query parameters (and the table's CHECKs).
  if (!(profile.stride_m > 0.0 && profile.stride_m <= 1.0)) {
    return InvalidArgumentError("stride must be within (0, 1] m, got " +
                                std::to_string(profile.stride_m));
  }
  if (!(profile.step_height_m >= 0.01 && profile.step_height_m <= 0.5)) {
    return InvalidArgumentError("step height must be within [0.01, 0.5] m, got " +
                                std::to_string(profile.step_height_m));
  }
  if (profile.updated_by.empty() || profile.updated_by.size() > 200) {
    return InvalidArgumentError("a patient profile names who set it (1-200 characters)");
  }
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  EXO_RETURN_IF_ERROR(RequireMap(db, map_id));
  EXO_RETURN_IF_ERROR(db->Run(
      "INSERT INTO patient_profiles (map_id, stride_m, step_height_m, updated_at, updated_by) "
      "VALUES (?, ?, ?, ?, ?) ON CONFLICT (map_id) DO UPDATE SET stride_m = excluded.stride_m, "
      "step_height_m = excluded.step_height_m, updated_at = excluded.updated_at, "
      "updated_by = excluded.updated_by",
      map_id, profile.stride_m, profile.step_height_m, NowUnixSeconds(), profile.updated_by));
  EXO_RETURN_IF_ERROR(
      InsertAudit(db, {.actor = profile.updated_by,
                       .action = "profile.set",
                       .map_id = map_id,
                       .details_json = nlohmann::json{{"stride_m", profile.stride_m},
                                                      {"step_height_m", profile.step_height_m}}
                                           .dump()}));
  return transaction.Commit();
}

}  // namespace exo::storage::internal
