#include "pipeline/rooms/onnx_room_labeler.h"

#include <cmath>
#include <exception>
#include <fstream>
#include <mutex>

#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

namespace exo::pipeline::rooms {
namespace {

class OnnxRoomLabeler final : public RoomLabeler {
 public:
  OnnxRoomLabeler(const OnnxRoomLabelerOptions& options, RoomClasses classes, cv::dnn::Net net)
      : options_(options), classes_(std::move(classes)), net_(std::move(net)) {}

  StatusOr<RoomLabelResult> Label(const cv::Mat& color_bgr,
                                  const std::vector<float>& device_embedding) const override {
    RoomLabelResult result;
    if (options_.prefer_device_embedding && !device_embedding.empty()) {
      EXO_ASSIGN_OR_RETURN(result.labels, ScoreEmbedding(classes_, device_embedding));
      result.embedding = device_embedding;
      return result;
    }
    EXO_ASSIGN_OR_RETURN(result.embedding, Embed(color_bgr));
    EXO_ASSIGN_OR_RETURN(result.labels, ScoreEmbedding(classes_, result.embedding));
    return result;
  }
  const std::vector<std::string>& labels() const override { return classes_.labels; }
  std::string name() const override { return "onnx"; }

  // The encoder's output for an image, flattened.
  StatusOr<std::vector<float>> Embed(const cv::Mat& color_bgr) const {
    EXO_ASSIGN_OR_RETURN(cv::Mat blob, EncoderBlob(color_bgr, classes_.input));
    cv::Mat out;
    try {
      std::lock_guard<std::mutex> lock(mutex_);
      net_.setInput(blob);
      out = options_.output_name.empty() ? net_.forward() : net_.forward(options_.output_name);
    } catch (const std::exception& e) {
      return InternalError(options_.model_path + ": inference failed: " + e.what());
    }
    if (out.depth() != CV_32F) {
      return InternalError(options_.model_path + ": output is not float32");
    }
    cv::Mat flat = out.isContinuous() ? out : out.clone();
    const float* data = flat.ptr<float>();
    std::vector<float> embedding(data, data + flat.total() * flat.channels());
    for (float v : embedding) {
      if (!std::isfinite(v)) return InternalError(options_.model_path + ": output not finite");
    }
    return embedding;
  }

 private:
  OnnxRoomLabelerOptions options_;
  RoomClasses classes_;
  mutable std::mutex mutex_;
  mutable cv::dnn::Net net_;  // forward() mutates the net: guarded by mutex_.
};

}  // namespace

Status OnnxRoomLabelerOptions::Validate() const {
  if (model_path.empty()) return InvalidArgumentError("the ONNX room labeller needs a model path");
  return Status::Ok();
}

StatusOr<cv::Mat> EncoderBlob(const cv::Mat& color_bgr, const EncoderInput& input) {
  if (color_bgr.empty()) return InvalidArgumentError("room labelling needs a colour image: empty");
  if (color_bgr.type() != CV_8UC3) {
    return InvalidArgumentError("room labelling needs an 8-bit BGR image (CV_8UC3), got type " +
                                std::to_string(color_bgr.type()) + " with " +
                                std::to_string(color_bgr.channels()) + " channels");
  }
  EXO_RETURN_IF_ERROR(input.Validate());
  cv::Mat sized;
  if (input.crop) {
    // CLIP: resize so the image covers the input, then take the centre.
    const double scale =
        std::max(double(input.width) / color_bgr.cols, double(input.height) / color_bgr.rows);
    const int w = std::max(input.width, int(std::lround(color_bgr.cols * scale)));
    const int h = std::max(input.height, int(std::lround(color_bgr.rows * scale)));
    cv::Mat resized;
    cv::resize(color_bgr, resized, cv::Size(w, h), 0, 0, cv::INTER_CUBIC);
    sized =
        resized(cv::Rect((w - input.width) / 2, (h - input.height) / 2, input.width, input.height));
  } else {
    cv::resize(color_bgr, sized, cv::Size(input.width, input.height), 0, 0, cv::INTER_CUBIC);
  }
  cv::Mat ordered;
  if (input.rgb) {
    cv::cvtColor(sized, ordered, cv::COLOR_BGR2RGB);
  } else {
    ordered = sized;
  }
  cv::Mat unit;
  ordered.convertTo(unit, CV_32FC3, 1.0 / 255.0);
  // mean/std are in RGB order; the tensor's channel c is R, G, B (rgb) or B, G, R.
  cv::Scalar mean, std;
  for (int c = 0; c < 3; ++c) {
    const int k = input.rgb ? c : 2 - c;
    mean[c] = input.mean[k];
    std[c] = input.std[k];
  }
  cv::subtract(unit, mean, unit);
  cv::divide(unit, std, unit);
  return cv::dnn::blobFromImage(unit, 1.0, cv::Size(), cv::Scalar(), false, false, CV_32F);
}

StatusOr<std::unique_ptr<RoomLabeler>> CreateOnnxRoomLabeler(const OnnxRoomLabelerOptions& options,
                                                             RoomClasses classes) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_RETURN_IF_ERROR(classes.Validate().WithContext("room classes"));
  if (!std::ifstream(options.model_path, std::ios::binary)) {
    return NotFoundError(options.model_path + ": cannot open ONNX model");
  }
  cv::dnn::Net net;
  try {
    net = cv::dnn::readNetFromONNX(options.model_path);
  } catch (const std::exception& e) {
    return InvalidArgumentError(options.model_path +
                                ": not a model OpenCV DNN can load: " + e.what());
  }
  if (net.empty()) return InvalidArgumentError(options.model_path + ": empty ONNX network");
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  auto labeler = std::make_unique<OnnxRoomLabeler>(options, classes, std::move(net));
  // One test inference, so that a model that cannot run or does not fit the classes fails here
  // rather than on every keyframe.
  const cv::Mat grey(classes.input.height, classes.input.width, CV_8UC3, cv::Scalar::all(128));
  StatusOr<std::vector<float>> probe = labeler->Embed(grey);
  if (!probe.ok()) return probe.status();
  if (probe->size() != classes.dimension()) {
    return InvalidArgumentError(options.model_path + ": the encoder outputs " +
                                std::to_string(probe->size()) +
                                " values but the room classes' text embeddings have " +
                                std::to_string(classes.dimension()));
  }
  return std::unique_ptr<RoomLabeler>(std::move(labeler));
}

}  // namespace exo::pipeline::rooms
