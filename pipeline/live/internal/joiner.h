// The live loop's meeting point of keyframes and their submaps (live_loop.h's sink stage).
#ifndef EXO_PIPELINE_LIVE_INTERNAL_JOINER_H_
#define EXO_PIPELINE_LIVE_INTERNAL_JOINER_H_

#include <condition_variable>
#include <map>
#include <mutex>
#include <optional>
#include <utility>

#include "core/map_sink.h"

namespace exo::pipeline::live::internal {

// Keyframes (from the keyframe stage) and their submaps (from the terrain stage) meet here and
// leave in keyframe order, each once both halves are in.
class Joiner {
 public:
  explicit Joiner(bool with_submaps) : with_submaps_(with_submaps) {}

  void AddKeyframe(int32_t seq, core::KeyframeData keyframe) {
    std::lock_guard<std::mutex> lock(mutex_);
    entries_[seq].keyframe = std::move(keyframe);
    ready_.notify_all();
  }
  void AddSubmap(int32_t seq, core::SubmapData submap) {
    std::lock_guard<std::mutex> lock(mutex_);
    entries_[seq].submap = std::move(submap);
    ready_.notify_all();
  }
  // The producers are done (normally or not): what is complete still leaves, then Next ends.
  void KeyframesDone() { SetDone(&keyframes_done_); }
  void SubmapsDone() { SetDone(&submaps_done_); }

  // The next keyframe in order with its submap; waits. Empty once the producers are done and
  // nothing complete is left.
  std::optional<std::pair<core::KeyframeData, std::optional<core::SubmapData>>> Next() {
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      auto it = entries_.find(next_);
      if (it != entries_.end() && it->second.keyframe &&
          (!with_submaps_ || it->second.submap || submaps_done_)) {
        auto out = std::make_pair(*std::move(it->second.keyframe), std::move(it->second.submap));
        entries_.erase(it);
        ++next_;
        return out;
      }
      if (keyframes_done_ && (!with_submaps_ || submaps_done_)) return std::nullopt;
      ready_.wait(lock);
    }
  }
  size_t pending() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return entries_.size();
  }

 private:
  struct Entry {
    std::optional<core::KeyframeData> keyframe;
    std::optional<core::SubmapData> submap;
  };
  void SetDone(bool* flag) {
    std::lock_guard<std::mutex> lock(mutex_);
    *flag = true;
    ready_.notify_all();
  }
  const bool with_submaps_;
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  std::map<int32_t, Entry> entries_;  // Guarded by mutex_, as are the three below.
  int32_t next_ = 0;
  bool keyframes_done_ = false;
  bool submaps_done_ = false;
};

}  // namespace exo::pipeline::live::internal

#endif  // EXO_PIPELINE_LIVE_INTERNAL_JOINER_H_
