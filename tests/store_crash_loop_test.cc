// Crash loop (issues 4, 25): a child process (store_ingest_child) ingests sessions chunk by chunk,
// merges each committed session into the served version, aborts every second session and collects
// garbage after it, and is killed with SIGKILL at seeded random moments, 50 times: during uploads,
// commits, merges and garbage collection. After each kill the store must open, pass its checks,
// hold every acknowledged chunk, committed version and merge, and show no partial chunk or
// version. The next child resumes the open session by resending its chunks, which the store must
// acknowledge again without storing them twice, and merges a session version a kill left pending.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "storage/map_store.h"
#include "tests/store_reliability.h"
#include "tests/store_test_data.h"

namespace exo::testing {
namespace {

using storage::CheckLevel;
using storage::MapStore;
using storage::SessionRecord;
using storage::SessionState;
using storage::VersionRecord;

// store_ingest_child with stdout on a pipe (read line by line) and stderr appended to a log.
class IngestChild {
 public:
  IngestChild(const std::vector<std::string>& argv, const std::string& log_path) {
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC) != 0) return;
    std::vector<char*> args;
    for (const std::string& arg : argv) args.push_back(const_cast<char*>(arg.c_str()));
    args.push_back(nullptr);
    // posix_spawn rather than fork: glibc spawns with vfork semantics, which does not copy the
    // parent's page tables -- under ASan (a large shadow and quarantine) fork+exec cost more than
    // the child's whole run. The child sets PR_SET_PDEATHSIG itself.
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 1);  // The copy on 1 loses O_CLOEXEC.
    posix_spawn_file_actions_addopen(&actions, 2, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND,
                                     0644);
    if (::posix_spawn(&pid_, args[0], &actions, nullptr, args.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&actions);
    ::close(fds[1]);
    read_fd_ = fds[0];
  }
  ~IngestChild() {
    Kill();
    if (read_fd_ >= 0) ::close(read_fd_);
  }
  IngestChild(const IngestChild&) = delete;
  IngestChild& operator=(const IngestChild&) = delete;

  bool started() const { return pid_ > 0 && read_fd_ >= 0; }

  // The next complete line, waiting until `deadline`; nullopt on end of file or timeout.
  std::optional<std::string> ReadLine(std::chrono::steady_clock::time_point deadline) {
    while (true) {
      if (const size_t end = buffer_.find('\n'); end != std::string::npos) {
        std::string line = buffer_.substr(0, end);
        buffer_.erase(0, end + 1);
        return line;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return std::nullopt;
      pollfd fd{read_fd_, POLLIN, 0};
      if (::poll(&fd, 1, static_cast<int>(left.count())) <= 0) continue;
      char chunk[4096];
      const ssize_t n = ::read(read_fd_, chunk, sizeof(chunk));
      if (n <= 0) return std::nullopt;  // The child closed stdout: it exited or was killed.
      buffer_.append(chunk, static_cast<size_t>(n));
    }
  }

  // SIGKILL and wait. Returns the wait status (-1 when the child was already reaped).
  int Kill() {
    if (pid_ <= 0) return -1;
    ::kill(pid_, SIGKILL);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
    return status;
  }

  // After Kill(): every line still in the pipe (the last one only if it was complete).
  std::vector<std::string> DrainLines() {
    std::vector<std::string> lines;
    const auto now = std::chrono::steady_clock::now();
    while (std::optional<std::string> line = ReadLine(now + std::chrono::seconds(5))) {
      lines.push_back(*std::move(line));
    }
    return lines;
  }

 private:
  pid_t pid_ = -1;
  int read_fd_ = -1;
  std::string buffer_;
};

// What the children reported over all runs: the parent's model of what must be in the store.
struct IngestModel {
  std::map<int64_t, std::set<std::string>> acked_chunks;  // session -> chunk ids acknowledged.
  std::map<int64_t, int64_t> committed;                   // session -> version printed.
  std::map<int64_t, int64_t> merged;  // session version -> merge version printed.
  std::set<int64_t> aborting;         // Sessions an abort was started for (may have happened).
  std::set<int64_t> resumed;
  int resumes = 0;
  int aborts = 0;
  int collections = 0;

