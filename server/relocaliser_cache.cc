#include "server/relocaliser_cache.h"

#include <algorithm>

#include "pipeline/place/relocaliser.h"
#include "pipeline/place/vocabulary.h"
#include "server/relocalisation_index.h"

namespace exo::server {

// A cached version, or one being loaded (index null, loading true).
struct RelocaliserCache::Slot {
  bool loading = true;
  std::shared_ptr<const RelocalisationIndex> index;
  std::list<std::pair<int64_t, int64_t>>::iterator lru;
};

RelocaliserCache::RelocaliserCache(storage::MapStore* store, RelocaliserCacheOptions options)
    : store_(store), options_(std::move(options)) {}

RelocaliserCache::~RelocaliserCache() {
  std::vector<std::thread> background;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    background.swap(background_);
  }
  for (std::thread& t : background) t.join();
}

std::shared_ptr<const RelocalisationIndex> RelocaliserCache::NewestLoadedLocked(
    int64_t map_id, int64_t version_id) const {
  for (auto it = slots_.lower_bound({map_id, version_id}); it != slots_.begin();) {
    --it;
    if (it->first.first != map_id) break;
    if (!it->second->loading) return it->second->index;
  }
  return nullptr;
}

StatusOr<std::shared_ptr<const RelocalisationIndex>> RelocaliserCache::Get(
    int64_t map_id, std::optional<int64_t> version_id) {
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store_->GetVersion(map_id, version_id));
  const std::pair<int64_t, int64_t> key(map_id, version.id);
  const bool latest = !version_id.has_value();
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    auto it = slots_.find(key);
    if (it == slots_.end()) break;
    if (!it->second->loading) {
      ++stats_.hits;
      lru_.splice(lru_.begin(), lru_, it->second->lru);
      return it->second->index;
    }
    if (latest) {
      if (auto older = NewestLoadedLocked(map_id, version.id)) {
        ++stats_.stale;
        return older;
      }
    }
    loaded_.wait(lock);  // Another query loads it; it is there or gone when woken.
  }
  slots_[key] = std::make_unique<Slot>();
  if (latest) {
    if (auto older = NewestLoadedLocked(map_id, version.id)) {
      ++stats_.stale;
      background_.emplace_back([this, key] { (void)Fill(key); });
      return older;
    }
  }
  lock.unlock();
  return Fill(key);
}

StatusOr<std::shared_ptr<const RelocalisationIndex>> RelocaliserCache::Fill(
    std::pair<int64_t, int64_t> key) {
  StatusOr<std::shared_ptr<const RelocalisationIndex>> index = Load(key.first, key.second);
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = slots_.find(key);
  if (!index.ok()) {
    slots_.erase(it);
  } else {
    ++stats_.loads;
    it->second->loading = false;
    it->second->index = *index;
    lru_.push_front(key);
    it->second->lru = lru_.begin();
    stats_.cached_keyframes += (*index)->relocaliser->size();
    EvictLocked();
  }
  loaded_.notify_all();
  return index;
}

StatusOr<std::shared_ptr<const pipeline::place::Vocabulary>> RelocaliserCache::GetVocabulary() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (vocabulary_ != nullptr) return vocabulary_;
  }
  const std::string path = options_.vocabulary_path.empty()
                               ? pipeline::place::DefaultVocabularyPath()
                               : options_.vocabulary_path;
  EXO_ASSIGN_OR_RETURN(pipeline::place::Vocabulary loaded, pipeline::place::Vocabulary::Load(path));
  auto vocabulary = std::make_shared<const pipeline::place::Vocabulary>(std::move(loaded));
  std::lock_guard<std::mutex> lock(mutex_);
  if (vocabulary_ == nullptr) vocabulary_ = vocabulary;
  return vocabulary_;
}

StatusOr<std::shared_ptr<const RelocalisationIndex>> RelocaliserCache::Load(int64_t map_id,
                                                                            int64_t version_id) {
  EXO_ASSIGN_OR_RETURN(std::shared_ptr<const pipeline::place::Vocabulary> vocabulary,
                       GetVocabulary());
  RelocalisationIndexStats stats;
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<pipeline::place::Relocaliser> relocaliser,
                       LoadRelocaliser(store_, map_id, version_id, vocabulary, {}, &stats));
  if (relocaliser->size() == 0) {
    return FailedPreconditionError("version " + std::to_string(version_id) +
                                   " has no keyframe features to relocalise against");
  }
  auto index = std::make_shared<RelocalisationIndex>();
  index->map_id = map_id;
  index->version_id = version_id;
  index->relocaliser = std::move(relocaliser);
  index->keyframe_ids = std::move(stats.keyframe_ids);
  index->load_ms = stats.load_ms;
  return std::shared_ptr<const RelocalisationIndex>(std::move(index));
}

void RelocaliserCache::EvictLocked() {
  // The most recently used version stays even when it alone is over the budget.
  while (stats_.cached_keyframes > options_.max_keyframes && lru_.size() > 1) {
    const std::pair<int64_t, int64_t> key = lru_.back();
    lru_.pop_back();
    auto it = slots_.find(key);
    stats_.cached_keyframes -= it->second->index->relocaliser->size();
    slots_.erase(it);  // Queries still holding the index finish with it.
    ++stats_.evictions;
  }
}

RelocaliserCacheStats RelocaliserCache::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  RelocaliserCacheStats out = stats_;
  out.cached_versions = lru_.size();
  return out;
}

}  // namespace exo::server
