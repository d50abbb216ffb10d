// Shared checks of the map store's reliability tests (store_reliability_test: crash loop, fault
// injection, byte flips, concurrent readers).
//
// Every version those tests write is a plain session commit (no VersionRequest::content), so
// version i holds exactly the keyframes of the sessions of versions 1..i at their odometry poses,
// and all keyframe content comes from tests/store_test_data.h: a test can check any version
// completely from the store alone.
#ifndef EXO_TESTS_STORE_RELIABILITY_H_
#define EXO_TESTS_STORE_RELIABILITY_H_

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "storage/map_store.h"
#include "tests/store_test_data.h"

namespace exo::testing {

// "\n  line" per line, for assertion messages.
std::string Join(const std::vector<std::string>& lines);
std::string ReadFile(const std::string& path);  // Empty when unreadable.
void WriteFile(const std::string& path, const std::string& bytes);

// Checks the versions of one map (see the file comment for why the store alone suffices).
// Versions and committed sessions are immutable, so a checker may run while a writer adds
// versions; it judges only the versions it is given. Not thread-safe: one per thread.
class VersionChecker {
 public:
  VersionChecker(storage::MapStore* store, int64_t map_id) : store_(store), map_id_(map_id) {}

  // Checks `versions` (as returned by one ListVersions call, oldest first): each is a session
  // commit on the version served when it was written (the newest one not pending before it) or a
  // merge of that version with a session version (parents [served, session version]); each
  // keyframe_count is that of all keyframes of the sessions it holds (its parents' and its own);
  // and the full content (ListKeyframes: which sessions, seqs 0..n-1 of each, poses) of the
  // versions with index in `deep` (all when empty). Appends what is wrong to `problems`.
  void CheckVersions(const std::vector<storage::VersionRecord>& versions,
                     const std::set<size_t>& deep, std::vector<std::string>* problems);

  // Takes the keyframe counts of committed sessions from one ListSessions call instead of one
  // GetSession call per session.
  void Seed(const std::vector<storage::SessionRecord>& sessions);

  // Keyframe count of a committed session of the map (cached: committed sessions are immutable);
  // FailedPrecondition when the session is not committed or of another map.
  StatusOr<int32_t> CommittedSessionKeyframes(int64_t session_id);

 private:
  void CheckContent(const storage::VersionRecord& v, const std::set<int64_t>& sessions,
                    std::vector<std::string>* problems);

  storage::MapStore* store_;
  int64_t map_id_;
  std::map<int64_t, int32_t> session_keyframes_;
};

// The newest version that is not pending: the one the map serves.
std::optional<int64_t> ServedVersion(const std::vector<storage::VersionRecord>& versions);

// All versions of `map_id`, fully checked; problems as text (empty: sound).
std::vector<std::string> CheckAllVersions(storage::MapStore* store, int64_t map_id);

// The problems Check(level) reports, or the failure of Check itself as one problem.
std::vector<std::string> CheckProblems(storage::MapStore* store, storage::CheckLevel level);

// Everything a version holds, as text, so "intact" compares ids, sessions, seqs and exact poses.
StatusOr<std::string> VersionFingerprint(storage::MapStore* store, int64_t map_id,
                                         int64_t version_id);

// Writes one session of `chunks` chunks (tests/store_test_data.h) and commits it; returns
// (session id, version id).
StatusOr<std::pair<int64_t, int64_t>> WriteSession(storage::MapStore* store, const std::string& map,
                                                   int chunks, const ChunkShape& shape);

// A fresh directory per test (named after the test and the process), removed afterwards.
class StoreReliabilityTest : public ::testing::Test {
 protected:
  void SetUp() override;
  void TearDown() override;

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  std::filesystem::path dir_;
};

}  // namespace exo::testing

#endif  // EXO_TESTS_STORE_RELIABILITY_H_