  // Applies one protocol line; false when the line is malformed or contradicts the model.
  bool Apply(const std::string& line, std::string* error) {
    std::istringstream in(line);
    std::string event;
    in >> event;
    int64_t session = 0;
    if (event == "opening" || event == "opened" || event == "collecting") return true;
    if (!(in >> session)) {
      *error = "malformed line '" + line + "'";
      return false;
    }
    if (event == "ack") {
      std::string chunk;
      in >> chunk;
      acked_chunks[session].insert(chunk);
    } else if (event == "committed") {
      int64_t version = 0;
      in >> version;
      if (committed.count(session) > 0) {
        *error = "session " + std::to_string(session) + " committed twice";
        return false;
      }
      committed[session] = version;
    } else if (event == "resume") {
      if (committed.count(session) > 0) {
        *error = "resumed session " + std::to_string(session) + ", which was committed";
        return false;
      }
      resumed.insert(session);
      ++resumes;
    } else if (event == "abort" || event == "aborting") {
      aborting.insert(session);
      aborts += event == "abort";
    } else if (event == "aborted") {
      ++aborts;
    } else if (event == "merged") {
      int64_t merge = 0;
      in >> merge;
      if (!merged.emplace(session, merge).second) {
        *error = "version " + std::to_string(session) + " merged twice";
        return false;
      }
    } else if (event == "collected") {
      ++collections;
    } else if (event != "begin" && event != "committing" && event != "merging") {
      *error = "unknown event in '" + line + "'";
      return false;
    }
    return true;
  }
};

class CrashLoopTest : public StoreReliabilityTest {
 protected:
  static constexpr int kRuns = 50;
  static constexpr int kChunksPerSession = 4;
  static constexpr char kMap[] = "crash-loop";
  const ChunkShape shape_;  // 3 keyframes of 2 KB + 1 KB per chunk.

