// Loads a stored map version into a ready relocaliser: each keyframe's stored features ("orb-v1")
// and words ("bow-v1") at the version's optimised pose, labelled with its room. Nothing is
// re-extracted; words are re-quantised only when they were made with another vocabulary.
// Used by `exosense relocalize` and by the server's relocalisation endpoint.
#ifndef EXO_SERVER_RELOCALISATION_INDEX_H_
#define EXO_SERVER_RELOCALISATION_INDEX_H_

#include <cstdint>
#include <map>
#include <memory>
#include <optional>

#include "core/status.h"
#include "pipeline/place/relocaliser.h"
#include "storage/map_store.h"

namespace exo::server {

struct RelocalisationIndexStats {
  int64_t version_id = 0;
  size_t keyframes = 0;    // Of the version.
  size_t indexed = 0;      // With features, in the relocaliser.
  size_t requantised = 0;  // Whose words came from another vocabulary.
  double load_ms = 0.0;
  std::map<core::KeyframeRef, int64_t> keyframe_ids;  // Store ids of the indexed keyframes.
};

StatusOr<std::unique_ptr<pipeline::place::Relocaliser>> LoadRelocaliser(
    storage::MapStore* store, int64_t map_id, std::optional<int64_t> version_id,
    std::shared_ptr<const pipeline::place::Vocabulary> vocabulary,
    const pipeline::place::RelocaliserOptions& options, RelocalisationIndexStats* stats = nullptr);

}  // namespace exo::server

#endif  // EXO_SERVER_RELOCALISATION_INDEX_H_
