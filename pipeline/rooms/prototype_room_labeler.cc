#include "pipeline/rooms/prototype_room_labeler.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace exo::pipeline::rooms {
namespace {

// Descriptor layout. Colour: 16 hue x 4 saturation bins for chromatic pixels, 8 value bins for
// achromatic ones (hue is noise below kMinSaturation). Gradient: 8 unsigned orientations weighted
// by magnitude plus one "flat" bin, so edge density counts as well as direction.
constexpr int kHueBins = 16, kSatBins = 4, kGreyBins = 8;
constexpr int kColourBins = kHueBins * kSatBins + kGreyBins;
constexpr int kOrientationBins = 8, kGradientBins = kOrientationBins + 1;
constexpr int kMinSaturation = 40;   // Of 255.
constexpr float kFlatWeight = 8.0f;  // Gradient magnitude per pixel counted as "flat".
constexpr int kWorkWidth = 160, kWorkHeight = 120;
// Block weights: the whole image's colours, the cells' colours, the cells' gradients.
constexpr float kGlobalWeight = 1.0f, kCellColourWeight = 1.0f, kGradientWeight = 0.7f;

// Square root then unit length (Hellinger kernel as a dot product), times `weight`.
void AppendBlock(const std::vector<float>& histogram, float weight, std::vector<float>* out) {
  double norm2 = 0.0;
  for (float v : histogram) norm2 += v;  // sum of (sqrt v)^2
  const float scale = norm2 > 0.0 ? weight / static_cast<float>(std::sqrt(norm2)) : 0.0f;
  for (float v : histogram) out->push_back(std::sqrt(v) * scale);
}

void Normalise(std::vector<float>* v) {
  double norm2 = 0.0;
  for (float x : *v) norm2 += double(x) * x;
  if (norm2 <= 0.0) return;
  const float inv = static_cast<float>(1.0 / std::sqrt(norm2));
  for (float& x : *v) x *= inv;
}

float Dot(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0.0;
  for (size_t i = 0; i < a.size(); ++i) s += double(a[i]) * b[i];
  return static_cast<float>(s);
}

}  // namespace

Status PrototypeLabelerOptions::Validate() const {
  if (grid_cols < 1 || grid_rows < 1 || grid_cols > 8 || grid_rows > 8) {
    return InvalidArgumentError("prototype labeller grid must be 1..8 x 1..8 cells");
  }
  if (k < 1) return InvalidArgumentError("prototype labeller k must be >= 1");
  if (!std::isfinite(logit_scale) || !(logit_scale > 0.0f)) {
    return InvalidArgumentError("prototype labeller logit_scale must be finite and > 0");
  }
  if (!(reject_similarity >= 0.0f && reject_similarity < 1.0f)) {
    return InvalidArgumentError("prototype labeller reject_similarity must be in [0, 1)");
  }
  return Status::Ok();
}

StatusOr<std::unique_ptr<PrototypeRoomLabeler>> PrototypeRoomLabeler::Create(
    const PrototypeLabelerOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  return std::unique_ptr<PrototypeRoomLabeler>(new PrototypeRoomLabeler(options));
}

size_t PrototypeRoomLabeler::descriptor_size() const {
  const size_t cells = static_cast<size_t>(options_.grid_cols * options_.grid_rows);
  return kColourBins + cells * (kColourBins + kGradientBins);
}

