#include "pipeline/rooms/room_classes.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

namespace exo::pipeline::rooms {
namespace {

using nlohmann::json;

Status CheckKeys(const json& object, const std::set<std::string>& allowed,
                 const std::string& where) {
  if (!object.is_object()) return InvalidArgumentError(where + ": expected an object");
  for (const auto& [key, value] : object.items()) {
    if (!allowed.count(key)) return InvalidArgumentError(where + ": unknown key '" + key + "'");
  }
  return Status::Ok();
}

StatusOr<double> Number(const json& value, const std::string& where) {
  if (!value.is_number()) return InvalidArgumentError(where + ": expected a number");
  const double v = value.get<double>();
  if (!std::isfinite(v)) return InvalidArgumentError(where + ": not finite");
  return v;
}

StatusOr<std::array<float, 3>> Triple(const json& value, const std::string& where) {
  if (!value.is_array() || value.size() != 3) {
    return InvalidArgumentError(where + ": expected 3 numbers (R, G, B)");
  }
  std::array<float, 3> out{};
  for (size_t i = 0; i < 3; ++i) {
    EXO_ASSIGN_OR_RETURN(double v, Number(value[i], where + "[" + std::to_string(i) + "]"));
    out[i] = static_cast<float>(v);
  }
  return out;
}

StatusOr<EncoderInput> ParseInput(const json& j, const std::string& where) {
  EXO_RETURN_IF_ERROR(CheckKeys(j, {"width", "height", "mean", "std", "rgb", "crop"}, where));
  EncoderInput input;
  for (const char* key : {"width", "height"}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_number_integer()) {
      return InvalidArgumentError(where + "." + key + ": expected an integer");
    }
    (std::string(key) == "width" ? input.width : input.height) = j[key].get<int>();
  }
  if (j.contains("mean")) {
    EXO_ASSIGN_OR_RETURN(input.mean, Triple(j["mean"], where + ".mean"));
  }
  if (j.contains("std")) {
    EXO_ASSIGN_OR_RETURN(input.std, Triple(j["std"], where + ".std"));
  }
  for (const char* key : {"rgb", "crop"}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_boolean()) return InvalidArgumentError(where + "." + key + ": expected a bool");
    (std::string(key) == "rgb" ? input.rgb : input.crop) = j[key].get<bool>();
  }
  EXO_RETURN_IF_ERROR(input.Validate().WithContext(where));
  return input;
}

}  // namespace

Status EncoderInput::Validate() const {
  if (width <= 0 || height <= 0 || width > 4096 || height > 4096) {
    return InvalidArgumentError("input size " + std::to_string(width) + "x" +
                                std::to_string(height) + " must be within 1..4096");
  }
  for (int c = 0; c < 3; ++c) {
    if (!std::isfinite(mean[c]) || !std::isfinite(std[c]) || !(std[c] > 0.0f)) {
      return InvalidArgumentError("input mean must be finite and std finite and > 0");
    }
  }
  return Status::Ok();
}

Status RoomClasses::Validate() const {
  if (labels.empty()) return InvalidArgumentError("no room classes");
  if (labels.size() != embeddings.size()) {
    return InvalidArgumentError("room classes: " + std::to_string(labels.size()) + " labels but " +
                                std::to_string(embeddings.size()) + " embeddings");
  }
  if (!std::isfinite(logit_scale) || !(logit_scale > 0.0f)) {
    return InvalidArgumentError("logit_scale must be finite and > 0");
  }
  std::set<std::string> seen;
  for (size_t c = 0; c < labels.size(); ++c) {
    const std::string where = "class '" + labels[c] + "'";
    if (labels[c].empty() || labels[c].size() > 64) {
      return InvalidArgumentError("class " + std::to_string(c) + ": label must be 1-64 chars");
    }
    if (!seen.insert(labels[c]).second) return InvalidArgumentError(where + ": duplicate label");
    if (embeddings[c].empty() || embeddings[c].size() != embeddings[0].size()) {
      return InvalidArgumentError(where + ": embedding has " +
                                  std::to_string(embeddings[c].size()) + " values, expected " +
                                  std::to_string(embeddings[0].size()) + " (> 0)");
    }
    double norm2 = 0.0;
    for (float v : embeddings[c]) {
      if (!std::isfinite(v)) return InvalidArgumentError(where + ": embedding not finite");
      norm2 += double(v) * v;
    }
    if (std::abs(norm2 - 1.0) > 1e-3) {
      return InvalidArgumentError(where + ": embedding is not of unit length");
    }
  }
  return input.Validate();
}

