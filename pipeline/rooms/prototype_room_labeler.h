// The built-in room labeller (issue 7 item 3c): no model, appearance prototypes learnt from a few
// keyframes labelled by hand (a clinician tags a handful of keyframes per room type once).
//
// A keyframe's appearance descriptor ("lab-words-v1") is two normalised histograms of pixel
// "words": colour words (CIE Lab: 8 lightness x 24 a* x 30 b* bins of 3 units, bilinear in
// a*b*; the walls and floors of rooms differ by small shifts of low-saturation colours, beige
// against cream, that hue/saturation bins lump together; 5785 values in all) and texture words (8
// gradient orientations x 3 magnitudes, plus "flat": tiles, planks, posters). Each prototype is one
// labelled descriptor.
//
// Labelling (Model::kClassHistogram, the default): each class's word distribution P_c(w) is the
// mean of its prototypes' histograms, smoothed towards uniform; p(c | w) follows with equal
// priors, and each word is weighted by how much it tells the classes apart (1 - its normalised
// entropy over p(. | w)), so the ceiling, alike in every room, has no vote however much of the
// view it fills. A class's logit is logit_scale times the weighted mean log p(c | w) over the
// keyframe's pixels (colour and texture blocks). Model::kNearestPrototype: the logit is logit_scale
// times the Bhattacharyya similarity of the nearest prototype of the class (measured worse,
// BENCHMARKS.md "Rooms (issue 7)"). Either way, when no prototype has a similarity of at least
// reject_similarity the result is `rejected` with a uniform distribution.
#ifndef EXO_PIPELINE_ROOMS_PROTOTYPE_ROOM_LABELER_H_
#define EXO_PIPELINE_ROOMS_PROTOTYPE_ROOM_LABELER_H_

#include <memory>
#include <string>
#include <vector>

#include "core/status.h"
#include "pipeline/rooms/room_labeler.h"

namespace exo::pipeline::rooms {

inline constexpr char kPrototypeDescriptor[] = "lab-words-v1";

struct PrototypeLabelerOptions {
  enum class Model { kClassHistogram, kNearestPrototype };
  Model model = Model::kClassHistogram;
  // Weight of the texture words against the colour words. Default: 0.5.
  float texture_weight = 0.5f;
  // Class histograms: weight of the uniform distribution mixed in, so that a word no prototype
  // showed is unlikely rather than impossible. Default: 0.02.
  float smoothing = 0.02f;
  // Softmax scale on the logits (mean log posterior per pixel, or similarity). Default: 20, so
  // that a class 0.1 nats per pixel better takes 7 times the probability.
  float logit_scale = 20.0f;
  // No prototype at least this similar (Bhattacharyya coefficient, weighted over colour and
  // texture): rejected, uniform labels. Default: 0.3 (no home-2floor keyframe was rejected in
  // BENCHMARKS.md's runs; a uniformly red image is); 0 = never.
  float reject_similarity = 0.3f;
  // Weights >= 0, smoothing in (0, 1], logit scale > 0, reject similarity in [0, 1).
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
  // Learns a stored descriptor (e.g. a keyframe's room_embedding from this labeller): two blocks of
  // non-negative values, each normalised to sum 1 here.
  Status AddDescriptor(std::vector<float> descriptor, const std::string& label);
  size_t prototypes() const { return prototypes_.size(); }

  // The appearance descriptor of an image (descriptor_size() values: colour words then texture
  // words, each block summing to 1). Fails for an empty or non-CV_8UC3 image.
  StatusOr<std::vector<float>> Describe(const cv::Mat& color_bgr) const;
  static size_t descriptor_size();

  // Ignores device_embedding. Fails with FailedPrecondition before any example was added.
  StatusOr<RoomLabelResult> Label(const cv::Mat& color_bgr,
                                  const std::vector<float>& device_embedding) const override;
  // Labels from a descriptor computed by Describe.
  StatusOr<RoomLabelResult> LabelDescriptor(const std::vector<float>& descriptor) const;
  const std::vector<std::string>& labels() const override { return labels_; }
  std::string name() const override { return "prototype"; }

  // Options and prototypes as JSON ({"format": "exosense-room-prototypes", "version": 1,
  // "descriptor": "lab-words-v1", "options": {...}, "prototypes": [{"label", "descriptor"}]}).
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
  // Recomputes the class model from the prototypes.
  void UpdateModel();
  std::vector<std::vector<float>> log_posterior_;  // [label][word]: log p(label | word).
  std::vector<float> word_weight_;                 // [word]: 1 - normalised entropy of p(. | w).
};

}  // namespace exo::pipeline::rooms

#endif  // EXO_PIPELINE_ROOMS_PROTOTYPE_ROOM_LABELER_H_
