#include "pipeline/rooms/prototype_room_labeler.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace exo::pipeline::rooms {
namespace {

// Colour words: 8-bit Lab (a*, b* offset by 128), 8 lightness x 24 a* x 30 b* bins of 3 units.
// Texture words: orientation x magnitude + flat. (Measured on home-2floor, BENCHMARKS.md: 4.5- and
// 9-unit bins, and separate words for the top/middle/bottom third of the image, were worse.)
constexpr int kLightBins = 8;
constexpr float kMin_a = -36.0f, kMin_b = -36.0f, kStep = 3.0f;
constexpr int kBins_a = 24, kBins_b = 30;
constexpr int kColourWords = kLightBins * kBins_a * kBins_b;
constexpr int kOrientations = 8, kMagnitudes = 3;
constexpr int kTextureWords = kOrientations * kMagnitudes + 1;
constexpr float kFlatMagnitude = 20.0f;  // Sobel magnitude below which a pixel is flat.
constexpr int kWorkWidth = 160, kWorkHeight = 120;

// Bilinear vote of value v into `bins` bins of width kStep from `min` (clamped at the ends).
void Vote(float v, float min, int bins, int* lo, float* w_hi) {
  const float x = std::clamp((v - min) / kStep - 0.5f, 0.0f, static_cast<float>(bins - 1));
  *lo = std::min(static_cast<int>(x), bins - 1);
  *w_hi = *lo + 1 < bins ? x - static_cast<float>(*lo) : 0.0f;
}

// Normalises [begin, end) of v to sum 1; false when it sums to zero.
bool NormaliseBlock(std::vector<float>* v, size_t begin, size_t end) {
  double sum = 0.0;
  for (size_t i = begin; i < end; ++i) sum += (*v)[i];
  if (!(sum > 0.0)) return false;
  for (size_t i = begin; i < end; ++i) (*v)[i] = static_cast<float>((*v)[i] / sum);
  return true;
}

double Bhattacharyya(const std::vector<float>& a, const std::vector<float>& b, size_t begin,
                     size_t end) {
  double s = 0.0;
  for (size_t i = begin; i < end; ++i) s += std::sqrt(double(a[i]) * b[i]);
  return s;
}

}  // namespace

