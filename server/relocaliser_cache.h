// The relocalisation service's indexes: one relocaliser per (map, version), loaded from the store
// on first use and kept warm for the next queries, least recently used evicted first when the
// indexed keyframes of all cached versions pass the budget. Concurrent first queries of one
// version share one load. A query for a map's latest version while a new version is loading is
// answered from the newest version already loaded (the answer names it), so a commit never
// stalls the devices relocalising in that home; a query naming a version waits for it.
// Thread-safe.
#ifndef EXO_SERVER_RELOCALISER_CACHE_H_
#define EXO_SERVER_RELOCALISER_CACHE_H_

#include <condition_variable>
#include <cstdint>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/map_sink.h"
#include "core/status.h"
#include "storage/map_store.h"

namespace exo::pipeline::place {
class Relocaliser;
class Vocabulary;
}  // namespace exo::pipeline::place

namespace exo::server {

struct RelocaliserCacheOptions {
  std::string vocabulary_path;  // Empty = the shipped vocabulary.
  // Keyframes indexed over all cached versions (~40 kB each with 500 ORB features). Default:
  // 20,000 (~0.8 GB). A version larger than the budget is still served, alone.
  size_t max_keyframes = 20000;
};

// One loaded version.
struct RelocalisationIndex {
  int64_t map_id = 0;
  int64_t version_id = 0;
  std::shared_ptr<const pipeline::place::Relocaliser> relocaliser;
  std::map<core::KeyframeRef, int64_t> keyframe_ids;  // Store id of each indexed keyframe.
  double load_ms = 0.0;
};

struct RelocaliserCacheStats {
  int64_t hits = 0;
  int64_t loads = 0;
  int64_t evictions = 0;
  int64_t stale = 0;  // Latest-version queries answered from an older version while it loaded.
  size_t cached_versions = 0;
  size_t cached_keyframes = 0;
};

class RelocaliserCache {
 public:
  RelocaliserCache(storage::MapStore* store, RelocaliserCacheOptions options);
  ~RelocaliserCache();

  // The index of a map's version (nullopt = latest), loading it when not cached. NotFound for an
  // unknown map or version; FailedPrecondition when the version has no keyframe features.
  StatusOr<std::shared_ptr<const RelocalisationIndex>> Get(int64_t map_id,
                                                           std::optional<int64_t> version_id);
  RelocaliserCacheStats stats() const;
  // The vocabulary the indexes use (loaded on first use; merge jobs share it).
  StatusOr<std::shared_ptr<const pipeline::place::Vocabulary>> GetVocabulary();

 private:
  struct Slot;
  StatusOr<std::shared_ptr<const RelocalisationIndex>> Load(int64_t map_id, int64_t version_id);
  // Loads into the slot of `key` (created loading) and publishes the result.
  StatusOr<std::shared_ptr<const RelocalisationIndex>> Fill(std::pair<int64_t, int64_t> key);
  // The newest loaded version of `map_id` older than `version_id`, or null.
  std::shared_ptr<const RelocalisationIndex> NewestLoadedLocked(int64_t map_id,
                                                                int64_t version_id) const;
  void EvictLocked();

  storage::MapStore* store_;
  const RelocaliserCacheOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable loaded_;
  std::shared_ptr<const pipeline::place::Vocabulary> vocabulary_;  // Loaded on first use.
  std::map<std::pair<int64_t, int64_t>, std::unique_ptr<Slot>> slots_;
  std::list<std::pair<int64_t, int64_t>> lru_;  // Front: most recently used.
  RelocaliserCacheStats stats_;
  std::vector<std::thread> background_;  // Loads of new latest versions; joined on destruction.
};

}  // namespace exo::server

#endif  // EXO_SERVER_RELOCALISER_CACHE_H_
