// Merge jobs (issue 9): a committed session (or another version) of a home folded into a base
// version by pipeline/merge/session_merge.h, written as one new version whose parents are both
// inputs, in one transaction. `exosense merge` and the server's /v1/maps/{id}/merges run this code.
//
// Inputs:
//  - session S: its keyframes, taken from the version S's commit wrote (its poses, edges, rooms);
//    base default: the map's latest version holding none of S's keyframes;
//  - version V: the keyframes of V that the base neither holds nor absorbed; base default: the
//    map's latest version.
// Rerunning a merge whose version exists (same parents, same inputs; e.g. after a crash between
// the version and the job's update) returns that version instead of writing another.
// A version's absorbed keyframes (kept in the sessions' raw data, left out of its graph) are
// recorded in its parameters ("absorbed"), so later merges re-fuse their submaps too.
#ifndef EXO_SERVER_MERGE_JOB_H_
#define EXO_SERVER_MERGE_JOB_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"
#include "core/trajectory.h"
#include "pipeline/merge/session_merge.h"
#include "pipeline/place/relocaliser.h"
#include "storage/map_store.h"

namespace exo::server {

struct MergeSpec {
  int64_t map_id = 0;
  std::optional<int64_t> session_id;  // Exactly one of session_id and version_id.
  std::optional<int64_t> version_id;
  std::optional<int64_t> base_version_id;  // nullopt: the default above.
};

// The job parameters as stored: {"session_id": S} or {"version_id": V}, plus "base_version_id".
std::string MergeSpecJson(const MergeSpec& spec);
// InvalidArgument naming the field for anything else.
StatusOr<MergeSpec> ParseMergeSpec(int64_t map_id, const std::string& json);
// NotFound unless the spec's session (or version) and base exist in its map: checked before a
// job is queued, so a wrong id is refused at once rather than by a failed job later.
Status CheckMergeSpec(storage::MapStore* store, const MergeSpec& spec);

struct MergeJobOptions {
  pipeline::merge::MergeOptions merge;
  pipeline::place::RelocaliserOptions relocaliser;
};

struct MergeOutcome {
  int64_t version_id = 0;
  std::vector<int64_t> parent_ids;  // Ascending.
  int64_t base_version_id = 0;
  int64_t other_version_id = 0;
  bool reused = false;      // An earlier run of the same merge wrote the version.
  std::string result_json;  // What the job records as its result.
};

// Runs the merge and writes its version. FailedPrecondition with the reason (alignment refused,
// nothing to merge) and nothing written; `failure_json` (when given) then holds the figures.
// `progress(stage, fraction)` may be empty.
StatusOr<MergeOutcome> RunMerge(storage::MapStore* store, const MergeSpec& spec,
                                std::shared_ptr<const pipeline::place::Vocabulary> vocabulary,
                                const MergeJobOptions& options,
                                const std::function<void(const std::string&, double)>& progress,
                                std::string* failure_json = nullptr);

// Runs job `job_id` (kind "merge", parameters from MergeSpecJson; queued, or a running one being
// resumed): marks it running, records its progress, then succeeded (result and version) or
// failed (the reason). Other jobs of the same map and parameters left running by a process that
// died (no progress for `stale_after_s`) are marked failed as interrupted first. Returns the job
// as it ended; an error only when the store fails.
StatusOr<storage::JobRecord> RunMergeJob(
    storage::MapStore* store, int64_t job_id,
    std::shared_ptr<const pipeline::place::Vocabulary> vocabulary, const MergeJobOptions& options,
    const std::function<void(const std::string&, double)>& progress = {},
    double stale_after_s = storage::kJobStaleAfterS);

// A session's keyframes in a version: kept ones at the version's poses, absorbed ones (left out of
// its graph by a merge) through their anchors. Ordered by seq.
struct SessionKeyframePose {
  core::KeyframeRef keyframe;
  double timestamp_s = 0.0;
  core::SE3 T_world_body;
  bool absorbed = false;
};
StatusOr<std::vector<SessionKeyframePose>> SessionPosesInVersion(storage::MapStore* store,
                                                                 int64_t map_id, int64_t version_id,
                                                                 int64_t session_id);

// Those keyframes' positions beside a reference trajectory's (e.g. the simulator's ground truth)
// at their timestamps, for accuracy figures; keyframes outside its span are left out.
struct SessionPositionPairs {
  std::vector<Eigen::Vector3d> estimated, reference;
  size_t kept = 0, absorbed = 0;
};
StatusOr<SessionPositionPairs> SessionPositionsAgainst(storage::MapStore* store, int64_t map_id,
                                                       int64_t version_id, int64_t session_id,
                                                       const core::Trajectory& reference);

}  // namespace exo::server

#endif  // EXO_SERVER_MERGE_JOB_H_
