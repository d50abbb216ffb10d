#include "pipeline/rooms/room_labeler.h"

#include <opencv2/core.hpp>

namespace exo::pipeline::rooms {
namespace {

class DeviceEmbeddingLabeler final : public RoomLabeler {
 public:
  explicit DeviceEmbeddingLabeler(RoomClasses classes) : classes_(std::move(classes)) {}

  StatusOr<RoomLabelResult> Label(const cv::Mat& /*color_bgr*/,
                                  const std::vector<float>& device_embedding) const override {
    if (device_embedding.empty()) {
      return FailedPreconditionError(
          "the device-embedding labeller needs the keyframe's room embedding, which is empty");
    }
    RoomLabelResult result;
    EXO_ASSIGN_OR_RETURN(result.labels, ScoreEmbedding(classes_, device_embedding));
    result.embedding = device_embedding;
    return result;
  }
  const std::vector<std::string>& labels() const override { return classes_.labels; }
  std::string name() const override { return "device-embedding"; }

 private:
  RoomClasses classes_;
};

}  // namespace

StatusOr<RoomLabelResult> RoomLabeler::LabelImage(const cv::Mat& color_bgr) const {
  return Label(color_bgr, {});
}

StatusOr<std::unique_ptr<RoomLabeler>> CreateDeviceEmbeddingLabeler(RoomClasses classes) {
  EXO_RETURN_IF_ERROR(classes.Validate());
  return std::unique_ptr<RoomLabeler>(new DeviceEmbeddingLabeler(std::move(classes)));
}

Status LabelKeyframe(const RoomLabeler& labeler, const cv::Mat& color_bgr,
                     core::KeyframeData* keyframe) {
  StatusOr<RoomLabelResult> result = labeler.Label(color_bgr, keyframe->room_embedding);
  if (!result.ok()) {
    return result.status().WithContext("room label of keyframe " + std::to_string(keyframe->seq));
  }
  keyframe->room_labels = std::move(result->labels);
  keyframe->room_embedding = std::move(result->embedding);
  return Status::Ok();
}

std::string TopLabel(const std::vector<core::LabelScore>& labels) {
  const core::LabelScore* best = nullptr;
  for (const core::LabelScore& s : labels) {
    if (best == nullptr || s.score > best->score) best = &s;
  }
  return best == nullptr ? std::string() : best->label;
}

}  // namespace exo::pipeline::rooms
