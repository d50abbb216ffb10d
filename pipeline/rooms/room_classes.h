// Room classes for CLIP-style labelling (paper III-C): a text embedding per room class, compared
// with an image embedding by cosine similarity and turned into a distribution by a softmax with
// CLIP's logit scale.
//
// Class file (JSON, strict: unknown keys are errors naming the key path):
//   {"format": "exosense-room-classes",          // optional; when present must be this
//    "version": 1,                                // optional; this build reads version 1
//    "logit_scale": 100,                          // optional, default 100 (CLIP's exp(t) = 100)
//    "classes": [                                 // required, >= 1, labels unique
//      {"label": "kitchen", "embedding": [0.01, -0.2, ...]},   // all of one size, finite, != 0
//      {"label": "living_room", "embedding": [...]}],
//    "input": {                                   // optional: how to feed an image encoder
//      "width": 224, "height": 224,               // network input size [px], default 224 x 224
//      "mean": [0.48145466, 0.4578275, 0.40821073],  // per channel, RGB order, on [0, 1] values
//      "std": [0.26862954, 0.26130258, 0.27577711],  //   defaults: CLIP's
//      "rgb": true,                               // channel order fed to the net, default RGB
//      "crop": true}}                             // resize the shorter side, centre crop (CLIP);
//                                                 //   false = stretch to width x height
// Embeddings are L2-normalised on load. A CLIP export's text embeddings for prompts like
// "a photo of a kitchen" (text_projection output) are what the file holds.
#ifndef EXO_PIPELINE_ROOMS_ROOM_CLASSES_H_
#define EXO_PIPELINE_ROOMS_ROOM_CLASSES_H_

#include <array>
#include <string>
#include <vector>

#include "core/map_sink.h"
#include "core/status.h"

namespace exo::pipeline::rooms {

// How an image is turned into the encoder's input tensor (1 x 3 x height x width, float).
struct EncoderInput {
  int width = 224;
  int height = 224;
  std::array<float, 3> mean = {0.48145466f, 0.4578275f, 0.40821073f};  // RGB, on [0, 1].
  std::array<float, 3> std = {0.26862954f, 0.26130258f, 0.27577711f};
  bool rgb = true;   // Channel order of the tensor; false = BGR.
  bool crop = true;  // Resize the shorter side to fit, centre crop; false = stretch.
  Status Validate() const;
};

struct RoomClasses {
  std::vector<std::string> labels;
  std::vector<std::vector<float>> embeddings;  // One per label, unit length, all of one size.
  float logit_scale = 100.0f;                  // Softmax temperature is 1 / logit_scale.
  EncoderInput input;

  size_t dimension() const { return embeddings.empty() ? 0 : embeddings.front().size(); }
  // At least one class, labels unique and non-empty, embeddings of one size, finite, unit length;
  // logit_scale finite and > 0.
  Status Validate() const;
};

// Parses a class file's text; `source` names it in errors.
StatusOr<RoomClasses> ParseRoomClassesJson(const std::string& text, const std::string& source);
StatusOr<RoomClasses> LoadRoomClasses(const std::string& path);
std::string RoomClassesToJson(const RoomClasses& classes);

// The distribution over `classes` for an image embedding: softmax(logit_scale * cos(e, t_c)),
// sorted by decreasing score (ties by label), summing to 1. Fails when the embedding is empty,
// has another size than the classes' embeddings, is not finite or is zero.
StatusOr<std::vector<core::LabelScore>> ScoreEmbedding(const RoomClasses& classes,
                                                       const std::vector<float>& embedding);

// Softmax of `logits` (one per label) with the sorting and normalisation of ScoreEmbedding.
std::vector<core::LabelScore> SoftmaxScores(const std::vector<std::string>& labels,
                                            const std::vector<double>& logits);

}  // namespace exo::pipeline::rooms

#endif  // EXO_PIPELINE_ROOMS_ROOM_CLASSES_H_
