// A queue between two stages of the live loop: one or more producers, one consumer, at most
// `capacity` items. A full queue either makes the producer wait (a recording read as fast as
// possible: nothing is lost) or drops its oldest droppable item (a live source: the newest data
// matters most) and counts it. Items for which `droppable` returns false are never dropped and
// never refused: they may take the queue past its capacity (the rule for the few items a map
// cannot do without, such as keyframe markers).
#ifndef EXO_PIPELINE_LIVE_INTERNAL_BOUNDED_QUEUE_H_
#define EXO_PIPELINE_LIVE_INTERNAL_BOUNDED_QUEUE_H_

#include <algorithm>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <utility>

namespace exo::pipeline::live::internal {

template <typename T>
class BoundedQueue {
 public:
  BoundedQueue(
      size_t capacity, bool wait_when_full,
      std::function<bool(const T&)> droppable = [](const T&) { return true; })
      : capacity_(capacity), wait_when_full_(wait_when_full), droppable_(std::move(droppable)) {}

  // Adds `item` (after waiting for room, or after dropping the oldest droppable item). Returns
  // false when the queue was closed meanwhile (the item is discarded).
  bool Push(T item) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (droppable_(item)) {
      if (wait_when_full_) {
        space_.wait(lock, [this] { return closed_ || queue_.size() < capacity_; });
      } else if (queue_.size() >= capacity_) {
        for (auto it = queue_.begin(); it != queue_.end(); ++it) {
          if (droppable_(*it)) {
            queue_.erase(it);
            ++dropped_;
            break;
          }
        }
      }
    }
    if (closed_) return false;
    queue_.push_back(std::move(item));
    high_water_ = std::max(high_water_, queue_.size());
    ready_.notify_one();
    return true;
  }

  // The next item; waits for one. Empty once the queue is closed and drained.
  std::optional<T> Pop() {
    std::unique_lock<std::mutex> lock(mutex_);
    ready_.wait(lock, [this] { return closed_ || !queue_.empty(); });
    if (queue_.empty()) return std::nullopt;
    T item = std::move(queue_.front());
    queue_.pop_front();
    space_.notify_one();
    return item;
  }

  // No more pushes: Pop drains what is queued, then returns empty; waiting producers return.
  void Close() {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
    ready_.notify_all();
    space_.notify_all();
  }

  size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return queue_.size();
  }
  size_t dropped() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return dropped_;
  }
  size_t high_water() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return high_water_;
  }

 private:
  const size_t capacity_;
  const bool wait_when_full_;
  const std::function<bool(const T&)> droppable_;
  mutable std::mutex mutex_;
  std::condition_variable ready_, space_;
  std::deque<T> queue_;  // Guarded by mutex_, as are the three below.
  bool closed_ = false;
  size_t dropped_ = 0;
  size_t high_water_ = 0;
};

}  // namespace exo::pipeline::live::internal

#endif  // EXO_PIPELINE_LIVE_INTERNAL_BOUNDED_QUEUE_H_
