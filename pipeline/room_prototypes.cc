#include "pipeline/room_prototypes.h"

#include <algorithm>
#include <map>
#include <string>

#include <opencv2/core.hpp>

namespace exo::pipeline {

Status RoomPrototypeOptions::Validate() const {
  if (per_type < 1) return InvalidArgumentError("prototypes per room type must be >= 1");
  EXO_RETURN_IF_ERROR(keyframes.Validate());
  return labeller.Validate();
}

StatusOr<RoomPrototypes> TrainRoomPrototypes(const Sequence& sequence,
                                             const std::vector<RoomLabelSample>& samples,
                                             const RoomPrototypeOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  const SensorStream* stream = options.rgbd_sensor.empty() ? sequence.FindFirst(SensorKind::kRgbd)
                                                           : sequence.Find(options.rgbd_sensor);
  if (stream == nullptr || stream->sensor.kind != SensorKind::kRgbd) {
    return FailedPreconditionError(sequence.root + ": no RGB-D stream for room prototypes");
  }
  if (sequence.groundtruth.empty()) {
    return FailedPreconditionError(sequence.root +
                                   ": room prototypes need the dataset's groundtruth.txt");
  }
  if (samples.empty()) return InvalidArgumentError("no room label samples");
  KeyframeSelectorOptions keyframes = options.keyframes;
  if (!keyframes.up_world) keyframes.up_world = sequence.groundtruth_up;
  KeyframeSelector selector(keyframes);
  // Labelled keyframes by room type, in route order.
  std::map<std::string, std::vector<size_t>> by_label;
  RoomPrototypes out;
  for (size_t i = 0; i < stream->frames.size(); ++i) {
    const double t = stream->frames[i].timestamp_s;
    StatusOr<core::SE3> T_world_body = core::InterpolatePose(sequence.groundtruth, t);
    if (!T_world_body.ok() || !selector.Consider(*T_world_body)) continue;
    const RoomLabelSample* label = NearestRoomLabel(samples, t);
    if (label->room < 0 || label->label.empty()) continue;
    by_label[label->label].push_back(i);
    ++out.keyframes;
  }
  if (by_label.empty()) {
    return FailedPreconditionError(sequence.root + ": no keyframe lies in a labelled room");
  }
  EXO_ASSIGN_OR_RETURN(out.labeller, rooms::PrototypeRoomLabeler::Create(options.labeller));
  for (const auto& [label, frames] : by_label) {
    const size_t n = std::min<size_t>(static_cast<size_t>(options.per_type), frames.size());
    for (size_t j = 0; j < n; ++j) {
      const size_t frame = frames[(frames.size() * (2 * j + 1)) / (2 * n)];  // Middle of part j.
      EXO_ASSIGN_OR_RETURN(core::RgbdFrame image, LoadRgbdFrame(*stream, frame));
      if (Status s = out.labeller->AddExample(image.color, label); !s.ok()) {
        return s.WithContext(stream->frames[frame].image_path);
      }
      out.frames.push_back(frame);
    }
  }
  return out;
}

}  // namespace exo::pipeline
