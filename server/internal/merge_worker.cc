#include "server/internal/merge_worker.h"

#include <cstdio>

namespace exo::server::internal {

MergeWorker::MergeWorker(storage::MapStore* store, VocabularySource vocabulary)
    : store_(store), vocabulary_(std::move(vocabulary)) {}

MergeWorker::~MergeWorker() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void MergeWorker::Start() {
  StatusOr<std::vector<storage::MapSummary>> maps = store_->ListMaps();
  if (maps.ok()) {
    for (const storage::MapSummary& map : *maps) {
      StatusOr<std::vector<storage::JobRecord>> jobs = store_->ListJobs(map.id);
      if (!jobs.ok()) continue;
      for (const storage::JobRecord& job : *jobs) {
        if (job.kind == "merge" && job.state == storage::JobState::kQueued) Enqueue(job.id);
      }
    }
  }
  thread_ = std::thread([this] { Run(); });
}

void MergeWorker::Enqueue(int64_t job_id) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(job_id);
  }
  wake_.notify_one();
}

void MergeWorker::Run() {
  for (;;) {
    int64_t job_id = 0;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      job_id = queue_.front();
      queue_.pop_front();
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
