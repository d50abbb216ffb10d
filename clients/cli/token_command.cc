// `exosense token`: the map server's bearer tokens — create (the secret is printed once, as the
// last line), list, revoke. The store keeps only the secret's SHA-256 (server/auth.h).
#include <iomanip>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "server/auth.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

constexpr char kUsage[] =
    "usage: exosense token <create|list|revoke> --db FILE [flags]\n\n"
    "  create  --kind device|clinician|admin [--map NAME[,NAME...]] [--name WHO]\n"
    "          a device is bound to one home, a clinician to the homes listed, an admin to all;\n"
    "          prints the new token once, as the last line (only its hash is stored)\n"
    "  list    every token: id, kind, name, homes, created, revoked\n"
    "  revoke  --id N: the token stops working at once\n";

std::vector<std::string> SplitNames(const std::string& text) {
  std::vector<std::string> names;
  std::stringstream in(text);
  for (std::string name; std::getline(in, name, ',');) {
    if (!name.empty()) names.push_back(name);
  }
  return names;
}

nlohmann::json ToJson(const storage::TokenRecord& t) {
  nlohmann::json j{{"id", t.id},
                   {"name", t.name},
                   {"kind", storage::TokenKindName(t.kind)},
                   {"maps", t.map_names},
                   {"created_at_s", t.created_at_s}};
  j["revoked_at_s"] = t.revoked_at_s ? nlohmann::json(*t.revoked_at_s) : nlohmann::json(nullptr);
  return j;
}

}  // namespace

int RunTokenCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    (args.empty() ? err : out) << kUsage;
    return args.empty() ? 2 : 0;
  }
  const std::string operation = args[0];
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  std::string db, kind_name, maps, name;
  int id = 0;
  bool json = false;
  FlagSet flags("token " + operation, kUsage);
  flags.AddString("db", &db, "map store file", true);
  flags.AddBool("json", &json, "print the result as JSON");
  if (operation == "create") {
    flags.AddString("kind", &kind_name, "device, clinician or admin", true);
    flags.AddString("map", &maps, "home(s) the token is bound to, comma-separated");
    flags.AddString("name", &name, "who holds the token (default: the kind)");
  } else if (operation == "revoke") {
    flags.AddInt("id", &id, "id of the token to revoke (see `token list`)");
  } else if (operation != "list") {
    err << "exosense token: unknown operation '" << operation << "'\n\n" << kUsage;
    return 2;
  }
  if (Status s = flags.Parse(rest); !s.ok()) {
    err << "exosense token " << operation << ": " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  storage::TokenSpec spec;
  if (operation == "create") {
    StatusOr<storage::TokenKind> kind = storage::ParseTokenKind(kind_name);
    if (!kind.ok()) {
      err << "exosense token create: --kind: " << kind.status().message() << "\n";
      return 2;
    }
    spec.kind = *kind;
    spec.map_names = SplitNames(maps);
    spec.name = name.empty() ? kind_name : name;
  } else if (operation == "revoke" && id <= 0) {
    err << "exosense token revoke: give the token's id (--id N, see `exosense token list`)\n";
    return 2;
  }

  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(db);
  if (!store.ok()) {
    err << "exosense token " << operation << ": " << store.status().message() << "\n";
    return 1;
  }
  if (operation == "create") {
    const std::string token = server::GenerateToken();
    spec.secret_hash = server::HashToken(token);
    StatusOr<storage::TokenRecord> record = (*store)->CreateToken(spec);
    if (!record.ok()) {
      err << "exosense token create: " << record.status().message() << "\n";
      return record.status().code() == StatusCode::kInvalidArgument ? 2 : 1;
    }
    if (json) {
      nlohmann::json j = ToJson(*record);
      j["token"] = token;
      out << j.dump(2) << "\n";
    } else {
      out << "token " << record->id << " (" << storage::TokenKindName(record->kind) << ", '"
          << record->name << "') created; it is shown only now:\n";
    }
    out << token << "\n";
    return 0;
  }
  if (operation == "revoke") {
    if (Status s = (*store)->RevokeToken(id); !s.ok()) {
      err << "exosense token revoke: " << s.message() << "\n";
      return s.code() == StatusCode::kNotFound ? 2 : 1;
    }
    out << "token " << id << " revoked\n";
    return 0;
  }
  StatusOr<std::vector<storage::TokenRecord>> tokens = (*store)->ListTokens();
  if (!tokens.ok()) {
    err << "exosense token list: " << tokens.status().message() << "\n";
    return 1;
  }
  if (json) {
    nlohmann::json list = nlohmann::json::array();
    for (const storage::TokenRecord& t : *tokens) list.push_back(ToJson(t));
    out << list.dump(2) << "\n";
    return 0;
  }
  out << std::left << std::setw(5) << "id" << std::setw(11) << "kind" << std::setw(20) << "name"
      << std::setw(10) << "state"
      << "homes\n";
  for (const storage::TokenRecord& t : *tokens) {
    std::string homes;
    for (const std::string& m : t.map_names) homes += (homes.empty() ? "" : ",") + m;
    out << std::setw(5) << t.id << std::setw(11) << storage::TokenKindName(t.kind) << std::setw(20)
        << t.name << std::setw(10) << (t.revoked_at_s ? "revoked" : "active")
        << (t.kind == storage::TokenKind::kAdmin ? "(all)" : homes) << "\n";
  }
  return 0;
}

}  // namespace exo::cli
