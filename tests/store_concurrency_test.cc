// Concurrency (issue 4): reader threads on the writer's store object and on a second read-only
// handle call ListMaps / ListVersions / GetVersion / ListKeyframes / GetKeyframeImage in a loop
// while a writer commits sessions chunk by chunk, aborts some and collects garbage. Readers never
// fail and never see an incomplete version or a version whose parent is missing.
#include <atomic>
#include <cstdio>
#include <mutex>
#include <optional>
#include <random>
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
using storage::KeyframeRecord;
using storage::MapStore;
using storage::VersionRecord;

class ConcurrencyTest : public StoreReliabilityTest {
 protected:
  static constexpr char kMap[] = "busy";
};

TEST_F(ConcurrencyTest, ReadersSeeOnlyCompleteVersionsWhileWriterCommits) {
  constexpr int kWriterSessions = 24;
  constexpr int kSharedReaders = 2;  // Threads on the writer's store object.
  const ChunkShape shape{.keyframes_per_chunk = 2, .color_bytes = 1024, .depth_bytes = 512};
  const std::string db = Path("map.db");
  StatusOr<std::unique_ptr<MapStore>> opened = storage::OpenSqliteMapStore(db);
  EXO_ASSERT_OK(opened);
  MapStore* store = opened->get();
  // A first version before the readers start, so that the map exists.
  StatusOr<std::pair<int64_t, int64_t>> first = WriteSession(store, kMap, 1, shape);
  EXO_ASSERT_OK(first);
  StatusOr<storage::MapSummary> map = store->FindMap(kMap);
  EXO_ASSERT_OK(map);
  const int64_t map_id = map->id;
  // A second handle, as another process (the server beside an ingest) would have.
  storage::SqliteMapStoreOptions read_only;
  read_only.read_only = true;
  StatusOr<std::unique_ptr<MapStore>> other = storage::OpenSqliteMapStore(db, read_only);
  EXO_ASSERT_OK(other);

  std::mutex mutex;
  std::vector<std::string> errors;  // Guarded by mutex.
  const auto report = [&](const std::string& who, const std::string& what) {
    std::lock_guard<std::mutex> lock(mutex);
    if (errors.size() < 50) errors.push_back(who + ": " + what);
  };
  std::atomic<bool> writer_done{false};

  std::thread writer([&] {
    for (int i = 0; i < kWriterSessions; ++i) {
      StatusOr<int64_t> session = store->BeginSession(kMap, {});
      if (!session.ok()) return report("writer", session.status().ToString());
      // Several chunks, so readers run while a session is half written.
      for (int c = 0; c <= i % 3; ++c) {
        Status s = store->AppendChunk(*session, testing::MakeChunk(*session, c, shape));
        if (!s.ok()) return report("writer", s.ToString());
      }
      if (i % 5 == 4) {
        // Aborted sessions must never show up in a version, also after gc removes their data.
        if (Status s = store->AbortSession(*session); !s.ok()) {
          return report("writer", s.ToString());
        }
      } else if (StatusOr<int64_t> v = store->CommitSession(*session, {}); !v.ok()) {
        return report("writer", v.status().ToString());
      }
      if (i % 6 == 5) {
        // Gc rewrites pages and checkpoints the WAL while readers hold snapshots.
        if (StatusOr<storage::GcReport> gc = store->CollectGarbage(); !gc.ok()) {
          return report("writer", gc.status().ToString());
        }
      }
    }
  });

  std::vector<int> iterations(kSharedReaders + 1, 0);
  const auto read_loop = [&](int index, MapStore* reader) {
    const std::string who = "reader " + std::to_string(index);
    std::mt19937 rng(100 + index);
    VersionChecker checker(reader, map_id);
    // At least a few rounds even if the writer finishes first.
    while (!writer_done.load() || iterations[index] < 3) {
      ++iterations[index];
      StatusOr<std::vector<storage::MapSummary>> maps = reader->ListMaps();
      if (!maps.ok() || maps->size() != 1) {
        return report(who, "ListMaps: " + (maps.ok() ? std::to_string(maps->size()) + " maps"
                                                     : maps.status().ToString()));
      }
      const storage::MapSummary summary = maps->front();
      StatusOr<std::vector<VersionRecord>> versions = reader->ListVersions(map_id);
      if (!versions.ok()) return report(who, "ListVersions: " + versions.status().ToString());
      if (versions->empty() || !summary.latest_version_id ||
          versions->back().id < *summary.latest_version_id) {
        return report(who, "ListVersions is older than ListMaps before it");
      }
      // Counts and parents of all listed versions; content of the latest and one at random.
      std::uniform_int_distribution<size_t> pick(0, versions->size() - 1);
      std::vector<std::string> problems;
      checker.CheckVersions(*versions, {versions->size() - 1, pick(rng)}, &problems);
      for (const std::string& problem : problems) report(who, problem);
      if (!problems.empty()) return;
      // The summary's count belongs to the version it names (versions are immutable).
      StatusOr<VersionRecord> latest = reader->GetVersion(map_id, *summary.latest_version_id);
      if (!latest.ok()) return report(who, "GetVersion: " + latest.status().ToString());
      if (latest->keyframe_count != summary.keyframe_count) {
        return report(who, "ListMaps says version " + std::to_string(latest->id) + " has " +
                               std::to_string(summary.keyframe_count) + " keyframes, GetVersion " +
                               std::to_string(latest->keyframe_count));
      }
      StatusOr<VersionRecord> newest = reader->GetVersion(map_id, std::nullopt);
      if (!newest.ok() || newest->id < latest->id) {
        return report(who, "GetVersion(latest) went back in time or failed");
      }
      // One image, compared with what was written.
      StatusOr<std::vector<KeyframeRecord>> keyframes = reader->ListKeyframes(map_id, latest->id);
      if (!keyframes.ok() || keyframes->empty()) {
        return report(who, "ListKeyframes: " + keyframes.status().ToString());
      }
      const KeyframeRecord& k =
          (*keyframes)[std::uniform_int_distribution<size_t>(0, keyframes->size() - 1)(rng)];
      StatusOr<core::EncodedImage> image =
          reader->GetKeyframeImage(map_id, k.id, storage::ImageKind::kColor);
      if (!image.ok()) return report(who, "GetKeyframeImage: " + image.status().ToString());
      if (image->bytes != testing::PayloadBytes("color", k.session_id, k.seq, shape.color_bytes)) {
        return report(who, "keyframe " + std::to_string(k.id) + " has the wrong image");
      }
    }
  };
  std::vector<std::thread> readers;
  for (int i = 0; i < kSharedReaders; ++i) readers.emplace_back(read_loop, i, store);
  readers.emplace_back(read_loop, kSharedReaders, other->get());
  writer.join();
  writer_done = true;
  for (std::thread& reader : readers) reader.join();

  ASSERT_TRUE(errors.empty()) << Join(errors);
  for (int i = 0; i <= kSharedReaders; ++i) {
    EXPECT_GE(iterations[i], 3) << "reader " << i;
  }
  // Afterwards: every committed session has its version, every version is complete.
  StatusOr<std::vector<VersionRecord>> versions = store->ListVersions(map_id);
  EXO_ASSERT_OK(versions);
  EXPECT_EQ(versions->size(), 1u + kWriterSessions - kWriterSessions / 5);
  const std::vector<std::string> problems = CheckAllVersions(store, map_id);
  EXPECT_TRUE(problems.empty()) << Join(problems);
  const std::vector<std::string> check = CheckProblems(store, CheckLevel::kFull);
  EXPECT_TRUE(check.empty()) << Join(check);
  std::printf("[concurrency] reader iterations:");
  for (int n : iterations) std::printf(" %d", n);
  std::printf("\n");
}

}  // namespace
}  // namespace exo::testing
