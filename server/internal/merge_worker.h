// The server's merge jobs run here: one background thread taking job ids in order, each run by
// server/merge_job.h's RunMergeJob (the code `exosense merge` runs). Jobs still queued in the
// store when the server starts (another process queued them, or the server stopped before
// running them) are picked up, and so are merge jobs left running by a process that died (no
// progress for stale_after_s; looked for at the start and every minute while idle): a merge
// writes its version in one transaction, so running it again from the start is safe.
#ifndef EXO_SERVER_INTERNAL_MERGE_WORKER_H_
#define EXO_SERVER_INTERNAL_MERGE_WORKER_H_

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <set>
#include <thread>

#include "server/merge_job.h"

namespace exo::server::internal {

class MergeWorker {
 public:
  using VocabularySource =
      std::function<StatusOr<std::shared_ptr<const pipeline::place::Vocabulary>>()>;
  MergeWorker(storage::MapStore* store, VocabularySource vocabulary,
              double stale_after_s = storage::kJobStaleAfterS);
  // Finishes the job running (a merge is not interrupted half-way), then stops.
  ~MergeWorker();
  MergeWorker(const MergeWorker&) = delete;
  MergeWorker& operator=(const MergeWorker&) = delete;

  // Starts the thread and queues the store's queued and stale running merge jobs.
  void Start();
  void Enqueue(int64_t job_id);

 private:
  void Run();
  // Queues the store's merge jobs that are queued (with `queued`) or running but stale.
  void QueueWaiting(bool queued);

  storage::MapStore* store_;
  VocabularySource vocabulary_;
  const double stale_after_s_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<int64_t> queue_;
  std::set<int64_t> pending_;  // The ids in queue_.
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace exo::server::internal

#endif  // EXO_SERVER_INTERNAL_MERGE_WORKER_H_
