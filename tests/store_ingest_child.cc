// The device side of store_reliability_test's crash loop: ingests sessions into a map store in
// chunks, forever, and reports on stdout what the store has acknowledged. The test kills it with
// SIGKILL at random moments and then checks that everything acknowledged survived.
//
//   store_ingest_child --db FILE --map NAME [--chunks N] [--keyframes K] [--color-bytes B]
//                      [--depth-bytes B] [--max-sessions S] [--merge] [--abort-every A]
//                      [--gc-every G]
//
// With --merge, each committed session (pending on the served version) is merged into it at once,
// as a merge job's last step writes its result (WriteVersion of kind "merge", parents [served,
// session version], the keyframes of both at their poses, conditional on the served version), and
// a pending version a kill left behind is merged on the next start before anything else. With
// --abort-every A, every A-th session is begun, given two chunks and aborted; with --gc-every G,
// garbage is collected after every G-th session (so the aborted sessions' raw data is purged).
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
//   merging <version_id>        WriteVersion for that pending session version is about to run
//   merged <version_id> <merge_version_id>
//   aborting <session_id>       AbortSession is about to be called
//   aborted <session_id>
//   collecting                  CollectGarbage is about to be called
//   collected <sessions_purged>
// Resuming resends every chunk from c0 with the same content, like a device that does not know
// how far its upload got: stored chunks must be acknowledged again without being stored twice.
//
// Exit codes: 0 after --max-sessions sessions, 1 when a store call fails, 2 on bad usage.
#include <sys/prctl.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <set>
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
  bool merge = false;
  int abort_every = 0;
  int gc_every = 0;
};

bool ParseOptions(int argc, char** argv, ChildOptions* options) {
  int i = 1;
  for (; i < argc && std::string(argv[i]) == "--merge"; ++i) options->merge = true;
  for (; i + 1 < argc; i += 2) {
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
    } else if (flag == "--abort-every") {
      options->abort_every = std::atoi(value.c_str());
    } else if (flag == "--gc-every") {
      options->gc_every = std::atoi(value.c_str());
    } else {
      std::fprintf(stderr, "store_ingest_child: unknown flag %s\n", flag.c_str());
      return false;
    }
  }
  if (i != argc || options->db.empty() || options->chunks < 1 ||
      options->shape.keyframes_per_chunk < 1 || options->max_sessions < 1 ||
      options->abort_every < 0 || options->gc_every < 0) {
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

// Merges every pending session version of the map into the served version, oldest first.
Status MergePending(storage::MapStore* store, const std::string& map_name) {
  StatusOr<storage::MapSummary> map = store->FindMap(map_name);
  if (map.status().code() == StatusCode::kNotFound) return Status::Ok();
  EXO_RETURN_IF_ERROR(map.status());
  EXO_ASSIGN_OR_RETURN(std::vector<storage::VersionRecord> versions, store->ListVersions(map->id));
  std::set<int64_t> merged;  // Session versions a merge names (a session version stays "pending").
  for (const storage::VersionRecord& v : versions) {
    if (v.kind == "merge") merged.insert(v.parent_ids.begin(), v.parent_ids.end());
  }
  for (const storage::VersionRecord& pending : versions) {
    if (!pending.pending() || merged.count(pending.id) > 0) continue;
    EXO_ASSIGN_OR_RETURN(storage::VersionRecord served, store->GetVersion(map->id, std::nullopt));
    storage::VersionWrite write;
    write.kind = "merge";
    write.parent_ids = {served.id, pending.id};
    write.description = "merge of version " + std::to_string(pending.id);
    write.expected_latest_id = served.id;
    EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> base,
                         store->ListKeyframes(map->id, served.id));
    EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> added,
                         store->ListKeyframes(map->id, pending.id));
    for (const storage::KeyframeRecord& k : base) {
      write.content.poses.push_back({{k.session_id, k.seq}, k.T_world_body});
    }
    for (const storage::KeyframeRecord& k : added) {
      if (k.session_id == pending.session_id) {
        write.content.poses.push_back({{k.session_id, k.seq}, k.T_world_body});
      }
    }
    Say("merging " + std::to_string(pending.id));
    EXO_ASSIGN_OR_RETURN(int64_t merged, store->WriteVersion(map->id, write));
    Say("merged " + std::to_string(pending.id) + " " + std::to_string(merged));
  }
  return Status::Ok();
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
  if (options.merge) {
    if (Status s = MergePending(store, options.map); !s.ok()) return Fail("merge", s);
  }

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
    const bool abort =
        options.abort_every > 0 && n % options.abort_every == options.abort_every - 1;
    for (int c = 0; c < (abort ? std::min(2, options.chunks) : options.chunks); ++c) {
      const core::SessionChunk chunk = testing::MakeChunk(session, c, options.shape);
      if (Status s = store->AppendChunk(session, chunk); !s.ok()) {
        return Fail("AppendChunk " + sid + " " + chunk.chunk_id, s);
      }
      Say("ack " + sid + " " + chunk.chunk_id);
    }
    if (abort) {
      Say("aborting " + sid);
      if (Status s = store->AbortSession(session); !s.ok()) return Fail("AbortSession " + sid, s);
      Say("aborted " + sid);
    } else {
      Say("committing " + sid);
      core::VersionRequest request;
      request.description = "session " + sid;
      StatusOr<int64_t> version = store->CommitSession(session, request);
      if (!version.ok()) return Fail("CommitSession " + sid, version.status());
      Say("committed " + sid + " " + std::to_string(*version));
      if (options.merge) {
        if (Status s = MergePending(store, options.map); !s.ok()) return Fail("merge", s);
      }
    }
    if (options.gc_every > 0 && n % options.gc_every == options.gc_every - 1) {
      Say("collecting");
      StatusOr<storage::GcReport> gc = store->CollectGarbage();
      if (!gc.ok()) return Fail("CollectGarbage", gc.status());
      Say("collected " + std::to_string(gc->sessions_purged));
    }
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
