#include "server/internal/merge_worker.h"

#include <chrono>
#include <cstdio>

namespace exo::server::internal {

MergeWorker::MergeWorker(storage::MapStore* store, VocabularySource vocabulary,
                         double stale_after_s)
    : store_(store), vocabulary_(std::move(vocabulary)), stale_after_s_(stale_after_s) {}

MergeWorker::~MergeWorker() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void MergeWorker::Start() {
  QueueWaiting(/*queued=*/true);
  thread_ = std::thread([this] { Run(); });
}

void MergeWorker::QueueWaiting(bool queued) {
  StatusOr<std::vector<storage::MapSummary>> maps = store_->ListMaps();
  if (!maps.ok()) return;
  for (const storage::MapSummary& map : *maps) {
    StatusOr<std::vector<storage::JobRecord>> jobs = store_->ListJobs(map.id);
    if (!jobs.ok()) continue;
    for (const storage::JobRecord& job : *jobs) {
      if (job.kind != "merge") continue;
      if ((queued && job.state == storage::JobState::kQueued) ||
          storage::IsAbandoned(job, stale_after_s_)) {
        Enqueue(job.id);
      }
    }
  }
}

void MergeWorker::Enqueue(int64_t job_id) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!pending_.insert(job_id).second) return;
    queue_.push_back(job_id);
  }
  wake_.notify_one();
}

void MergeWorker::Run() {
  for (;;) {
    int64_t job_id = 0;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      const bool woken = wake_.wait_for(lock, std::chrono::seconds(60),
                                        [this] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      if (!woken) {
        lock.unlock();
        QueueWaiting(/*queued=*/false);
        continue;
      }
      job_id = queue_.front();
      queue_.pop_front();
      pending_.erase(job_id);
    }
    StatusOr<std::shared_ptr<const pipeline::place::Vocabulary>> vocabulary = vocabulary_();
    if (!vocabulary.ok()) {
      (void)store_->UpdateJob(job_id, {.state = storage::JobState::kFailed,
                                       .progress = 0.0,
                                       .error = "vocabulary: " + vocabulary.status().message()});
      continue;
    }
    StatusOr<storage::JobRecord> job = RunMergeJob(store_, job_id, *vocabulary, {});
    if (!job.ok()) {
      std::fprintf(stderr, "merge job %lld: %s\n", static_cast<long long>(job_id),
                   job.status().message().c_str());
    }
  }
}

}  // namespace exo::server::internal