StatusOr<RoomClasses> ParseRoomClassesJson(const std::string& text, const std::string& source) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    return InvalidArgumentError(source + ": not JSON: " + e.what());
  }
  EXO_RETURN_IF_ERROR(
      CheckKeys(j, {"format", "version", "logit_scale", "classes", "input"}, source));
  if (j.contains("format") && j["format"] != "exosense-room-classes") {
    return InvalidArgumentError(source + ": format must be \"exosense-room-classes\"");
  }
  if (j.contains("version") && j["version"] != 1) {
    return InvalidArgumentError(source + ": version must be 1 (this build reads version 1)");
  }
  RoomClasses classes;
  if (j.contains("logit_scale")) {
    EXO_ASSIGN_OR_RETURN(double s, Number(j["logit_scale"], source + ": logit_scale"));
    classes.logit_scale = static_cast<float>(s);
  }
  if (!j.contains("classes") || !j["classes"].is_array() || j["classes"].empty()) {
    return InvalidArgumentError(source + ": 'classes' must be a non-empty array");
  }
  for (size_t c = 0; c < j["classes"].size(); ++c) {
    const json& entry = j["classes"][c];
    const std::string where = source + ": classes[" + std::to_string(c) + "]";
    EXO_RETURN_IF_ERROR(CheckKeys(entry, {"label", "embedding"}, where));
    if (!entry.contains("label") || !entry["label"].is_string()) {
      return InvalidArgumentError(where + ".label: expected a string");
    }
    if (!entry.contains("embedding") || !entry["embedding"].is_array()) {
      return InvalidArgumentError(where + ".embedding: expected an array of numbers");
    }
    std::vector<float> e;
    double norm2 = 0.0;
    for (size_t i = 0; i < entry["embedding"].size(); ++i) {
      EXO_ASSIGN_OR_RETURN(
          double v, Number(entry["embedding"][i], where + ".embedding[" + std::to_string(i) + "]"));
      e.push_back(static_cast<float>(v));
      norm2 += v * v;
    }
    if (!(norm2 > 0.0)) return InvalidArgumentError(where + ".embedding: empty or all zero");
    const float inv = static_cast<float>(1.0 / std::sqrt(norm2));
    for (float& v : e) v *= inv;
    classes.labels.push_back(entry["label"].get<std::string>());
    classes.embeddings.push_back(std::move(e));
  }
  if (j.contains("input")) {
    EXO_ASSIGN_OR_RETURN(classes.input, ParseInput(j["input"], source + ": input"));
  }
  EXO_RETURN_IF_ERROR(classes.Validate().WithContext(source));
  return classes;
}

StatusOr<RoomClasses> LoadRoomClasses(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError(path + ": cannot open room class file");
  std::ostringstream text;
  text << in.rdbuf();
  return ParseRoomClassesJson(text.str(), path);
}

std::string RoomClassesToJson(const RoomClasses& classes) {
  json out = {
      {"format", "exosense-room-classes"}, {"version", 1}, {"logit_scale", classes.logit_scale}};
  json list = json::array();
  for (size_t c = 0; c < classes.labels.size(); ++c) {
    list.push_back({{"label", classes.labels[c]}, {"embedding", classes.embeddings[c]}});
  }
  out["classes"] = std::move(list);
  const EncoderInput& in = classes.input;
  out["input"] = {{"width", in.width}, {"height", in.height}, {"mean", in.mean},
                  {"std", in.std},     {"rgb", in.rgb},       {"crop", in.crop}};
  return out.dump();
}

std::vector<core::LabelScore> SoftmaxScores(const std::vector<std::string>& labels,
                                            const std::vector<double>& logits) {
  std::vector<core::LabelScore> out;
  if (labels.empty() || labels.size() != logits.size()) return out;
  const double max_logit = *std::max_element(logits.begin(), logits.end());
  std::vector<double> p(logits.size());
  double sum = 0.0;
  for (size_t c = 0; c < logits.size(); ++c) sum += p[c] = std::exp(logits[c] - max_logit);
  for (size_t c = 0; c < logits.size(); ++c) {
    out.push_back({labels[c], static_cast<float>(p[c] / sum)});
  }
  std::sort(out.begin(), out.end(), [](const core::LabelScore& a, const core::LabelScore& b) {
    return a.score != b.score ? a.score > b.score : a.label < b.label;
  });
  return out;
}

StatusOr<std::vector<core::LabelScore>> ScoreEmbedding(const RoomClasses& classes,
                                                       const std::vector<float>& embedding) {
  if (embedding.empty()) return InvalidArgumentError("room embedding is empty");
  if (embedding.size() != classes.dimension()) {
    return InvalidArgumentError("room embedding has " + std::to_string(embedding.size()) +
                                " values but the room classes' text embeddings have " +
                                std::to_string(classes.dimension()));
  }
  double norm2 = 0.0;
  for (float v : embedding) {
    if (!std::isfinite(v)) return InvalidArgumentError("room embedding is not finite");
    norm2 += double(v) * v;
  }
  if (!(norm2 > 0.0)) return InvalidArgumentError("room embedding is all zero");
  const double inv_norm = 1.0 / std::sqrt(norm2);
  std::vector<double> logits(classes.labels.size());
  for (size_t c = 0; c < logits.size(); ++c) {
    double dot = 0.0;
    for (size_t i = 0; i < embedding.size(); ++i)
      dot += double(embedding[i]) * classes.embeddings[c][i];
    logits[c] = classes.logit_scale * dot * inv_norm;
  }
  return SoftmaxScores(classes.labels, logits);
}

}  // namespace exo::pipeline::rooms
