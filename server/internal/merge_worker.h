// The server's merge jobs run here: one background thread taking job ids in order, each run by
// server/merge_job.h's RunMergeJob (the code `exosense merge` runs). Jobs still queued in the
// store when the server starts (another process queued them, or the server stopped before
// running them) are picked up.
#ifndef EXO_SERVER_INTERNAL_MERGE_WORKER_H_
#define EXO_SERVER_INTERNAL_MERGE_WORKER_H_

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>

#include "server/merge_job.h"

namespace exo::server::internal {

class MergeWorker {
 public:
  using VocabularySource =
      std::function<StatusOr<std::shared_ptr<const pipeline::place::Vocabulary>>()>;
  MergeWorker(storage::MapStore* store, VocabularySource vocabulary);
  // Finishes the job running (a merge is not interrupted half-way), then stops.
  ~MergeWorker();
  MergeWorker(const MergeWorker&) = delete;
  MergeWorker& operator=(const MergeWorker&) = delete;

  // Starts the thread and queues the store's queued merge jobs.
  void Start();
  void Enqueue(int64_t job_id);

 private:
  void Run();

  storage::MapStore* store_;
  VocabularySource vocabulary_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<int64_t> queue_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace exo::server::internal

#endif  // EXO_SERVER_INTERNAL_MERGE_WORKER_H_
