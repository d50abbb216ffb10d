// The built-in room labeller (issue 7 item 3c): no model, appearance prototypes learnt from a few
// keyframes labelled by hand (a clinician tags a handful of keyframes per room type once).
//
// A keyframe's appearance descriptor ("hsv-grid-v1") is the concatenation of colour histograms:
// hue x saturation and value over the whole image, hue x saturation per cell of a coarse grid, and
// a gradient-orientation histogram per cell (wall and floor patterns); each block
// Hellinger-normalised (square root, unit length) and weighted, the whole of unit length. Labels
// come from the nearest prototypes by cosine similarity: a class's logit is logit_scale times the
// mean similarity of its `k` nearest prototypes, softmax over the classes. When no prototype is
// more similar than `reject_similarity`, the result is `rejected` with a uniform distribution.
#ifndef EXO_PIPELINE_ROOMS_PROTOTYPE_ROOM_LABELER_H_
#define EXO_PIPELINE_ROOMS_PROTOTYPE_ROOM_LABELER_H_

#include <memory>
#include <string>
#include <vector>

#include "core/status.h"
#include "pipeline/rooms/room_labeler.h"

namespace exo::pipeline::rooms {

inline constexpr char kPrototypeDescriptor[] = "hsv-grid-v1";

struct PrototypeLabelerOptions {
  int grid_cols = 3;  // Coarse spatial grid of the per-cell histograms. Default: 3 x 3.
  int grid_rows = 3;
  int k = 1;  // Nearest prototypes per class averaged into its score. Default: 1.
  // Softmax temperature on cosine similarity. Default: 50 (similarities of unlike rooms differ
  // by ~0.1-0.3, so the best class takes most of the mass without a one-hot distribution).
  float logit_scale = 50.0f;
  // No prototype at least this similar: rejected, uniform labels. Default: 0.5; 0 = never.
  float reject_similarity = 0.5f;
  // Sizes, k >= 1, logit scale > 0, reject similarity in [0, 1).
  Status Validate() const;
};

class PrototypeRoomLabeler final : public RoomLabeler {
 public:
  static StatusOr<std::unique_ptr<PrototypeRoomLabeler>> Create(
      const PrototypeLabelerOptions& options);
  // Reads prototypes saved by ToJson; errors name `source`.
  static StatusOr<std::unique_ptr<PrototypeRoomLabeler>> FromJson(const std::string& text,
                                                                  const std::string& source);

  // Learns one labelled keyframe (8-bit BGR image). Not thread-safe with Label.
  Status AddExample(const cv::Mat& color_bgr, const std::string& label);
  // Learns a stored descriptor (e.g. a keyframe's room_embedding from this labeller).
  Status AddDescriptor(std::vector<float> descriptor, const std::string& label);
  size_t prototypes() const { return prototypes_.size(); }

  // The appearance descriptor of an image (unit length, descriptor_size() values). Fails for an
  // empty or non-CV_8UC3 image.
  StatusOr<std::vector<float>> Describe(const cv::Mat& color_bgr) const;
  size_t descriptor_size() const;

  // Ignores device_embedding. Fails with FailedPrecondition before any example was added.
  StatusOr<RoomLabelResult> Label(const cv::Mat& color_bgr,
                                  const std::vector<float>& device_embedding) const override;
  // Labels from a descriptor computed by Describe.
  StatusOr<RoomLabelResult> LabelDescriptor(const std::vector<float>& descriptor) const;
  const std::vector<std::string>& labels() const override { return labels_; }
  std::string name() const override { return "prototype"; }

  // Options and prototypes as JSON ({"format": "exosense-room-prototypes", "version": 1,
  // "descriptor": "hsv-grid-v1", "options": {...}, "prototypes": [{"label", "descriptor"}]}).
  std::string ToJson() const;

 private:
  explicit PrototypeRoomLabeler(const PrototypeLabelerOptions& options) : options_(options) {}

  struct Prototype {
    int label = 0;  // Index into labels_.
    std::vector<float> descriptor;
  };
  PrototypeLabelerOptions options_;
  std::vector<std::string> labels_;  // In order of first example.
  std::vector<Prototype> prototypes_;
};

}  // namespace exo::pipeline::rooms

#endif  // EXO_PIPELINE_ROOMS_PROTOTYPE_ROOM_LABELER_H_