StatusOr<std::vector<float>> PrototypeRoomLabeler::Describe(const cv::Mat& color_bgr) const {
  if (color_bgr.empty()) return InvalidArgumentError("room labelling needs a colour image: empty");
  if (color_bgr.type() != CV_8UC3) {
    return InvalidArgumentError("room labelling needs an 8-bit BGR image (CV_8UC3), got type " +
                                std::to_string(color_bgr.type()));
  }
  cv::Mat small, hsv, grey, gx, gy;
  cv::resize(color_bgr, small, cv::Size(kWorkWidth, kWorkHeight), 0, 0, cv::INTER_AREA);
  cv::cvtColor(small, hsv, cv::COLOR_BGR2HSV);
  cv::cvtColor(small, grey, cv::COLOR_BGR2GRAY);
  cv::Sobel(grey, gx, CV_32F, 1, 0, 3);
  cv::Sobel(grey, gy, CV_32F, 0, 1, 3);

  const int cols = options_.grid_cols, rows = options_.grid_rows;
  const size_t cells = static_cast<size_t>(cols * rows);
  std::vector<std::vector<float>> colour(cells + 1, std::vector<float>(kColourBins, 0.0f));
  std::vector<std::vector<float>> gradient(cells, std::vector<float>(kGradientBins, 0.0f));
  for (int y = 0; y < kWorkHeight; ++y) {
    const cv::Vec3b* p = hsv.ptr<cv::Vec3b>(y);
    const float* dx = gx.ptr<float>(y);
    const float* dy = gy.ptr<float>(y);
    const int row = y * rows / kWorkHeight;
    for (int x = 0; x < kWorkWidth; ++x) {
      const size_t cell = static_cast<size_t>(row * cols + x * cols / kWorkWidth);
      const int h = p[x][0], s = p[x][1], v = p[x][2];
      const int bin = s < kMinSaturation
                          ? kHueBins * kSatBins + v * kGreyBins / 256
                          : std::min(h * kHueBins / 180, kHueBins - 1) * kSatBins +
                                (s - kMinSaturation) * kSatBins / (256 - kMinSaturation);
      colour[cells][static_cast<size_t>(bin)] += 1.0f;
      colour[cell][static_cast<size_t>(bin)] += 1.0f;
      const float magnitude = std::hypot(dx[x], dy[x]);
      float angle = std::atan2(dy[x], dx[x]);  // Unsigned orientation in [0, pi).
      if (angle < 0.0f) angle += static_cast<float>(M_PI);
      const int o =
          std::min(static_cast<int>(angle / M_PI * kOrientationBins), kOrientationBins - 1);
      gradient[cell][static_cast<size_t>(o)] += magnitude;
      gradient[cell][kOrientationBins] += kFlatWeight;
    }
  }
  std::vector<float> out;
  out.reserve(descriptor_size());
  AppendBlock(colour[cells], kGlobalWeight, &out);
  const float per_cell = 1.0f / std::sqrt(static_cast<float>(cells));
  for (size_t c = 0; c < cells; ++c) AppendBlock(colour[c], kCellColourWeight * per_cell, &out);
  for (size_t c = 0; c < cells; ++c) AppendBlock(gradient[c], kGradientWeight * per_cell, &out);
  Normalise(&out);
  return out;
}

Status PrototypeRoomLabeler::AddDescriptor(std::vector<float> descriptor,
                                           const std::string& label) {
  if (label.empty() || label.size() > 64) {
    return InvalidArgumentError("prototype label must be 1-64 characters");
  }
  if (descriptor.size() != descriptor_size()) {
    return InvalidArgumentError(
        "prototype descriptor has " + std::to_string(descriptor.size()) + " values, expected " +
        std::to_string(descriptor_size()) + " (" + kPrototypeDescriptor + " on a " +
        std::to_string(options_.grid_cols) + "x" + std::to_string(options_.grid_rows) + " grid)");
  }
  for (float v : descriptor) {
    if (!std::isfinite(v)) return InvalidArgumentError("prototype descriptor not finite");
  }
  Normalise(&descriptor);
  auto it = std::find(labels_.begin(), labels_.end(), label);
  const int index = static_cast<int>(it - labels_.begin());
  if (it == labels_.end()) labels_.push_back(label);
  prototypes_.push_back({index, std::move(descriptor)});
  return Status::Ok();
}

Status PrototypeRoomLabeler::AddExample(const cv::Mat& color_bgr, const std::string& label) {
  EXO_ASSIGN_OR_RETURN(std::vector<float> descriptor, Describe(color_bgr));
  return AddDescriptor(std::move(descriptor), label);
}

