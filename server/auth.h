// Who may do what on the map server (DESIGN.md "Server API", issue 8 "Auth").
//
// Callers present `Authorization: Bearer <token>`. A token is "exo_" followed by 43 base64url
// characters (32 random bytes); the store keeps only its SHA-256. Kinds:
//   device     bound to one home: creates and uploads sessions, relocalises;
//   clinician  bound to the homes they are assigned: reads maps, rooms, terrain, images;
//   admin      every home, every action (merge jobs, metrics).
// A token that may not see a home gets 404 for it, as if it did not exist, so homes cannot be
// discovered by probing ids; a token whose kind may not do an action gets 403.
#ifndef EXO_SERVER_AUTH_H_
#define EXO_SERVER_AUTH_H_

#include <string>
#include <string_view>

#include "core/status.h"
#include "storage/map_store.h"

namespace exo::server {

enum class Action {
  kListMaps,    // Any valid token; the list is filtered to its homes.
  kReadMap,     // Clinician of the home, admin.
  kUpload,      // Device of the home, admin.
  kRelocalise,  // Device of the home, admin.
  kAnnotate,    // Clinician of the home, admin: correct room labels, set the patient profile.
  kMerge,       // Admin.
  kOperate,     // Admin: metrics.
};

// A new secret from the system's random source.
std::string GenerateToken();
// Lower-case hex SHA-256 of a secret: what the store keeps.
std::string HashToken(std::string_view token);
// The token of an `Authorization` header value: Unauthenticated naming what is wrong.
StatusOr<std::string> BearerToken(std::string_view authorization);

// Looks up a presented secret: Unauthenticated when unknown or revoked.
StatusOr<storage::TokenRecord> Authenticate(storage::MapStore* store, std::string_view token);

// May `token`'s kind do `action` at all? PermissionDenied naming both when not.
Status CheckAction(const storage::TokenRecord& token, Action action);
// May `token` use the home named `map_name`? (Admins: every home.)
bool MaySeeMap(const storage::TokenRecord& token, const std::string& map_name);

// The audit actor of a token: "<kind>:<id>:<name>" (never the secret).
std::string AuditActor(const storage::TokenRecord& token);

}  // namespace exo::server

#endif  // EXO_SERVER_AUTH_H_