Status PrototypeLabelerOptions::Validate() const {
  if (!std::isfinite(texture_weight) || texture_weight < 0.0f) {
    return InvalidArgumentError("prototype labeller texture_weight must be finite and >= 0");
  }
  if (!(smoothing > 0.0f && smoothing <= 1.0f)) {
    return InvalidArgumentError("prototype labeller smoothing must be in (0, 1]");
  }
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

size_t PrototypeRoomLabeler::descriptor_size() { return kColourWords + kTextureWords; }

StatusOr<std::vector<float>> PrototypeRoomLabeler::Describe(const cv::Mat& color_bgr) const {
  if (color_bgr.empty()) return InvalidArgumentError("room labelling needs a colour image: empty");
  if (color_bgr.type() != CV_8UC3) {
    return InvalidArgumentError("room labelling needs an 8-bit BGR image (CV_8UC3), got type " +
                                std::to_string(color_bgr.type()));
  }
  cv::Mat small, lab, grey, gx, gy;
  cv::resize(color_bgr, small, cv::Size(kWorkWidth, kWorkHeight), 0, 0, cv::INTER_AREA);
  cv::cvtColor(small, lab, cv::COLOR_BGR2Lab);
  cv::cvtColor(small, grey, cv::COLOR_BGR2GRAY);
  cv::Sobel(grey, gx, CV_32F, 1, 0, 3);
  cv::Sobel(grey, gy, CV_32F, 0, 1, 3);
  std::vector<float> out(descriptor_size(), 0.0f);
  float* colour = out.data();
  float* texture = out.data() + kColourWords;
  for (int y = 0; y < kWorkHeight; ++y) {
    const cv::Vec3b* p = lab.ptr<cv::Vec3b>(y);
    const float* dx = gx.ptr<float>(y);
    const float* dy = gy.ptr<float>(y);
    for (int x = 0; x < kWorkWidth; ++x) {
      const int l = p[x][0] * kLightBins / 256;
      int ia, ib;
      float wa, wb;
      Vote(static_cast<float>(p[x][1]) - 128.0f, kMin_a, kBins_a, &ia, &wa);
      Vote(static_cast<float>(p[x][2]) - 128.0f, kMin_b, kBins_b, &ib, &wb);
      float* plane = colour + l * kBins_a * kBins_b;
      plane[ia * kBins_b + ib] += (1 - wa) * (1 - wb);
      if (wa > 0) plane[(ia + 1) * kBins_b + ib] += wa * (1 - wb);
      if (wb > 0) plane[ia * kBins_b + ib + 1] += (1 - wa) * wb;
      if (wa > 0 && wb > 0) plane[(ia + 1) * kBins_b + ib + 1] += wa * wb;
      const float magnitude = std::hypot(dx[x], dy[x]);
      if (magnitude < kFlatMagnitude) {
        texture[kTextureWords - 1] += 1.0f;
        continue;
      }
      float angle = std::atan2(dy[x], dx[x]);  // Unsigned orientation in [0, pi).
      if (angle < 0.0f) angle += static_cast<float>(M_PI);
      const int o = std::min(static_cast<int>(angle / M_PI * kOrientations), kOrientations - 1);
      const int m = magnitude < 4 * kFlatMagnitude ? 0 : magnitude < 16 * kFlatMagnitude ? 1 : 2;
      texture[o * kMagnitudes + m] += 1.0f;
    }
  }
  NormaliseBlock(&out, 0, kColourWords);
  NormaliseBlock(&out, kColourWords, out.size());
  return out;
}

Status PrototypeRoomLabeler::AddDescriptor(std::vector<float> descriptor,
                                           const std::string& label) {
  if (label.empty() || label.size() > 64) {
    return InvalidArgumentError("prototype label must be 1-64 characters");
  }
  if (descriptor.size() != descriptor_size()) {
    return InvalidArgumentError("prototype descriptor has " + std::to_string(descriptor.size()) +
                                " values, expected " + std::to_string(descriptor_size()) + " (" +
                                kPrototypeDescriptor + ")");
  }
  for (float v : descriptor) {
    if (!std::isfinite(v) || v < 0.0f) {
      return InvalidArgumentError("prototype descriptor values must be finite and >= 0");
    }
  }
  if (!NormaliseBlock(&descriptor, 0, kColourWords) ||
      !NormaliseBlock(&descriptor, kColourWords, descriptor.size())) {
    return InvalidArgumentError("prototype descriptor has an all-zero block");
  }
  auto it = std::find(labels_.begin(), labels_.end(), label);
  const int index = static_cast<int>(it - labels_.begin());
  if (it == labels_.end()) labels_.push_back(label);
  prototypes_.push_back({index, std::move(descriptor)});
  UpdateModel();
  return Status::Ok();
}

void PrototypeRoomLabeler::UpdateModel() {
  // Each class's smoothed mean histogram P_c(w); the posterior p(c | w) with equal priors; a
  // word's weight 1 - H(p(. | w)) / log C, so that words every room shows alike (the ceiling)
  // carry no vote whatever share of the view they fill.
  const size_t n = descriptor_size(), classes = labels_.size();
  std::vector<std::vector<double>> model(classes, std::vector<double>(n, 0.0));
  std::vector<int> count(classes, 0);
  for (const Prototype& p : prototypes_) {
    const size_t c = static_cast<size_t>(p.label);
    ++count[c];
    for (size_t i = 0; i < n; ++i) model[c][i] += p.descriptor[i];
  }
  const double s = options_.smoothing;
  for (size_t c = 0; c < classes; ++c) {
    for (size_t i = 0; i < n; ++i) {
      const double uniform = 1.0 / (i < kColourWords ? kColourWords : kTextureWords);
      model[c][i] = (1.0 - s) * model[c][i] / count[c] + s * uniform;
    }
  }
  log_posterior_.assign(classes, std::vector<float>(n, 0.0f));
  word_weight_.assign(n, 1.0f);
  for (size_t i = 0; i < n; ++i) {
    double total = 0.0;
    for (size_t c = 0; c < classes; ++c) total += model[c][i];
    double entropy = 0.0;
    for (size_t c = 0; c < classes; ++c) {
      const double p = model[c][i] / total;
      log_posterior_[c][i] = static_cast<float>(std::log(p));
      entropy -= p * std::log(p);
    }
    if (classes > 1) {
      word_weight_[i] = static_cast<float>(1.0 - entropy / std::log(double(classes)));
    }
  }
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
  const double wt = options_.texture_weight;
  const size_t n = descriptor.size();
  std::vector<double> nearest(labels_.size(), 0.0);
  double best = 0.0;
  for (const Prototype& p : prototypes_) {
    const double s = (Bhattacharyya(descriptor, p.descriptor, 0, kColourWords) +
                      wt * Bhattacharyya(descriptor, p.descriptor, kColourWords, n)) /
                     (1.0 + wt);
    double& c = nearest[static_cast<size_t>(p.label)];
    c = std::max(c, s);
    best = std::max(best, s);
  }
  RoomLabelResult result;
  result.embedding = descriptor;
  std::vector<double> logits(labels_.size(), 0.0);
  for (size_t c = 0; c < labels_.size(); ++c) {
    if (options_.model == PrototypeLabelerOptions::Model::kNearestPrototype) {
      logits[c] = options_.logit_scale * nearest[c];
      continue;
    }
    // Weighted mean log posterior of the keyframe's words, colour and texture blocks.
    const std::vector<float>& log_p = log_posterior_[c];
    double colour = 0.0, colour_weight = 0.0, texture = 0.0, texture_weight = 0.0;
    for (size_t i = 0; i < kColourWords; ++i) {
      const double w = descriptor[i] * word_weight_[i];
      colour += w * log_p[i];
      colour_weight += w;
    }
    for (size_t i = kColourWords; i < n; ++i) {
      const double w = descriptor[i] * word_weight_[i];
      texture += w * log_p[i];
      texture_weight += w;
    }
    logits[c] =
        options_.logit_scale *
        (colour / std::max(colour_weight, 1e-12) + wt * texture / std::max(texture_weight, 1e-12)) /
        (1.0 + wt);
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
  return nlohmann::json{
      {"format", "exosense-room-prototypes"},
      {"version", 1},
      {"descriptor", kPrototypeDescriptor},
      {"options",
       {{"model", options_.model == PrototypeLabelerOptions::Model::kNearestPrototype
                      ? "nearest-prototype"
                      : "class-histogram"},
        {"texture_weight", options_.texture_weight},
        {"smoothing", options_.smoothing},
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
    const std::set<std::string> keys = {"model", "texture_weight", "smoothing", "logit_scale",
                                        "reject_similarity"};
    for (const auto& [key, value] : j.at("options").items()) {
      if (!keys.count(key)) {
        return InvalidArgumentError(source + ": options: unknown key '" + key + "'");
      }
    }
    const nlohmann::json& o = j.at("options");
    const std::string model = o.value("model", std::string("class-histogram"));
    if (model != "class-histogram" && model != "nearest-prototype") {
      return InvalidArgumentError(source +
                                  ": options.model must be \"class-histogram\" or "
                                  "\"nearest-prototype\"");
    }
    if (model == "nearest-prototype") {
      options.model = PrototypeLabelerOptions::Model::kNearestPrototype;
    }
    options.texture_weight = o.value("texture_weight", options.texture_weight);
    options.smoothing = o.value("smoothing", options.smoothing);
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