  // Everything the model says must hold, checked through a freshly opened store. Cheap checks
  // (counts of every session and version) run after every kill; chunk ids are read for the
  // sessions the last run touched (`touched`), and version content for new versions and the
  // latest. `thorough` re-reads everything and runs Check(kFull) too.
  void VerifyStore(const IngestModel& model, int run, const std::set<int64_t>& touched,
                   bool thorough) {
    SCOPED_TRACE("after run " + std::to_string(run));
    StatusOr<std::unique_ptr<MapStore>> opened = storage::OpenSqliteMapStore(Path("map.db"));
    EXO_ASSERT_OK(opened);
    MapStore* store = opened->get();
    // What `exosense db check` runs by default (SQLite's integrity_check and the store's own
    // checks), after every kill.
    const std::vector<std::string> checked = CheckProblems(store, CheckLevel::kIntegrity);
    ASSERT_TRUE(checked.empty()) << Join(checked);
    if (thorough) {
      const std::vector<std::string> full = CheckProblems(store, CheckLevel::kFull);
      ASSERT_TRUE(full.empty()) << Join(full);
    }
    StatusOr<storage::MapSummary> map = store->FindMap(kMap);
    if (map.status().code() == StatusCode::kNotFound) {
      // Killed before the first BeginSession committed: nothing may have been acknowledged.
      ASSERT_TRUE(model.acked_chunks.empty() && model.committed.empty());
      return;
    }
    EXO_ASSERT_OK(map);
    StatusOr<std::vector<SessionRecord>> sessions = store->ListSessions(map->id);
    EXO_ASSERT_OK(sessions);

    // Chunks are atomic and idempotent: each session holds chunks c0..c(n-1) (the child writes
    // them in order), each once, with all their keyframes; acknowledged ones are among them.
    int open_sessions = 0;
    int committed_sessions = 0;
    for (const SessionRecord& s : *sessions) {
      const std::string name = "session " + std::to_string(s.id);
      open_sessions += s.state == SessionState::kOpen;
      committed_sessions += s.state == SessionState::kCommitted;
      if (s.state == SessionState::kAborted) {
        // Only the child aborts, and garbage collection may have purged what it held (Check
        // finds what a purge left half done).
        EXPECT_EQ(model.aborting.count(s.id), 1u) << name << " was aborted but never by the child";
        EXPECT_EQ(model.committed.count(s.id), 0u) << name << " was acknowledged as committed";
        continue;
      }
      EXPECT_EQ(s.keyframe_count, s.chunk_count * shape_.keyframes_per_chunk)
          << name << ": a chunk is partial or duplicated";
      // The chunks a session holds are c0..c(chunk_count - 1): read for the sessions the run
      // wrote to (an untouched one cannot change) and for all of them when thorough.
      std::set<std::string> stored;
      for (int c = 0; c < s.chunk_count; ++c) stored.insert(testing::ChunkId(c));
      if (thorough || touched.count(s.id) > 0 || s.state == SessionState::kOpen) {
        StatusOr<std::vector<std::string>> ids = store->ListChunkIds(s.id);
        EXO_ASSERT_OK(ids);
        EXPECT_EQ(std::set<std::string>(ids->begin(), ids->end()), stored)
            << name << " holds chunks other than c0..c" << s.chunk_count - 1;
        EXPECT_EQ(ids->size(), stored.size()) << name << " lists a chunk twice";
      }
      if (auto it = model.acked_chunks.find(s.id); it != model.acked_chunks.end()) {
        for (const std::string& chunk : it->second) {
          EXPECT_EQ(stored.count(chunk), 1u) << name << " lost acknowledged chunk " << chunk;
        }
      }
      if (s.state == SessionState::kCommitted) {
        EXPECT_EQ(s.chunk_count, kChunksPerSession) << name << " was committed incomplete";
      }
      if (model.committed.count(s.id) > 0) {
        EXPECT_EQ(s.state, SessionState::kCommitted) << name << " was acknowledged as committed";
      }
    }
    for (const auto& [session, chunks] : model.acked_chunks) {
      EXPECT_TRUE(std::any_of(sessions->begin(), sessions->end(),
                              [&](const SessionRecord& s) { return s.id == session; }))
          << "acknowledged session " << session << " is missing";
    }
    // The child resumes the open session instead of starting another one.
    EXPECT_LE(open_sessions, 1);

    StatusOr<std::vector<VersionRecord>> versions = store->ListVersions(map->id);
    EXO_ASSERT_OK(versions);
    // A session is committed exactly when its version exists: the commit is one transaction.
    const auto session_versions =
        std::count_if(versions->begin(), versions->end(),
                      [](const VersionRecord& v) { return v.kind == "session"; });
    EXPECT_EQ(static_cast<int>(session_versions), committed_sessions);
    std::map<int64_t, const VersionRecord*> by_id;
    for (const VersionRecord& v : *versions) by_id[v.id] = &v;
    for (const auto& [session, version] : model.committed) {
      auto it = by_id.find(version);
      ASSERT_NE(it, by_id.end()) << "acknowledged version " << version << " is missing";
      EXPECT_EQ(it->second->session_id, session);
    }
    // Every acknowledged merge is there, of its session version; a session version is merged at
    // most once (the child merges a pending one on its next start).
    std::map<int64_t, int> merges_of;
    for (const VersionRecord& v : *versions) {
      if (v.kind == "merge" && v.parent_ids.size() == 2) ++merges_of[v.parent_ids[1]];
    }
    for (const auto& [pending, merge] : model.merged) {
      auto it = by_id.find(merge);
      ASSERT_NE(it, by_id.end()) << "acknowledged merge " << merge << " is missing";
      EXPECT_EQ(it->second->kind, "merge");
      EXPECT_EQ(it->second->parent_ids.back(), pending) << "merge " << merge;
    }
    for (const auto& [pending, count] : merges_of) {
      EXPECT_EQ(count, 1) << "version " << pending << " was merged " << count << " times";
    }
    merged_.clear();
    for (const auto& [pending, count] : merges_of) merged_.insert(pending);
    committed_.clear();
    for (const SessionRecord& s : *sessions) {
      if (s.state == SessionState::kCommitted) committed_.insert(s.id);
    }
    // Versions are immutable, so each one's content is checked when first seen and when
    // thorough; counts and parents of all of them, and the newest's content, every time.
    std::set<size_t> deep;
    for (size_t i = 0; i < versions->size(); ++i) {
      if (thorough || i + 1 == versions->size() || deep_checked_.insert((*versions)[i].id).second) {
        deep.insert(i);
      }
    }
    std::vector<std::string> problems;
    VersionChecker checker(store, map->id);
    if (!thorough) checker.Seed(*sessions);  // Thorough: GetSession for each version's session.
    checker.CheckVersions(*versions, deep, &problems);
    EXPECT_TRUE(problems.empty()) << Join(problems);
    if (std::optional<int64_t> served = ServedVersion(*versions)) {  // The newest merge.
      EXPECT_EQ(map->latest_version_id, *served);
      EXPECT_EQ(map->keyframe_count, by_id[*served]->keyframe_count);
    }
  }

