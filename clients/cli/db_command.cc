// `exosense db`: operations on a map store file — check, backup, gc, stats.
#include <iomanip>
#include <nlohmann/json.hpp>
#include <ostream>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

constexpr char kUsage[] =
    "usage: exosense db <check|backup|gc|stats> --db FILE [flags]\n\n"
    "  check   SQLite's integrity_check (--quick: quick_check), foreign keys, the store's\n"
    "          invariants (--full: and blob hashes); exits 1 when the store is damaged\n"
    "  backup  online copy to --to FILE (or a trailing FILE), verified after writing\n"
    "  gc      removes aborted sessions' data and blobs nothing references (safe while serving)\n"
    "  stats   size per table, map and session; bytes per metre walked\n\n"
    "`exosense db <operation> --help` lists its flags.\n";

double Megabytes(int64_t bytes) { return static_cast<double>(bytes) / 1e6; }

StatusOr<std::unique_ptr<storage::MapStore>> OpenForReading(const std::string& db) {
  storage::SqliteMapStoreOptions options;
  options.read_only = true;
  options.check_on_open = false;  // `db check` reports damage itself, in more detail.
  return storage::OpenSqliteMapStore(db, options);
}

int RunCheck(storage::MapStore* store, storage::CheckLevel level, bool json, const std::string& db,
             std::ostream& out) {
  StatusOr<storage::CheckReport> report = store->Check(level);
  if (!report.ok()) {
    out << "exosense db check: " << report.status().message() << "\n";
    return 1;
  }
  const bool full = level == storage::CheckLevel::kFull;
  if (json) {
    out << nlohmann::json{{"db", db},
                          {"ok", report->ok()},
                          {"status", report->ok() ? "ok" : "corrupt"},
                          {"level", storage::CheckLevelName(level)},
                          {"blobs_checked", report->blobs_checked},
                          {"problems", report->problems}}
               .dump(2)
        << "\n";
  } else if (report->ok()) {
    out << db << ": ok (" << storage::CheckLevelName(level) << " check, " << report->blobs_checked
        << " blobs" << (full ? " hashed" : "") << ")\n";
  } else {
    out << db << ": corrupt, " << report->problems.size() << " problem(s):\n";
    for (const std::string& problem : report->problems) out << "  " << problem << "\n";
  }
  return report->ok() ? 0 : 1;
}

void PrintStats(const storage::StoreStats& stats, const std::string& db, bool json,
                std::ostream& out) {
  if (json) {
    nlohmann::json j{{"db", db},
                     {"file_bytes", stats.file_bytes},
                     {"blob_count", stats.blob_count},
                     {"blob_bytes", stats.blob_bytes}};
    for (const auto& t : stats.tables) {
      j["tables"].push_back({{"name", t.name}, {"rows", t.rows}, {"bytes", t.bytes}});
    }
    for (const auto& m : stats.maps) {
      j["maps"].push_back({{"id", m.id},
                           {"name", m.name},
                           {"sessions", m.sessions},
                           {"versions", m.versions},
                           {"bytes", m.bytes},
                           {"walked_m", m.walked_m},
                           {"bytes_per_m", m.bytes_per_m}});
    }
    for (const auto& s : stats.sessions) {
      j["sessions"].push_back({{"id", s.id},
                               {"map_id", s.map_id},
                               {"state", s.state},
                               {"keyframes", s.keyframes},
                               {"bytes", s.bytes},
                               {"walked_m", s.walked_m}});
    }
    out << j.dump(2) << "\n";
    return;
  }
  out << std::fixed << std::setprecision(2);
  out << db << ": " << Megabytes(stats.file_bytes) << " MB on disk, " << stats.blob_count
      << " blobs (" << Megabytes(stats.blob_bytes) << " MB)\n\ntables:\n";
  for (const auto& t : stats.tables) {
    out << "  " << std::left << std::setw(24) << t.name << std::right << std::setw(10) << t.rows
        << " rows " << std::setw(10) << Megabytes(t.bytes) << " MB\n";
  }
  out << "\nmaps:\n";
  for (const auto& m : stats.maps) {
    out << "  " << m.id << " '" << m.name << "': " << m.sessions << " sessions, " << m.versions
        << " versions, " << Megabytes(m.bytes) << " MB, " << m.walked_m << " m walked";
    if (m.walked_m > 0.0) out << ", " << m.bytes_per_m / 1e6 << " MB/m";
    out << "\n";
  }
  out << "\nsessions:\n";
  for (const auto& s : stats.sessions) {
    out << "  " << s.id << " (map " << s.map_id << ", " << s.state << "): " << s.keyframes
        << " keyframes, " << Megabytes(s.bytes) << " MB, " << s.walked_m << " m\n";
  }
}

}  // namespace

int RunDbCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    (args.empty() ? err : out) << kUsage;
    return args.empty() ? 2 : 0;
  }
  const std::string operation = args[0];
  std::vector<std::string> rest(args.begin() + 1, args.end());
  std::string db, to;
  bool json = false, full = false, quick = false;
  // `backup` takes its destination as a trailing positional argument too.
  if (operation == "backup" && !rest.empty() && rest.back().rfind("--", 0) != 0 &&
      (rest.size() < 2 || rest[rest.size() - 2].rfind("--", 0) != 0 ||
       rest[rest.size() - 2] == "--json")) {
    to = rest.back();
    rest.pop_back();
  }
  FlagSet flags("db " + operation, kUsage);
  flags.AddString("db", &db, "map store file", true);
  flags.AddBool("json", &json, "print the result as JSON");
  if (operation == "check") {
    flags.AddBool("full", &full, "also re-hash every blob (reads every byte)");
    flags.AddBool("quick", &quick,
                  "quick_check instead of integrity_check: faster, but blind to broken indexes");
  } else if (operation == "backup") {
    flags.AddString("to", &to, "backup file to write (must not exist)");
  } else if (operation != "gc" && operation != "stats") {
    err << "exosense db: unknown operation '" << operation << "'\n\n" << kUsage;
    return 2;
  }
  if (Status s = flags.Parse(rest); !s.ok()) {
    err << "exosense db " << operation << ": " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (operation == "backup" && to.empty()) {
    err << "exosense db backup: give the backup file (--to FILE)\n";
    return 2;
  }

  StatusOr<std::unique_ptr<storage::MapStore>> store =
      operation == "gc" ? storage::OpenSqliteMapStore(db) : OpenForReading(db);
  if (!store.ok()) {
    err << "exosense db " << operation << ": " << store.status().message() << "\n";
    return 1;
  }
  if (operation == "check") {
    if (full && quick) {
      err << "exosense db check: --full and --quick exclude each other\n";
      return 2;
    }
    const storage::CheckLevel level = full    ? storage::CheckLevel::kFull
                                      : quick ? storage::CheckLevel::kQuick
                                              : storage::CheckLevel::kIntegrity;
    return RunCheck(store->get(), level, json, db, out);
  }
  if (operation == "backup") {
    if (Status s = (*store)->Backup(to); !s.ok()) {
      err << "exosense db backup: " << s.message() << "\n";
      return 1;
    }
    if (json) {
      out << nlohmann::json{{"db", db}, {"backup", to}, {"verified", true}}.dump(2) << "\n";
    } else {
      out << "backed up " << db << " to " << to << " (verified)\n";
    }
    return 0;
  }
  if (operation == "gc") {
    StatusOr<storage::GcReport> report = (*store)->CollectGarbage();
    if (!report.ok()) {
      err << "exosense db gc: " << report.status().message() << "\n";
      return 1;
    }
    if (json) {
      out << nlohmann::json{{"db", db},
                            {"sessions_purged", report->sessions_purged},
                            {"blobs_removed", report->blobs_removed},
                            {"bytes_freed", report->bytes_freed}}
                 .dump(2)
          << "\n";
    } else {
      out << "gc " << db << ": " << report->sessions_purged << " aborted session(s) purged, "
          << report->blobs_removed << " blob(s) removed, " << std::fixed << std::setprecision(2)
          << Megabytes(report->bytes_freed) << " MB freed\n";
    }
    return 0;
  }
  StatusOr<storage::StoreStats> stats = (*store)->Stats();
  if (!stats.ok()) {
    err << "exosense db stats: " << stats.status().message() << "\n";
    return 1;
  }
  PrintStats(*stats, db, json, out);
  return 0;
}

}  // namespace exo::cli
