// The project's own layout: a folder with manifest.json (documented in sequence.h, "Own layout").
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <initializer_list>
#include <set>
#include <unordered_set>

#include <nlohmann/json.hpp>

#include "pipeline/dataset/internal/text_index.h"
#include "pipeline/dataset/sequence.h"

namespace exo::pipeline {

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr int kManifestVersion = 1;

// Where in the manifest a value sits, for messages like
// "<dir>/manifest.json: sensors[1].camera: unknown key 'fxx'".
struct Where {
  const std::string* file;
  std::string path;  // Empty for the top-level object.

  Where Child(std::string_view key) const {
    return {file, path.empty() ? std::string(key) : path + "." + std::string(key)};
  }
  Where Item(size_t index) const { return {file, path + "[" + std::to_string(index) + "]"}; }
  Status Error(const std::string& message) const {
    return InvalidArgumentError(*file + ": " + (path.empty() ? "" : path + ": ") + message);
  }
};

Status ExpectObject(const json& value, const Where& where) {
  if (!value.is_object()) {
    return where.Error(std::string("expected an object, got ") + value.type_name());
  }
  return Status::Ok();
}

// Keys outside `allowed` are errors; keys in `other_kinds` are named as not allowed here.
Status CheckKeys(const json& object, const Where& where, std::initializer_list<const char*> allowed,
                 std::initializer_list<const char*> other_kinds = {}, const char* kind = "") {
  for (const auto& item : object.items()) {
    const std::string& key = item.key();
    auto is = [&](const char* k) { return key == k; };
    if (std::any_of(allowed.begin(), allowed.end(), is)) continue;
    if (std::any_of(other_kinds.begin(), other_kinds.end(), is)) {
      return where.Error("key '" + key + "' is not allowed for kind '" + kind + "'");
    }
    return where.Error("unknown key '" + key + "'");
  }
  return Status::Ok();
}

// The value at `key`, nullptr when absent and optional.
StatusOr<const json*> Field(const json& object, const Where& where, const char* key,
                            bool required) {
  const auto it = object.find(key);
  if (it == object.end()) {
    if (required) return where.Error(std::string("missing required key '") + key + "'");
    return static_cast<const json*>(nullptr);
  }
  return &*it;
}

StatusOr<double> Number(const json& object, const Where& where, const char* key,
                        std::optional<double> default_value = std::nullopt) {
  EXO_ASSIGN_OR_RETURN(const json* value, Field(object, where, key, !default_value));
  if (value == nullptr) return *default_value;
  if (!value->is_number()) {
    return where.Child(key).Error(std::string("expected a number, got ") + value->type_name());
  }
  const double number = value->get<double>();
  if (!std::isfinite(number)) return where.Child(key).Error("must be finite");
  return number;
}

StatusOr<int> Integer(const json& object, const Where& where, const char* key) {
  EXO_ASSIGN_OR_RETURN(const json* value, Field(object, where, key, true));
  if (!value->is_number_integer()) {
    return where.Child(key).Error(std::string("expected an integer, got ") + value->type_name());
  }
  const int64_t number = value->get<int64_t>();
  if (number < -(int64_t{1} << 30) || number > (int64_t{1} << 30)) {
    return where.Child(key).Error("integer out of range");
  }
  return static_cast<int>(number);
}

StatusOr<std::string> String(const json& object, const Where& where, const char* key) {
  EXO_ASSIGN_OR_RETURN(const json* value, Field(object, where, key, true));
  if (!value->is_string()) {
    return where.Child(key).Error(std::string("expected a string, got ") + value->type_name());
  }
  return value->get<std::string>();
}

// An array of numbers; `count` < 0 accepts any length. Absent and optional gives {}.
StatusOr<std::vector<double>> Numbers(const json& object, const Where& where, const char* key,
                                      int count, bool required = true) {
  EXO_ASSIGN_OR_RETURN(const json* value, Field(object, where, key, required));
  if (value == nullptr) return std::vector<double>{};
  const Where at = where.Child(key);
  if (!value->is_array())
    return at.Error(std::string("expected an array, got ") + value->type_name());
  std::vector<double> numbers;
  for (const json& item : *value) {
    if (!item.is_number()) return at.Error("expected an array of numbers");
    numbers.push_back(item.get<double>());
    if (!std::isfinite(numbers.back())) return at.Error("values must be finite");
  }
  if (count >= 0 && numbers.size() != static_cast<size_t>(count)) {
    return at.Error("expected " + std::to_string(count) + " numbers, got " +
                    std::to_string(numbers.size()));
  }
  return numbers;
}

StatusOr<core::CameraIntrinsics> ParseCamera(const json& camera, const Where& where) {
  EXO_RETURN_IF_ERROR(ExpectObject(camera, where));
  EXO_RETURN_IF_ERROR(
      CheckKeys(camera, where, {"model", "width", "height", "fx", "fy", "cx", "cy", "distortion"}));
  core::CameraIntrinsics intrinsics;
  EXO_ASSIGN_OR_RETURN(const std::string model, String(camera, where, "model"));
  auto type = core::ParseCameraModelType(model);
  if (!type.ok()) return where.Child("model").Error(type.status().message());
  intrinsics.model = *type;
  EXO_ASSIGN_OR_RETURN(intrinsics.width, Integer(camera, where, "width"));
  EXO_ASSIGN_OR_RETURN(intrinsics.height, Integer(camera, where, "height"));
  EXO_ASSIGN_OR_RETURN(intrinsics.fx, Number(camera, where, "fx"));
  EXO_ASSIGN_OR_RETURN(intrinsics.fy, Number(camera, where, "fy"));
  EXO_ASSIGN_OR_RETURN(intrinsics.cx, Number(camera, where, "cx"));
  EXO_ASSIGN_OR_RETURN(intrinsics.cy, Number(camera, where, "cy"));
  EXO_ASSIGN_OR_RETURN(intrinsics.distortion, Numbers(camera, where, "distortion", -1, false));
  const Status valid = intrinsics.Validate();
  if (!valid.ok()) return where.Error(valid.message());
  return intrinsics;
}

StatusOr<core::SE3> ParseTransform(const json& transform, const Where& where) {
  EXO_RETURN_IF_ERROR(ExpectObject(transform, where));
  EXO_RETURN_IF_ERROR(CheckKeys(transform, where, {"translation", "quaternion_xyzw"}));
  EXO_ASSIGN_OR_RETURN(const auto t, Numbers(transform, where, "translation", 3));
  EXO_ASSIGN_OR_RETURN(const auto q, Numbers(transform, where, "quaternion_xyzw", 4));
  const Eigen::Quaterniond rotation(q[3], q[0], q[1], q[2]);
  if (!(rotation.norm() > 1e-6)) {
    return where.Child("quaternion_xyzw").Error("not a rotation (norm is zero)");
  }
  return core::SE3(rotation.normalized(), Eigen::Vector3d(t[0], t[1], t[2]));
}

// Non-negative numbers of a small object whose keys are all required.
Status ParseNonNegative(const json& object, const Where& where,
                        std::initializer_list<std::pair<const char*, double*>> fields) {
  EXO_RETURN_IF_ERROR(ExpectObject(object, where));
  for (const auto& item : object.items()) {
    const bool known = std::any_of(fields.begin(), fields.end(),
                                   [&](const auto& field) { return item.key() == field.first; });
    if (!known) return where.Error("unknown key '" + item.key() + "'");
  }
  for (const auto& [key, out] : fields) {
    EXO_ASSIGN_OR_RETURN(*out, Number(object, where, key));
    if (*out < 0.0) return where.Child(key).Error("must be >= 0");
  }
  return Status::Ok();
}

// "t gx gy gz ax ay az" lines (blanks or commas), '#' comments.
StatusOr<std::vector<core::ImuSample>> ReadImuSamples(const std::string& source,
                                                      const SequenceOptions& options) {
  EXO_ASSIGN_OR_RETURN(const std::string text,
                       internal::ReadTextFile(source, options.max_index_file_bytes));
  std::vector<core::ImuSample> samples;
  double previous = -std::numeric_limits<double>::infinity();
  for (const internal::TextLine& line : internal::SplitLines(text)) {
    const auto fields = internal::SplitFields(line.text, " \t,");
    if (fields.size() != 7) {
      return internal::LineError(
          source, line.number,
          "expected 't gx gy gz ax ay az', got " + std::to_string(fields.size()) + " field(s)");
    }
    double v[7];
    for (size_t i = 0; i < 7; ++i) {
      if (!internal::ParseDouble(fields[i], &v[i])) {
        return internal::LineError(source, line.number,
                                   "'" + std::string(fields[i]) + "' is not a finite number");
      }
    }
    EXO_RETURN_IF_ERROR(internal::CheckIncreasing(source, line.number, previous, v[0]));
    previous = v[0];
    core::ImuSample sample;
    sample.timestamp_s = v[0];
    sample.gyro_rad_s = Eigen::Vector3d(v[1], v[2], v[3]);
    sample.accel_m_s2 = Eigen::Vector3d(v[4], v[5], v[6]);
    samples.push_back(sample);
  }
  return samples;
}

StatusOr<SensorStream> ParseSensor(const json& entry, const Where& where, const std::string& dir,
                                   const SequenceOptions& options,
                                   std::vector<std::string>* warnings) {
  EXO_RETURN_IF_ERROR(ExpectObject(entry, where));
  SensorStream stream;
  SensorInfo& info = stream.sensor;
  EXO_ASSIGN_OR_RETURN(info.name, String(entry, where, "name"));
  if (info.name.empty()) return where.Child("name").Error("must not be empty");
  EXO_ASSIGN_OR_RETURN(const std::string kind, String(entry, where, "kind"));
  if (kind == "rgbd") {
    info.kind = SensorKind::kRgbd;
    EXO_RETURN_IF_ERROR(CheckKeys(entry, where,
                                  {"name", "kind", "rate_hz", "T_body_sensor", "camera", "frames",
                                   "depth_factor", "depth_noise"},
                                  {"noise", "samples"}, "rgbd"));
  } else if (kind == "camera") {
    info.kind = SensorKind::kCamera;
    EXO_RETURN_IF_ERROR(CheckKeys(entry, where,
                                  {"name", "kind", "rate_hz", "T_body_sensor", "camera", "frames"},
                                  {"depth_factor", "depth_noise", "noise", "samples"}, "camera"));
  } else if (kind == "imu") {
    info.kind = SensorKind::kImu;
    EXO_RETURN_IF_ERROR(CheckKeys(entry, where,
                                  {"name", "kind", "rate_hz", "T_body_sensor", "noise", "samples"},
                                  {"camera", "frames", "depth_factor", "depth_noise"}, "imu"));
  } else {
    return where.Child("kind").Error("'" + kind + "' is not one of 'rgbd', 'camera', 'imu'");
  }
  EXO_ASSIGN_OR_RETURN(info.rate_hz, Number(entry, where, "rate_hz", 0.0));
  if (info.rate_hz < 0.0) return where.Child("rate_hz").Error("must be >= 0");
  EXO_ASSIGN_OR_RETURN(const json* transform, Field(entry, where, "T_body_sensor", false));
  if (transform != nullptr) {
    EXO_ASSIGN_OR_RETURN(info.T_body_sensor,
                         ParseTransform(*transform, where.Child("T_body_sensor")));
  }

  if (info.kind == SensorKind::kImu) {
    EXO_ASSIGN_OR_RETURN(const json* noise, Field(entry, where, "noise", false));
    if (noise != nullptr) {
      core::ImuNoise& n = info.imu_noise;
      EXO_RETURN_IF_ERROR(ParseNonNegative(*noise, where.Child("noise"),
                                           {{"gyro_noise_density", &n.gyro_noise_density},
                                            {"gyro_random_walk", &n.gyro_random_walk},
                                            {"accel_noise_density", &n.accel_noise_density},
                                            {"accel_random_walk", &n.accel_random_walk}}));
    }
    EXO_ASSIGN_OR_RETURN(const std::string samples, String(entry, where, "samples"));
    EXO_ASSIGN_OR_RETURN(stream.imu, ReadImuSamples(internal::ResolvePath(dir, samples), options));
    return stream;
  }

  EXO_ASSIGN_OR_RETURN(const json* camera, Field(entry, where, "camera", true));
  EXO_ASSIGN_OR_RETURN(info.intrinsics, ParseCamera(*camera, where.Child("camera")));
  if (info.kind == SensorKind::kRgbd) {
    EXO_ASSIGN_OR_RETURN(const double depth_factor, Number(entry, where, "depth_factor"));
    if (!(depth_factor > 0.0)) {
      return where.Child("depth_factor")
          .Error("must be > 0 (depth units per metre), got " + std::to_string(depth_factor));
    }
    info.depth_scale_m = 1.0 / depth_factor;
    EXO_ASSIGN_OR_RETURN(const json* noise, Field(entry, where, "depth_noise", false));
    if (noise != nullptr) {
      EXO_RETURN_IF_ERROR(ParseNonNegative(*noise, where.Child("depth_noise"),
                                           {{"sigma_a_m", &info.depth_noise.sigma_a_m},
                                            {"sigma_b_per_m", &info.depth_noise.sigma_b_per_m}}));
    }
  }
  EXO_ASSIGN_OR_RETURN(const std::string frames, String(entry, where, "frames"));
  EXO_ASSIGN_OR_RETURN(const auto listed,
                       internal::ReadFrameList(dir, internal::ResolvePath(dir, frames),
                                               info.kind == SensorKind::kRgbd, options, warnings));
  for (const internal::ListedFrame& frame : listed) stream.frames.push_back(frame.record);
  return stream;
}

// nlohmann::json keeps the last of duplicate keys silently; a manifest must not have any.
StatusOr<json> ParseStrictJson(const std::string& text, const std::string& file) {
  std::vector<std::set<std::string>> open_objects;
  std::string duplicate;
  const json::parser_callback_t check_duplicates = [&](int, json::parse_event_t event,
                                                       json& parsed) {
    if (event == json::parse_event_t::object_start) {
      open_objects.emplace_back();
    } else if (event == json::parse_event_t::object_end && !open_objects.empty()) {
      open_objects.pop_back();
    } else if (event == json::parse_event_t::key && !open_objects.empty()) {
      const std::string key = parsed.get<std::string>();
      if (!open_objects.back().insert(key).second && duplicate.empty()) duplicate = key;
    }
    return true;
  };
  try {
    json manifest = json::parse(text, check_duplicates);
    if (!duplicate.empty())
      return InvalidArgumentError(file + ": duplicate key '" + duplicate + "'");
    return manifest;
  } catch (const json::parse_error& e) {
    return InvalidArgumentError(file + ": invalid JSON at byte " + std::to_string(e.byte) + ": " +
                                e.what());
  } catch (const json::exception& e) {
    return InvalidArgumentError(file + ": invalid JSON: " + e.what());
  }
}

StatusOr<Sequence> ParseManifest(const json& manifest, const std::string& file,
                                 const std::string& dir, const SequenceOptions& options) {
  const Where top{&file, ""};
  EXO_RETURN_IF_ERROR(ExpectObject(manifest, top));
  EXO_RETURN_IF_ERROR(
      CheckKeys(manifest, top, {"format", "version", "sensors", "groundtruth", "groundtruth_up"}));
  EXO_ASSIGN_OR_RETURN(const std::string format, String(manifest, top, "format"));
  if (format != "exosense-sequence") {
    return top.Child("format").Error("expected 'exosense-sequence', got '" + format + "'");
  }
  EXO_ASSIGN_OR_RETURN(const int version, Integer(manifest, top, "version"));
  if (version != kManifestVersion) {
    return top.Child("version").Error("version " + std::to_string(version) +
                                      " is not supported (this build reads version " +
                                      std::to_string(kManifestVersion) + ")");
  }
  Sequence sequence;
  sequence.root = dir;
  sequence.format = "exosense";
  EXO_ASSIGN_OR_RETURN(const json* sensors, Field(manifest, top, "sensors", true));
  const Where at_sensors = top.Child("sensors");
  if (!sensors->is_array() || sensors->empty()) {
    return at_sensors.Error("expected a non-empty array of sensors");
  }
  std::unordered_set<std::string> names;
  for (size_t i = 0; i < sensors->size(); ++i) {
    const Where where = at_sensors.Item(i);
    EXO_ASSIGN_OR_RETURN(SensorStream stream,
                         ParseSensor((*sensors)[i], where, dir, options, &sequence.warnings));
    if (!names.insert(stream.sensor.name).second) {
      return where.Child("name").Error("duplicate sensor name '" + stream.sensor.name + "'");
    }
    sequence.streams.push_back(std::move(stream));
  }
  EXO_ASSIGN_OR_RETURN(const json* groundtruth, Field(manifest, top, "groundtruth", false));
  if (groundtruth != nullptr) {
    EXO_ASSIGN_OR_RETURN(const std::string path, String(manifest, top, "groundtruth"));
    EXO_ASSIGN_OR_RETURN(
        sequence.groundtruth,
        internal::ReadGroundtruth(internal::ResolvePath(dir, path), options.max_index_file_bytes,
                                  &sequence.warnings));
  }
  EXO_ASSIGN_OR_RETURN(const std::vector<double> up,
                       Numbers(manifest, top, "groundtruth_up", 3, false));
  if (!up.empty()) {
    const Eigen::Vector3d u(up[0], up[1], up[2]);
    if (!(u.norm() > 0.0)) return top.Child("groundtruth_up").Error("must not be zero");
    sequence.groundtruth_up = u.normalized();
  }
  return sequence;
}

}  // namespace

StatusOr<Sequence> OpenExosenseSequence(const std::string& dir, const SequenceOptions& options) {
  if (!internal::IsDirectory(dir)) return NotFoundError(dir + ": sequence folder not found");
  const std::string file = (fs::path(dir) / "manifest.json").string();
  EXO_ASSIGN_OR_RETURN(const std::string text,
                       internal::ReadTextFile(file, options.max_index_file_bytes));
  EXO_ASSIGN_OR_RETURN(const json manifest, ParseStrictJson(text, file));
  try {
    return ParseManifest(manifest, file, dir, options);
  } catch (const json::exception& e) {
    // The checks above make this unreachable; a parser exception must still not escape.
    return InvalidArgumentError(file + ": " + e.what());
  }
}

}  // namespace exo::pipeline
