#include "server/internal/response_cache.h"

namespace exo::server::internal {

std::shared_ptr<const CachedResponse> ResponseCache::Find(const std::string& key) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = entries_.find(key);
  if (it == entries_.end()) return nullptr;
  lru_.splice(lru_.begin(), lru_, it->second.lru);
  return it->second.response;
}

void ResponseCache::Put(const std::string& key, std::shared_ptr<const CachedResponse> response) {
  const size_t size = response->body.size() + key.size();
  if (size > max_bytes_ / 4) return;
  std::lock_guard<std::mutex> lock(mutex_);
  if (entries_.count(key)) return;  // Another request rendered it meanwhile.
  lru_.push_front(key);
  entries_[key] = {std::move(response), lru_.begin()};
  bytes_ += size;
  while (bytes_ > max_bytes_ && !lru_.empty()) {
    auto it = entries_.find(lru_.back());
    bytes_ -= it->second.response->body.size() + it->first.size();
    entries_.erase(it);
    lru_.pop_back();
  }
}

}  // namespace exo::server::internal
