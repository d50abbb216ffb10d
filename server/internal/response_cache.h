// Rendered answers of immutable resources (a version's terrain pictures, meshes and grids never
// change once written), least recently used evicted first past a byte budget. Thread-safe.
// Internal to server/.
#ifndef EXO_SERVER_INTERNAL_RESPONSE_CACHE_H_
#define EXO_SERVER_INTERNAL_RESPONSE_CACHE_H_

#include <cstddef>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <string>

namespace exo::server::internal {

struct CachedResponse {
  std::string body;
  std::string content_type;
};

class ResponseCache {
 public:
  explicit ResponseCache(size_t max_bytes) : max_bytes_(max_bytes) {}

  std::shared_ptr<const CachedResponse> Find(const std::string& key);
  // Answers larger than a quarter of the budget are not kept.
  void Put(const std::string& key, std::shared_ptr<const CachedResponse> response);

 private:
  struct Entry {
    std::shared_ptr<const CachedResponse> response;
    std::list<std::string>::iterator lru;
  };
  const size_t max_bytes_;
  std::mutex mutex_;
  std::map<std::string, Entry> entries_;
  std::list<std::string> lru_;  // Front: most recently used.
  size_t bytes_ = 0;
};

}  // namespace exo::server::internal

#endif  // EXO_SERVER_INTERNAL_RESPONSE_CACHE_H_
