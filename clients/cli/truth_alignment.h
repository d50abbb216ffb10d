// Where a stored map version's frame lies in a dataset's ground-truth frame, so that relocalize
// and localize can score fixes against the truth even when the map was built from odometry
// (whose world is its own, not the truth's). Every keyframe of the version whose session was
// recorded from a folder at hand with ground truth (SessionInfo::source, as `map` and `run`
// record it) is paired with that truth at its time; the pairs are aligned rigidly (Umeyama,
// SE3), as `exosense eval odometry` aligns a trajectory. This assumes those recordings and the
// queried one share a world frame: the simulator's sessions of one home, the sequences of one
// 7-Scenes scene, or a map made from the queried recording itself.
#ifndef EXO_CLIENTS_CLI_TRUTH_ALIGNMENT_H_
#define EXO_CLIENTS_CLI_TRUTH_ALIGNMENT_H_

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

#include "core/se3.h"
#include "core/status.h"
#include "pipeline/dataset/sequence.h"

namespace exo::storage {
class MapStore;
}

namespace exo::cli {

struct TruthAlignment {
  core::SE3 T_map_truth;
  // What was aligned: "keyframes" (the version's keyframes against their recordings' ground
  // truth) or "fixes" (the accepted fixes against the query's, when the map's keyframes are not
  // at hand, as over --server: self-consistency, blind to fixes that are wrong all alike).
  std::string basis;
  size_t pairs = 0;                  // Pairs aligned (those that agree, for fixes).
  double rms_m = 0.0;                // Their residual after the alignment.
  std::vector<std::string> sources;  // The recordings whose ground truth was used.

  // The summary's "truth_alignment" object.
  nlohmann::json ToJson() const;
};

// The rigid fit (Umeyama, SE3) of positions in the map frame to the same places in the truth's
// frame. InvalidArgument for fewer than 3 pairs.
StatusOr<TruthAlignment> FitMapToTruth(const std::vector<Eigen::Vector3d>& in_map,
                                       const std::vector<Eigen::Vector3d>& in_truth);

// The alignment from fixes (T_map_body) and the truth at their times (T_truth_body): each pair
// is itself an estimate of T_map_truth, orientation included (positions alone do not fix the
// rotation over a short walk); the estimate most others agree with (within 10 cm and 5 degrees)
// is averaged with those that agree. InvalidArgument for fewer than 3 pairs.
StatusOr<TruthAlignment> FitFixesToTruth(
    const std::vector<std::pair<core::SE3, core::SE3>>& fix_and_truth);

// NotFound saying why when no alignment applies: no session of the version was recorded from a
// folder at hand with ground truth, or fewer than 3 keyframes pair with it. `query` is the
// recording being relocalised (its ground truth is used for sessions recorded from it).
StatusOr<TruthAlignment> AlignMapToTruth(storage::MapStore* store, int64_t map_id,
                                         int64_t version_id, const pipeline::Sequence& query);

}  // namespace exo::cli

#endif  // EXO_CLIENTS_CLI_TRUTH_ALIGNMENT_H_
