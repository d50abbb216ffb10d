// Room labels from a CLIP-style image encoder (paper III-C): an ONNX model run by OpenCV DNN maps
// the keyframe's colour image to an embedding, compared with the text embeddings of the room
// classes (room_classes.h) by cosine similarity and a softmax with the logit scale.
//
// The model: one input of shape 1 x 3 x H x W (float, normalised as the class file's "input"
// says), and an output with as many values as the text embeddings (e.g. a CLIP ViT-B/32 vision
// tower with its visual projection: 512). Exporting a real CLIP image encoder:
//   torch.onnx.export(model.visual, torch.zeros(1, 3, 224, 224), "clip-image.onnx",
//                     opset_version=12, input_names=["pixel_values"], output_names=["embeds"])
// and writing the text embeddings of prompts such as "a photo of a kitchen" into the class file.
#ifndef EXO_PIPELINE_ROOMS_ONNX_ROOM_LABELER_H_
#define EXO_PIPELINE_ROOMS_ONNX_ROOM_LABELER_H_

#include <memory>
#include <string>

#include "core/status.h"
#include "pipeline/rooms/room_classes.h"
#include "pipeline/rooms/room_labeler.h"

namespace exo::pipeline::rooms {

struct OnnxRoomLabelerOptions {
  std::string model_path;  // .onnx file. Required.
  // The output to read; default "" = the network's (first) unconnected output.
  std::string output_name;
  // Use the device's embedding (Label's device_embedding, of the classes' size) instead of
  // running the encoder: the device ran the same encoder. Default: true.
  bool prefer_device_embedding = true;
  Status Validate() const;
};

// Loads the model, and checks on a grey test image that it runs and that its output has the
// classes' embedding size. Errors name the model file (unreadable, not ONNX, unsupported layer,
// wrong output size). The labeller is thread-safe (inference is serialised).
StatusOr<std::unique_ptr<RoomLabeler>> CreateOnnxRoomLabeler(const OnnxRoomLabelerOptions& options,
                                                             RoomClasses classes);

// The encoder's input tensor (1 x 3 x height x width, CV_32F) for a BGR image, as `input` says:
// optional shorter-side resize + centre crop (bicubic), channel order, (v / 255 - mean) / std.
// Fails for an empty image or one that is not CV_8UC3. Exposed for tests and other encoders.
StatusOr<cv::Mat> EncoderBlob(const cv::Mat& color_bgr, const EncoderInput& input);

}  // namespace exo::pipeline::rooms

#endif  // EXO_PIPELINE_ROOMS_ONNX_ROOM_LABELER_H_