StatusOr<RoomLabelResult> PrototypeRoomLabeler::LabelDescriptor(
    const std::vector<float>& descriptor) const {
  if (prototypes_.empty()) {
    return FailedPreconditionError("the prototype room labeller has no labelled examples yet");
  }
  if (descriptor.size() != descriptor_size()) {
    return InvalidArgumentError("descriptor has " + std::to_string(descriptor.size()) +
                                " values, expected " + std::to_string(descriptor_size()));
  }
  std::vector<std::vector<float>> similarities(labels_.size());
  float best = -1.0f;
  for (const Prototype& p : prototypes_) {
    const float s = Dot(descriptor, p.descriptor);
    similarities[static_cast<size_t>(p.label)].push_back(s);
    best = std::max(best, s);
  }
  RoomLabelResult result;
  result.embedding = descriptor;
  std::vector<double> logits(labels_.size());
  for (size_t c = 0; c < labels_.size(); ++c) {
    std::vector<float>& s = similarities[c];
    const size_t k = std::min(s.size(), static_cast<size_t>(options_.k));
    std::partial_sort(s.begin(), s.begin() + static_cast<long>(k), s.end(), std::greater<>());
    double mean = 0.0;
    for (size_t i = 0; i < k; ++i) mean += s[i];
    logits[c] = options_.logit_scale * mean / static_cast<double>(k);
  }
  if (best < options_.reject_similarity) {
    result.rejected = true;
    std::fill(logits.begin(), logits.end(), 0.0);
  }
  result.labels = SoftmaxScores(labels_, logits);
  return result;
}

StatusOr<RoomLabelResult> PrototypeRoomLabeler::Label(
    const cv::Mat& color_bgr, const std::vector<float>& /*device_embedding*/) const {
  if (prototypes_.empty()) {
    return FailedPreconditionError("the prototype room labeller has no labelled examples yet");
  }
  EXO_ASSIGN_OR_RETURN(std::vector<float> descriptor, Describe(color_bgr));
  return LabelDescriptor(descriptor);
}

std::string PrototypeRoomLabeler::ToJson() const {
  nlohmann::json prototypes = nlohmann::json::array();
  for (const Prototype& p : prototypes_) {
    prototypes.push_back(
        {{"label", labels_[static_cast<size_t>(p.label)]}, {"descriptor", p.descriptor}});
  }
  return nlohmann::json{{"format", "exosense-room-prototypes"},
                        {"version", 1},
                        {"descriptor", kPrototypeDescriptor},
                        {"options",
                         {{"grid_cols", options_.grid_cols},
                          {"grid_rows", options_.grid_rows},
                          {"k", options_.k},
                          {"logit_scale", options_.logit_scale},
                          {"reject_similarity", options_.reject_similarity}}},
                        {"prototypes", std::move(prototypes)}}
      .dump();
}

StatusOr<std::unique_ptr<PrototypeRoomLabeler>> PrototypeRoomLabeler::FromJson(
    const std::string& text, const std::string& source) {
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    const std::set<std::string> top = {"format", "version", "descriptor", "options", "prototypes"};
    for (const auto& [key, value] : j.items()) {
      if (!top.count(key)) return InvalidArgumentError(source + ": unknown key '" + key + "'");
    }
    if (j.at("format") != "exosense-room-prototypes" || j.at("version") != 1) {
      return InvalidArgumentError(source + ": not an exosense-room-prototypes version 1 file");
    }
    if (j.at("descriptor") != kPrototypeDescriptor) {
      return InvalidArgumentError(source + ": descriptor " + j.at("descriptor").dump() +
                                  " is not " + kPrototypeDescriptor);
    }
    PrototypeLabelerOptions options;
    const std::set<std::string> keys = {"grid_cols", "grid_rows", "k", "logit_scale",
                                        "reject_similarity"};
    for (const auto& [key, value] : j.at("options").items()) {
      if (!keys.count(key)) {
        return InvalidArgumentError(source + ": options: unknown key '" + key + "'");
      }
    }
    const nlohmann::json& o = j.at("options");
    options.grid_cols = o.value("grid_cols", options.grid_cols);
    options.grid_rows = o.value("grid_rows", options.grid_rows);
    options.k = o.value("k", options.k);
    options.logit_scale = o.value("logit_scale", options.logit_scale);
    options.reject_similarity = o.value("reject_similarity", options.reject_similarity);
    StatusOr<std::unique_ptr<PrototypeRoomLabeler>> labeler = Create(options);
    if (!labeler.ok()) return labeler.status().WithContext(source);
    const nlohmann::json& list = j.at("prototypes");
    for (size_t i = 0; i < list.size(); ++i) {
      Status s = (*labeler)->AddDescriptor(list[i].at("descriptor").get<std::vector<float>>(),
                                           list[i].at("label").get<std::string>());
      if (!s.ok()) return s.WithContext(source + ": prototypes[" + std::to_string(i) + "]");
    }
    return labeler;
  } catch (const nlohmann::json::exception& e) {
    return InvalidArgumentError(source + ": malformed room prototypes: " + e.what());
  }
}

}  // namespace exo::pipeline::rooms
