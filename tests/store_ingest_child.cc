// The device side of store_reliability_test's crash loop: ingests sessions into a map store in
// chunks, forever, and reports on stdout what the store has acknowledged. The test kills it with
// SIGKILL at random moments and then checks that everything acknowledged survived.
//
//   store_ingest_child --db FILE --map NAME [--chunks N] [--keyframes K] [--color-bytes B]
//                      [--depth-bytes B] [--max-sessions S]
//
// Protocol, one line per event, flushed before the next store call (so a line on the pipe means
// the store call before it returned OK):
//   opening                     about to open the store (and recover it after a crash)
//   opened                      the store is open
//   abort <session_id>          an older open session was aborted (not expected normally)
//   resume <session_id>         the newest open session is resumed: all its chunks are resent
//   begin <session_id>          a new session was started
//   ack <session_id> <chunk_id> AppendChunk returned OK (for a resent chunk too)
//   committing <session_id>     CommitSession is about to be called
//   committed <session_id> <version_id>
// Resuming resends every chunk from c0 with the same content, like a device that does not know
// how far its upload got: stored chunks must be acknowledged again without being stored twice.
//
// Exit codes: 0 after --max-sessions sessions, 1 when a store call fails, 2 on bad usage.
#include <sys/prctl.h>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "storage/map_store.h"
#include "tests/store_test_data.h"

namespace exo {
namespace {

struct ChildOptions {
  std::string db;
  std::string map = "crash-loop";
  int chunks = 4;
  testing::ChunkShape shape;
  int max_sessions = 200;  // A guard: the test kills the child long before.
};

bool ParseOptions(int argc, char** argv, ChildOptions* options) {
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const std::string value = argv[i + 1];
    if (flag == "--db") {
      options->db = value;
    } else if (flag == "--map") {
      options->map = value;
    } else if (flag == "--chunks") {
      options->chunks = std::atoi(value.c_str());
    } else if (flag == "--keyframes") {
      options->shape.keyframes_per_chunk = std::atoi(value.c_str());
    } else if (flag == "--color-bytes") {
      options->shape.color_bytes = static_cast<size_t>(std::atol(value.c_str()));
    } else if (flag == "--depth-bytes") {
      options->shape.depth_bytes = static_cast<size_t>(std::atol(value.c_str()));
    } else if (flag == "--max-sessions") {
      options->max_sessions = std::atoi(value.c_str());
    } else {
      std::fprintf(stderr, "store_ingest_child: unknown flag %s\n", flag.c_str());
      return false;
    }
  }
  if (argc % 2 != 1 || options->db.empty() || options->chunks < 1 ||
      options->shape.keyframes_per_chunk < 1 || options->max_sessions < 1) {
    std::fprintf(stderr, "usage: store_ingest_child --db FILE --map NAME [--chunks N] ...\n");
    return false;
  }
  return true;
}

// One protocol line, flushed at once: the parent may kill us right after.
void Say(const std::string& line) {
  std::fputs((line + "\n").c_str(), stdout);
  std::fflush(stdout);
}

int Fail(const std::string& what, const Status& status) {
  std::fprintf(stderr, "store_ingest_child: %s: %s\n", what.c_str(), status.ToString().c_str());
  return 1;
}

// The session to continue with: the newest open one of the map (older open ones are aborted, so
// at most one is ever open), or none.
StatusOr<std::optional<int64_t>> FindResumableSession(storage::MapStore* store,
                                                      const std::string& map_name) {
  StatusOr<storage::MapSummary> map = store->FindMap(map_name);
  if (map.status().code() == StatusCode::kNotFound) return std::optional<int64_t>();
  if (!map.ok()) return map.status();
  EXO_ASSIGN_OR_RETURN(std::vector<storage::SessionRecord> sessions, store->ListSessions(map->id));
  std::vector<int64_t> open;
  for (const storage::SessionRecord& s : sessions) {
    if (s.state == storage::SessionState::kOpen) open.push_back(s.id);
  }
  if (open.empty()) return std::optional<int64_t>();
  for (size_t i = 0; i + 1 < open.size(); ++i) {
    EXO_RETURN_IF_ERROR(store->AbortSession(open[i]));
    Say("abort " + std::to_string(open[i]));
  }
  return std::optional<int64_t>(open.back());
}

int Run(const ChildOptions& options) {
  Say("opening");
  StatusOr<std::unique_ptr<storage::MapStore>> opened = storage::OpenSqliteMapStore(options.db);
  if (!opened.ok()) return Fail("open " + options.db, opened.status());
  storage::MapStore* store = opened->get();
  Say("opened");

  StatusOr<std::optional<int64_t>> resumable = FindResumableSession(store, options.map);
  if (!resumable.ok()) return Fail("find open session", resumable.status());
  const std::optional<int64_t> resumed = *resumable;
  if (resumed) Say("resume " + std::to_string(*resumed));

  for (int n = 0; n < options.max_sessions; ++n) {
    int64_t session = 0;
    if (n == 0 && resumed) {
      session = *resumed;
    } else {
      core::SessionInfo info;
      info.device = "crash-loop-child";
      info.source = "store_ingest_child";
      info.pose_source = "odometry";
      StatusOr<int64_t> begun = store->BeginSession(options.map, info);
      if (!begun.ok()) return Fail("BeginSession", begun.status());
      session = *begun;
      Say("begin " + std::to_string(session));
    }
    const std::string sid = std::to_string(session);
    for (int c = 0; c < options.chunks; ++c) {
      const core::SessionChunk chunk = testing::MakeChunk(session, c, options.shape);
      if (Status s = store->AppendChunk(session, chunk); !s.ok()) {
        return Fail("AppendChunk " + sid + " " + chunk.chunk_id, s);
      }
      Say("ack " + sid + " " + chunk.chunk_id);
    }
    Say("committing " + sid);
    core::VersionRequest request;
    request.description = "session " + sid;
    StatusOr<int64_t> version = store->CommitSession(session, request);
    if (!version.ok()) return Fail("CommitSession " + sid, version.status());
    Say("committed " + sid + " " + std::to_string(*version));
  }
  return 0;
}

}  // namespace
}  // namespace exo

int main(int argc, char** argv) {
  // Die with the test that started us, so a crashed test leaves no writer behind.
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  exo::ChildOptions options;
  if (!exo::ParseOptions(argc, argv, &options)) return 2;
  return exo::Run(options);
}
