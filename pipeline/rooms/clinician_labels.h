// Room labels set by a clinician (paper III-C's labels, corrected or given by hand): explicit
// per-keyframe overrides applied on top of any labeller's output, before SegmentRooms.
#ifndef EXO_PIPELINE_ROOMS_CLINICIAN_LABELS_H_
#define EXO_PIPELINE_ROOMS_CLINICIAN_LABELS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "core/map_sink.h"
#include "core/status.h"

namespace exo::pipeline::rooms {

struct LabelOverride {
  int32_t seq = 0;    // Keyframe seq within the session.
  std::string label;  // 1-64 printable characters, e.g. "kitchen"; need not be a known class.
};

// Sets keyframe `seq`'s distribution to {label: 1} for each override (the last one wins when a
// seq repeats). All or nothing: fails, changing nothing, when an override names no keyframe of
// `keyframes` or has an invalid label. Returns the number of keyframes changed.
StatusOr<size_t> ApplyLabelOverrides(const std::vector<LabelOverride>& overrides,
                                     std::vector<core::KeyframeData>* keyframes);

// The same on bare distributions indexed by position: overrides[i].seq indexes `labels`.
StatusOr<size_t> ApplyLabelOverrides(const std::vector<LabelOverride>& overrides,
                                     std::vector<std::vector<core::LabelScore>>* labels);

// Parses overrides from text, one "seq label" per line; '#' starts a comment line. Errors name
// `source` and the 1-based line.
StatusOr<std::vector<LabelOverride>> ParseLabelOverrides(const std::string& text,
                                                         const std::string& source);

}  // namespace exo::pipeline::rooms

#endif  // EXO_PIPELINE_ROOMS_CLINICIAN_LABELS_H_
