// The live loop's threads by urgency: the pose path runs at the process's priority, the stages
// behind it (terrain, keyframes, upload, localisation queries) and a replay's decoding a few nice
// steps lower, so that on a busy machine they wait for a core rather than the next pose. Lowering
// a thread's own priority needs no privilege (Linux: nice is per thread); elsewhere it is a no-op.
#ifndef EXO_PIPELINE_LIVE_INTERNAL_THREAD_PRIORITY_H_
#define EXO_PIPELINE_LIVE_INTERNAL_THREAD_PRIORITY_H_

#ifdef __linux__
#include <sys/resource.h>
#include <unistd.h>

#include <cerrno>
#endif

namespace exo::pipeline::live::internal {

// Raises the calling thread's nice value by `steps` (0: unchanged). Returns whether it did.
inline bool LowerThisThreadsPriority(int steps) {
  if (steps <= 0) return true;
#ifdef __linux__
  const id_t tid = static_cast<id_t>(::gettid());
  errno = 0;
  const int current = ::getpriority(PRIO_PROCESS, tid);
  if (current == -1 && errno != 0) return false;
  return ::setpriority(PRIO_PROCESS, tid, current + steps) == 0;
#else
  return false;
#endif
}

}  // namespace exo::pipeline::live::internal

#endif  // EXO_PIPELINE_LIVE_INTERNAL_THREAD_PRIORITY_H_