  std::set<int64_t> deep_checked_;
  std::set<int64_t> merged_;     // Session versions a merge names, at the last check.
  std::set<int64_t> committed_;  // Committed sessions, at the last check.
};

TEST_F(CrashLoopTest, AcknowledgedDataSurvivesSigkillAnywhere) {
  const std::string db = Path("map.db");
  const std::vector<std::string> argv = {
      EXO_INGEST_CHILD, "--merge",
      "--db",           db,
      "--map",          kMap,
      "--chunks",       std::to_string(kChunksPerSession),
      "--keyframes",    std::to_string(shape_.keyframes_per_chunk),
      "--color-bytes",  std::to_string(shape_.color_bytes),
      "--depth-bytes",  std::to_string(shape_.depth_bytes),
      "--abort-every",  "2",
      "--gc-every",     "2"};
  // Each run prints "opening", "opened" (then resume and merging/merged of what the last kill
  // left), then per pair of sessions: begin, kChunksPerSession acks, committing, committed,
  // merging, merged; begin, 2 acks, aborting, aborted, collecting, collected. Each run's kill
  // targets one kind of write, in turn: the open (inside OpenSqliteMapStore, which recovers the WAL
  // the previous kill left), an upload (after one of the first six acks), a commit, a merge or a
  // collection (after the first or second "committing", "merging" or "collecting"); it follows
  // that event by 0-2.5 ms. The delay spans one to a few store calls (a chunk write takes ~1 ms on
  // tmpfs in release, more under ASan or with fsyncs to a disk), and the child spends nearly all
  // its time inside store calls, so most kills interrupt the write.
  const std::vector<std::string> targets = {"opening", "ack", "committing", "merging",
                                            "collecting"};
  std::mt19937 rng(20240417);  // Fixed: the same kill plan on every run of the test.
  std::uniform_int_distribution<int> ack_number(1, 6), other_number(1, 2);
  std::uniform_int_distribution<int> delay_us(0, 2500);

  IngestModel model;
  std::map<std::string, int> planned;      // Target event -> runs.
  std::map<std::string, int> kills_after;  // Last event seen before the kill -> count.
  int commits_interrupted = 0, merges_interrupted = 0, collections_interrupted = 0;
  const auto started = std::chrono::steady_clock::now();
  for (int run = 0; run < kRuns; ++run) {
    SCOPED_TRACE("run " + std::to_string(run));
    const std::string& target = targets[static_cast<size_t>(run) % targets.size()];
    const int occurrence = target == "opening" ? 1
                           : target == "ack"   ? ack_number(rng)
                                               : other_number(rng);
    const int kill_delay_us = delay_us(rng);
    ++planned[target];

    IngestChild child(argv, Path("child.log"));
    ASSERT_TRUE(child.started());
    std::vector<std::string> lines;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    for (int seen = 0; seen < occurrence;) {
      std::optional<std::string> line = child.ReadLine(deadline);
      ASSERT_TRUE(line.has_value())
          << "the child stopped or stalled after " << lines.size() << " events; its log:\n"
          << ReadFile(Path("child.log"));
      seen += line->substr(0, line->find(' ')) == target;
      lines.push_back(*std::move(line));
    }
    std::this_thread::sleep_for(std::chrono::microseconds(kill_delay_us));
    const int status = child.Kill();
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
        << "the child exited on its own (status " << status << "); its log:\n"
        << ReadFile(Path("child.log"));
    for (std::string& line : child.DrainLines()) lines.push_back(std::move(line));

    std::set<int64_t> touched;  // Sessions this run reported on.
    for (const std::string& line : lines) {
      std::string error;
      ASSERT_TRUE(model.Apply(line, &error)) << error;
      std::istringstream words(line);
      std::string event;
      int64_t session = 0;
      if (words >> event >> session) touched.insert(session);
    }
    std::istringstream last(lines.empty() ? std::string("none") : lines.back());
    std::string last_event;
    int64_t last_id = 0;
    last >> last_event >> last_id;
    ++kills_after[last_event];
    ASSERT_NO_FATAL_FAILURE(VerifyStore(model, run, touched, /*thorough=*/run % 10 == 9));
    // Killed after "committing" (or "merging") and the session is not committed (the version not
    // merged): the kill interrupted CommitSession (the merge's WriteVersion), which left nothing;
    // after "collecting": CollectGarbage.
    if (last_event == "committing" && committed_.count(last_id) == 0) ++commits_interrupted;
    if (last_event == "merging" && merged_.count(last_id) == 0) ++merges_interrupted;
    if (last_event == "collecting") ++collections_interrupted;
  }
  ASSERT_NO_FATAL_FAILURE(VerifyStore(model, kRuns, {}, /*thorough=*/true));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();

  // The loop must have exercised what it claims: commits, and resumed uploads whose resent
  // chunks were acknowledged again without being stored twice (VerifyStore's counts).
  EXPECT_GE(model.committed.size(), 5u);
  EXPECT_GE(model.resumes, 5);
  EXPECT_GE(model.merged.size(), 5u);
  EXPECT_GE(model.collections, 3);
  // Ten kills aimed at each kind of write (the plan is fixed); where each landed is printed.
  for (const std::string& target : targets) EXPECT_EQ(planned[target], kRuns / 5) << target;
  std::string summary;
  for (const auto& [event, count] : kills_after) {
    summary += " " + event + "=" + std::to_string(count);
  }
  std::printf(
      "[crash loop] %d runs in %.1f s: %zu versions and %zu merges acknowledged, %d resumes, %d "
      "aborts, %d collections; %d commits, %d merges and %d collections interrupted; kills "
      "after:%s\n",
      kRuns, seconds, model.committed.size(), model.merged.size(), model.resumes, model.aborts,
      model.collections, commits_interrupted, merges_interrupted, collections_interrupted,
      summary.c_str());
}

}  // namespace
}  // namespace exo::testing
