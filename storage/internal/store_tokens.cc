// The map store's access tokens: hashes of bearer secrets, their kind and the homes they are bound
// to. The store never sees a secret (server/auth.h makes and hashes them).
#include <algorithm>
#include <nlohmann/json.hpp>

#include "storage/internal/sqlite_store.h"

namespace exo::storage {

const char* TokenKindName(TokenKind kind) {
  switch (kind) {
    case TokenKind::kDevice:
      return "device";
    case TokenKind::kClinician:
      return "clinician";
    case TokenKind::kAdmin:
      return "admin";
  }
  return "?";
}

StatusOr<TokenKind> ParseTokenKind(const std::string& name) {
  for (TokenKind kind : {TokenKind::kDevice, TokenKind::kClinician, TokenKind::kAdmin}) {
    if (name == TokenKindName(kind)) return kind;
  }
  return InvalidArgumentError("token kind must be 'device', 'clinician' or 'admin', got '" +
                              name.substr(0, 40) + "'");
}

namespace internal {
namespace {

Status ValidateTokenSpec(const TokenSpec& spec) {
  if (spec.name.empty() || spec.name.size() > 128) {
    return InvalidArgumentError("token name must be 1 to 128 characters, got " +
                                std::to_string(spec.name.size()));
  }
  for (unsigned char c : spec.name) {
    if (c < 0x20 || c == 0x7f) {
      return InvalidArgumentError("token name must not contain control characters");
    }
  }
  if (spec.secret_hash.size() != 64 ||
      !std::all_of(spec.secret_hash.begin(), spec.secret_hash.end(),
                   [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); })) {
    return InvalidArgumentError("token secret hash must be 64 lower-case hex characters");
  }
  for (const std::string& map : spec.map_names) EXO_RETURN_IF_ERROR(ValidateMapName(map));
  const size_t maps = spec.map_names.size();
  switch (spec.kind) {
    case TokenKind::kDevice:
      if (maps != 1) {
        return InvalidArgumentError("a device token is bound to exactly one home, got " +
                                    std::to_string(maps));
      }
      break;
    case TokenKind::kClinician:
      if (maps == 0) return InvalidArgumentError("a clinician token needs at least one home");
      break;
    case TokenKind::kAdmin:
      if (maps != 0) return InvalidArgumentError("an admin token may use every home; name none");
      break;
  }
  return Status::Ok();
}

}  // namespace

StatusOr<TokenRecord> SqliteMapStore::CreateToken(const TokenSpec& spec) {
  EXO_RETURN_IF_ERROR(ValidateTokenSpec(spec));
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  EXO_ASSIGN_OR_RETURN(Statement taken, db->Prepare("SELECT 1 FROM tokens WHERE secret_hash = ?"));
  taken.Bind(1, spec.secret_hash);
  EXO_ASSIGN_OR_RETURN(bool exists, taken.Step());
  if (exists) return AlreadyExistsError("a token with this secret already exists");
  EXO_RETURN_IF_ERROR(db->Run(
      "INSERT INTO tokens (name, kind, secret_hash, created_at) VALUES (?, ?, ?, ?)", spec.name,
      std::string(TokenKindName(spec.kind)), spec.secret_hash, NowUnixSeconds()));
  const int64_t token_id = db->LastInsertRowId();
  for (const std::string& map : spec.map_names) {
    EXO_RETURN_IF_ERROR(db->Run(
        "INSERT OR IGNORE INTO token_maps (token_id, map_name) VALUES (?, ?)", token_id, map));
  }
  EXO_RETURN_IF_ERROR(
      InsertAudit(db, {.action = "token.create",
                       .details_json = nlohmann::json{{"token_id", token_id},
                                                      {"name", spec.name},
                                                      {"kind", TokenKindName(spec.kind)},
                                                      {"maps", spec.map_names}}
                                           .dump()}));
  EXO_ASSIGN_OR_RETURN(
      std::vector<TokenRecord> created,
      QueryTokens(db, "WHERE t.id = ?", [&](Statement& s) { s.Bind(1, token_id); }));
  EXO_RETURN_IF_ERROR(transaction.Commit());
  if (created.size() != 1) return InternalError("token row vanished inside its transaction");
  return created.front();
}

StatusOr<std::vector<TokenRecord>> SqliteMapStore::QueryTokens(
    Connection* db, std::string_view where_sql, const std::function<void(Statement&)>& bind) {
  EXO_ASSIGN_OR_RETURN(
      Statement stmt,
      db->Prepare("SELECT t.id, t.name, t.kind, t.created_at, t.revoked_at, m.map_name FROM tokens "
                  "t LEFT JOIN token_maps m ON m.token_id = t.id " +
                  std::string(where_sql) + " ORDER BY t.id, m.map_name"));
  if (bind) bind(stmt);
  std::vector<TokenRecord> tokens;
  while (true) {
    EXO_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    const int64_t id = stmt.ColumnInt(0);
    if (tokens.empty() || tokens.back().id != id) {
      TokenRecord& t = tokens.emplace_back();
      t.id = id;
      t.name = stmt.ColumnText(1);
      EXO_ASSIGN_OR_RETURN(t.kind, ParseTokenKind(stmt.ColumnText(2)));
      t.created_at_s = stmt.ColumnDouble(3);
      if (!stmt.IsNull(4)) t.revoked_at_s = stmt.ColumnDouble(4);
    }
    if (!stmt.IsNull(5)) tokens.back().map_names.push_back(stmt.ColumnText(5));
  }
  return tokens;
}

StatusOr<TokenRecord> SqliteMapStore::FindToken(const std::string& secret_hash) {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  EXO_ASSIGN_OR_RETURN(std::vector<TokenRecord> tokens,
                       QueryTokens(reader->get(), "WHERE t.secret_hash = ?",
                                   [&](Statement& s) { s.Bind(1, secret_hash); }));
  if (tokens.empty()) return NotFoundError("no such token");
  return tokens.front();
}

StatusOr<std::vector<TokenRecord>> SqliteMapStore::ListTokens() {
  EXO_ASSIGN_OR_RETURN(auto reader, AcquireReader());
  return QueryTokens(reader->get(), "", nullptr);
}

Status SqliteMapStore::RevokeToken(int64_t token_id) {
  EXO_ASSIGN_OR_RETURN(WriteAccess access, AcquireWriter());
  Connection* db = access.db();
  EXO_ASSIGN_OR_RETURN(Transaction transaction, Transaction::Begin(db));
  EXO_ASSIGN_OR_RETURN(Statement find, db->Prepare("SELECT revoked_at FROM tokens WHERE id = ?"));
  find.Bind(1, token_id);
  EXO_ASSIGN_OR_RETURN(bool found, find.Step());
  if (!found) return NotFoundError("token " + std::to_string(token_id) + " does not exist");
  if (!find.IsNull(0)) return Status::Ok();
  find.Reset();
  EXO_RETURN_IF_ERROR(
      db->Run("UPDATE tokens SET revoked_at = ? WHERE id = ?", NowUnixSeconds(), token_id));
  EXO_RETURN_IF_ERROR(InsertAudit(
      db,
      {.action = "token.revoke", .details_json = nlohmann::json{{"token_id", token_id}}.dump()}));
  return transaction.Commit();
}

}  // namespace internal
}  // namespace exo::storage
