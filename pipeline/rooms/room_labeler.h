// Room labelling of keyframes (paper III-C): a keyframe's colour image (or an embedding the device
// computed) -> a distribution over room classes. Implementations:
//  - CreateOnnxRoomLabeler (onnx_room_labeler.h): a CLIP-style image encoder in ONNX, run by
//    OpenCV DNN, compared with the text embeddings of a class file (room_classes.h);
//  - CreateDeviceEmbeddingLabeler (below): the embedding streamed with the keyframe by a device
//    that ran the encoder itself, against the same class file; no model on this side;
//  - PrototypeRoomLabeler (prototype_room_labeler.h): built in, no model; appearance prototypes
//    learnt from a few labelled keyframes;
//  - clinician overrides (clinician_labels.h), applied on top of any of them.
// Rooms are then made from the labelled keyframes by SegmentRooms (room_segmentation.h).
//
// Typical use in a mapper, per keyframe with its decoded colour image:
//   EXO_RETURN_IF_ERROR(LabelKeyframe(*labeler, color_bgr, &keyframe_data));
#ifndef EXO_PIPELINE_ROOMS_ROOM_LABELER_H_
#define EXO_PIPELINE_ROOMS_ROOM_LABELER_H_

#include <memory>
#include <string>
#include <vector>

#include "core/map_sink.h"
#include "core/status.h"
#include "pipeline/rooms/room_classes.h"

namespace cv {
class Mat;
}

namespace exo::pipeline::rooms {

struct RoomLabelResult {
  // Over the labeller's classes, sorted by decreasing score (ties by label), summing to 1.
  std::vector<core::LabelScore> labels;
  // The embedding the labels came from (the device's, the encoder's or the appearance
  // descriptor), to be stored as KeyframeData::room_embedding.
  std::vector<float> embedding;
  // True when the labeller had no confident answer (e.g. no prototype near enough); `labels` is
  // then uniform, which SegmentRooms treats as no evidence.
  bool rejected = false;
};

class RoomLabeler {
 public:
  virtual ~RoomLabeler() = default;

  // Labels one keyframe. `color_bgr`: 8-bit BGR (CV_8UC3) of any size; may be empty when the
  // labeller uses `device_embedding`. `device_embedding`: the embedding the device streamed with
  // the keyframe, empty when none; labellers in the device's embedding space use it instead of
  // their own encoder, the others ignore it. Errors (never a crash) for an empty or non-BGR image
  // the labeller needs, or an embedding of the wrong size. Thread-safe.
  virtual StatusOr<RoomLabelResult> Label(const cv::Mat& color_bgr,
                                          const std::vector<float>& device_embedding) const = 0;

  // The room classes it can answer, in a fixed order.
  virtual const std::vector<std::string>& labels() const = 0;
  // Short name for logs and version parameters: "onnx", "device-embedding", "prototype".
  virtual std::string name() const = 0;

  // Label(color_bgr, {}).
  StatusOr<RoomLabelResult> LabelImage(const cv::Mat& color_bgr) const;
};

// Labels from KeyframeData::room_embedding against `classes` (no image needed; a non-empty
// image is ignored). Fails per keyframe when the embedding is missing or of the wrong size.
StatusOr<std::unique_ptr<RoomLabeler>> CreateDeviceEmbeddingLabeler(RoomClasses classes);

// Labels `keyframe` with `labeler`: its room_embedding (used as the device embedding when set, and
// replaced by the one the labeller used) and room_labels. The error names the keyframe's seq.
Status LabelKeyframe(const RoomLabeler& labeler, const cv::Mat& color_bgr,
                     core::KeyframeData* keyframe);

// The label with the highest score, "" for an empty distribution.
std::string TopLabel(const std::vector<core::LabelScore>& labels);

}  // namespace exo::pipeline::rooms

#endif  // EXO_PIPELINE_ROOMS_ROOM_LABELER_H_
