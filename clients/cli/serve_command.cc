#include <pthread.h>
#include <signal.h>

#include <chrono>
#include <fstream>
#include <iomanip>
#include <iostream>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "server/map_server.h"
#include "storage/map_store.h"

namespace exo::cli {

int RunServeCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string db, host = "127.0.0.1", port_file, vocabulary;
  int port = 8080, threads = 32, cache_keyframes = 20000;
  bool access_log = false, skip_check = false;
  FlagSet flags(
      "serve",
      "Serves a map store over HTTP (protobuf or JSON by Accept header) until SIGINT or\n"
      "SIGTERM. Every route but /healthz and the web viewer's files (/ui/) needs a bearer token\n"
      "(`exosense token create`).\n\n"
      "The one supported exposure is nginx in front (deploy/nginx/exosense.conf): TLS, and the\n"
      "limits on header sizes and slow clients that the HTTP library alone does not enforce as\n"
      "well. The server binds loopback (127.0.0.1) only, unless --host names another address;\n"
      "then it warns.");
  flags.AddString("db", &db, "map store file", true);
  flags.AddString("host", &host,
                  "address to bind (loopback: only nginx on this machine reaches it)");
  flags.AddInt("port", &port, "port to bind; 0 lets the OS choose");
  flags.AddString("port-file", &port_file, "write the bound port to this file once listening");
  flags.AddInt("threads", &threads, "worker threads");
  flags.AddBool("access-log", &access_log, "log one line per request on stderr");
  flags.AddBool("skip-check", &skip_check,
                "start without SQLite's integrity_check of the store (reads the whole file once)");
  flags.AddString("vocabulary", &vocabulary, "place-recognition vocabulary (default: shipped)");
  flags.AddInt("relocaliser-cache-keyframes", &cache_keyframes,
               "keyframes the warm relocalisation indexes may hold over all versions");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense serve: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(db);
  if (!store.ok()) {
    err << "exosense serve: " << store.status().message() << "\n";
    return 1;
  }
  if (!skip_check) {
    // A damaged store is refused before anything is served from it: quick_check on open does not
    // see broken indexes, which make queries return wrong rows.
    const auto started = std::chrono::steady_clock::now();
    StatusOr<storage::CheckReport> report = (*store)->Check(storage::CheckLevel::kIntegrity);
    if (!report.ok() || !report->ok()) {
      err << "exosense serve: map store '" << db << "' is damaged, not serving it: "
          << (report.ok() ? report->problems.front() : report.status().message())
          << "\n  `exosense db check --db " << db
          << "` lists the damage; restore a backup (or pass --skip-check to serve it anyway)\n";
      return 1;
    }
    err << "exosense serve: " << db << " checked (integrity_check) in " << std::fixed
        << std::setprecision(1)
        << std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count()
        << " s\n";
  }
  server::ServerOptions options;
  options.host = host;
  options.port = port;
  options.threads = threads;
  options.access_log = access_log;
  options.relocalisation.vocabulary_path = vocabulary;
  if (cache_keyframes < 1) {
    err << "exosense serve: --relocaliser-cache-keyframes must be >= 1\n";
    return 2;
  }
  options.relocalisation.max_keyframes = static_cast<size_t>(cache_keyframes);
  if (Status s = options.Validate(); !s.ok()) {
    err << "exosense serve: " << s.message() << "\n";
    return 2;
  }

  // Block the stop signals in every thread (workers inherit the mask); this thread waits for them.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  server::MapServer server(store->get(), options);
  if (Status s = server.Start(); !s.ok()) {
    err << "exosense serve: " << s.message() << "\n";
    return 1;
  }
  const std::string base = "http://" + host + ":" + std::to_string(server.port());
  if (host != "127.0.0.1" && host != "::1" && host != "localhost") {
    err << "exosense serve: warning: listening on " << host
        << ", not loopback: without nginx in front (deploy/nginx/exosense.conf) the server is "
           "exposed with no TLS and weaker limits on headers and slow clients\n";
  }
  if (!port_file.empty()) {
    const std::string tmp = port_file + ".tmp";
    std::ofstream(tmp) << server.port() << "\n";
    std::rename(tmp.c_str(), port_file.c_str());  // Readers never see a half-written file.
  }
  out << "serving " << db << " on " << base << "/ (Ctrl-C to stop)\n"
      << "  curl " << base << "/healthz\n"
      << "  TOKEN=$(exosense token create --db " << db << " --kind admin | tail -1)\n"
      << "  curl -H \"Authorization: Bearer $TOKEN\" " << base << "/v1/maps\n";
  if (StatusOr<std::vector<storage::MapSummary>> maps = (*store)->ListMaps(); maps.ok()) {
    for (const storage::MapSummary& map : *maps) {
      out << "  curl -H \"Authorization: Bearer $TOKEN\" " << base << "/v1/maps/" << map.id
          << "    # '" << map.name << "', " << map.keyframe_count << " keyframes in version "
          << map.latest_version_id.value_or(0) << "\n";
      StatusOr<std::vector<storage::KeyframeRecord>> keyframes =
          (*store)->ListKeyframes(map.id, std::nullopt);
      if (keyframes.ok() && !keyframes->empty()) {
        out << "  curl -H \"Authorization: Bearer $TOKEN\" -o keyframe.jpg " << base << "/v1/maps/"
            << map.id << "/keyframes/" << keyframes->front().id << "/image\n";
      }
    }
  }
  out << std::flush;
  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  err << "exosense serve: stopping (signal " << signal_number << ")\n";
  server.Stop();
  return 0;
}

}  // namespace exo::cli
