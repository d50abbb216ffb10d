// EuRoC MAV layout (ASL format): mav0/{cam0,cam1,imu0}/{data.csv,sensor.yaml}. See sequence.h.
#include <cmath>
#include <filesystem>
#include <optional>
#include <unordered_set>

#include <opencv2/core.hpp>
#include <opencv2/core/persistence.hpp>

#include "pipeline/dataset/internal/text_index.h"
#include "pipeline/dataset/sequence.h"

namespace exo::pipeline {

namespace {

namespace fs = std::filesystem;
using internal::CappedWarnings;
using internal::LineError;
using internal::LineRef;

double NanosecondsToSeconds(int64_t ns) {
  // Split so that the fractional part keeps its nanosecond digits before the sum rounds.
  return static_cast<double>(ns / 1'000'000'000) + static_cast<double>(ns % 1'000'000'000) * 1e-9;
}

struct CsvImage {
  int64_t timestamp_ns = 0;
  std::string path;
  int line = 0;
};

// Splits a data.csv line on commas (blanks around fields allowed) and parses the nanosecond
// timestamp, checking it increases.
StatusOr<std::vector<std::string_view>> SplitCsvLine(const std::string& source,
                                                     const internal::TextLine& line,
                                                     size_t expected_fields, int64_t previous_ns,
                                                     int64_t* timestamp_ns) {
  std::vector<std::string_view> fields = internal::SplitFields(line.text, ",");
  for (std::string_view& field : fields) field = internal::Trim(field);
  if (fields.size() != expected_fields) {
    return LineError(source, line.number,
                     "expected " + std::to_string(expected_fields) +
                         " comma-separated fields, got " + std::to_string(fields.size()) + ": '" +
                         std::string(line.text) + "'");
  }
  if (!internal::ParseInt64(fields[0], timestamp_ns) || *timestamp_ns < 0) {
    return LineError(source, line.number,
                     "'" + std::string(fields[0]) + "' is not a timestamp in nanoseconds");
  }
  if (*timestamp_ns <= previous_ns) {
    return LineError(source, line.number,
                     "timestamp " + std::to_string(*timestamp_ns) +
                         " is not after the previous one (" + std::to_string(previous_ns) + ")");
  }
  return fields;
}

// camX/data.csv: "#timestamp [ns],filename"; images in camX/data/.
StatusOr<std::vector<CsvImage>> ReadCameraCsv(const fs::path& cam_dir,
                                              const SequenceOptions& options) {
  const std::string source = (cam_dir / "data.csv").string();
  EXO_ASSIGN_OR_RETURN(const std::string text,
                       internal::ReadTextFile(source, options.max_index_file_bytes));
  std::vector<CsvImage> images;
  int64_t previous_ns = -1;
  for (const internal::TextLine& line : internal::SplitLines(text)) {
    CsvImage image;
    EXO_ASSIGN_OR_RETURN(const auto fields,
                         SplitCsvLine(source, line, 2, previous_ns, &image.timestamp_ns));
    previous_ns = image.timestamp_ns;
    image.path = internal::ResolvePath((cam_dir / "data").string(), fields[1]);
    image.line = line.number;
    images.push_back(std::move(image));
  }
  return images;
}

// imu0/data.csv: "#timestamp [ns],w_x,w_y,w_z [rad s^-1],a_x,a_y,a_z [m s^-2]".
StatusOr<std::vector<core::ImuSample>> ReadImuCsv(const std::string& source,
                                                  const SequenceOptions& options) {
  EXO_ASSIGN_OR_RETURN(const std::string text,
                       internal::ReadTextFile(source, options.max_index_file_bytes));
  std::vector<core::ImuSample> samples;
  int64_t previous_ns = -1;
  for (const internal::TextLine& line : internal::SplitLines(text)) {
    int64_t timestamp_ns = 0;
    EXO_ASSIGN_OR_RETURN(const auto fields,
                         SplitCsvLine(source, line, 7, previous_ns, &timestamp_ns));
    previous_ns = timestamp_ns;
    double values[6];
    for (size_t i = 0; i < 6; ++i) {
      if (!internal::ParseDouble(fields[i + 1], &values[i])) {
        return LineError(source, line.number,
                         "field " + std::to_string(i + 2) + " '" + std::string(fields[i + 1]) +
                             "' is not a finite number");
      }
    }
    core::ImuSample sample;
    sample.timestamp_s = NanosecondsToSeconds(timestamp_ns);
    sample.gyro_rad_s = Eigen::Vector3d(values[0], values[1], values[2]);
    sample.accel_m_s2 = Eigen::Vector3d(values[3], values[4], values[5]);
    samples.push_back(sample);
  }
  return samples;
}

// sensor.yaml, read with cv::FileStorage (EuRoC files start with "%YAML:1.0").
class SensorYaml {
 public:
  static StatusOr<SensorYaml> Open(const std::string& path, const SequenceOptions& options) {
    EXO_RETURN_IF_ERROR(internal::CheckFileSize(path, options.max_index_file_bytes));
    SensorYaml yaml;
    yaml.path_ = path;
    try {
      if (!yaml.storage_.open(path, cv::FileStorage::READ)) {
        return InvalidArgumentError(path + ": cannot parse as YAML");
      }
    } catch (const cv::Exception& e) {
      return InvalidArgumentError(path + ": invalid YAML: " + e.what());
    }
    return yaml;
  }

  const std::string& path() const { return path_; }

  StatusOr<double> Number(const char* key) const {
    const cv::FileNode node = storage_[key];
    if (node.empty() || node.isNone()) return Missing(key);
    if (!node.isInt() && !node.isReal()) return Error(std::string(key) + ": expected a number");
    return node.real();
  }

  StatusOr<std::string> String(const char* key) const {
    const cv::FileNode node = storage_[key];
    if (node.empty() || node.isNone()) return Missing(key);
    if (!node.isString()) return Error(std::string(key) + ": expected a string");
    return node.string();
  }

  // A list of numbers; `count` < 0 accepts any length.
  StatusOr<std::vector<double>> Numbers(const cv::FileNode& node, const std::string& key,
                                        int count) const {
    if (node.empty() || node.isNone()) return Missing(key);
    if (!node.isSeq()) return Error(key + ": expected a list of numbers");
    std::vector<double> values;
    for (size_t i = 0; i < node.size(); ++i) {
      const cv::FileNode item = node[static_cast<int>(i)];
      if (!item.isInt() && !item.isReal()) return Error(key + ": expected a list of numbers");
      values.push_back(item.real());
      if (!std::isfinite(values.back())) return Error(key + ": values must be finite");
    }
    if (count >= 0 && values.size() != static_cast<size_t>(count)) {
      return Error(key + ": expected " + std::to_string(count) + " numbers, got " +
                   std::to_string(values.size()));
    }
    return values;
  }
  StatusOr<std::vector<double>> Numbers(const char* key, int count) const {
    return Numbers(storage_[key], key, count);
  }

  // T_BS: {rows: 4, cols: 4, data: [16 numbers, row-major]}.
  StatusOr<core::SE3> Transform(const char* key) const {
    const cv::FileNode node = storage_[key];
    if (node.empty() || node.isNone()) return Missing(key);
    if (!node.isMap()) return Error(std::string(key) + ": expected {rows, cols, data}");
    if (static_cast<int>(node["rows"]) != 4 || static_cast<int>(node["cols"]) != 4) {
      return Error(std::string(key) + ": expected rows: 4 and cols: 4");
    }
    EXO_ASSIGN_OR_RETURN(const auto data, Numbers(node["data"], std::string(key) + ".data", 16));
    Eigen::Matrix4d T;
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) T(r, c) = data[static_cast<size_t>(4 * r + c)];
    }
    const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
    if (!(R.transpose() * R).isApprox(Eigen::Matrix3d::Identity(), 1e-4) || R.determinant() < 0) {
      return Error(std::string(key) + ": the rotation block is not a rotation matrix");
    }
    return core::SE3(R, T.topRightCorner<3, 1>().eval());
  }

 private:
  Status Missing(const std::string& key) const { return Error("missing key '" + key + "'"); }
  Status Error(const std::string& message) const {
    return InvalidArgumentError(path_ + ": " + message);
  }

  std::string path_;
  cv::FileStorage storage_;
};

StatusOr<SensorInfo> ReadCameraInfo(const std::string& name, const fs::path& cam_dir,
                                    const SequenceOptions& options) {
  EXO_ASSIGN_OR_RETURN(const SensorYaml yaml,
                       SensorYaml::Open((cam_dir / "sensor.yaml").string(), options));
  SensorInfo info;
  info.name = name;
  info.kind = SensorKind::kCamera;
  EXO_ASSIGN_OR_RETURN(info.T_body_sensor, yaml.Transform("T_BS"));
  EXO_ASSIGN_OR_RETURN(info.rate_hz, yaml.Number("rate_hz"));
  EXO_ASSIGN_OR_RETURN(const std::string camera_model, yaml.String("camera_model"));
  if (camera_model != "pinhole") {
    return UnimplementedError(yaml.path() + ": camera_model '" + camera_model +
                              "' is not supported (expected 'pinhole')");
  }
  EXO_ASSIGN_OR_RETURN(const std::string distortion_model, yaml.String("distortion_model"));
  core::CameraIntrinsics& intrinsics = info.intrinsics;
  if (distortion_model == "radial-tangential" || distortion_model == "radtan") {
    intrinsics.model = core::CameraModelType::kPinholeRadTan;
  } else if (distortion_model == "equidistant") {
    intrinsics.model = core::CameraModelType::kEquidistant;
  } else {
    return UnimplementedError(yaml.path() + ": distortion_model '" + distortion_model +
                              "' is not supported (expected radial-tangential or equidistant)");
  }
  EXO_ASSIGN_OR_RETURN(const auto resolution, yaml.Numbers("resolution", 2));
  EXO_ASSIGN_OR_RETURN(const auto k, yaml.Numbers("intrinsics", 4));
  EXO_ASSIGN_OR_RETURN(intrinsics.distortion, yaml.Numbers("distortion_coefficients", -1));
  intrinsics.width = static_cast<int>(resolution[0]);
  intrinsics.height = static_cast<int>(resolution[1]);
  intrinsics.fx = k[0];
  intrinsics.fy = k[1];
  intrinsics.cx = k[2];
  intrinsics.cy = k[3];
  EXO_RETURN_IF_ERROR(intrinsics.Validate().WithContext(yaml.path()));
  return info;
}

StatusOr<SensorStream> ReadImuStream(const fs::path& imu_dir, const SequenceOptions& options) {
  EXO_ASSIGN_OR_RETURN(const SensorYaml yaml,
                       SensorYaml::Open((imu_dir / "sensor.yaml").string(), options));
  SensorStream stream;
  SensorInfo& info = stream.sensor;
  info.name = "imu0";
  info.kind = SensorKind::kImu;
  EXO_ASSIGN_OR_RETURN(info.T_body_sensor, yaml.Transform("T_BS"));
  EXO_ASSIGN_OR_RETURN(info.rate_hz, yaml.Number("rate_hz"));
  EXO_ASSIGN_OR_RETURN(info.imu_noise.gyro_noise_density, yaml.Number("gyroscope_noise_density"));
  EXO_ASSIGN_OR_RETURN(info.imu_noise.gyro_random_walk, yaml.Number("gyroscope_random_walk"));
  EXO_ASSIGN_OR_RETURN(info.imu_noise.accel_noise_density,
                       yaml.Number("accelerometer_noise_density"));
  EXO_ASSIGN_OR_RETURN(info.imu_noise.accel_random_walk, yaml.Number("accelerometer_random_walk"));
  EXO_ASSIGN_OR_RETURN(stream.imu, ReadImuCsv((imu_dir / "data.csv").string(), options));
  return stream;
}

FrameRecord ToFrame(const CsvImage& image) {
  return {NanosecondsToSeconds(image.timestamp_ns), image.path, ""};
}

}  // namespace

StatusOr<Sequence> OpenEurocSequence(const std::string& dir, const SequenceOptions& options) {
  const fs::path mav0 = fs::path(dir) / "mav0";
  if (!internal::IsDirectory(mav0.string())) {
    return NotFoundError(dir + ": not a EuRoC MAV sequence: looked for " + mav0.string() + "/");
  }
  for (const char* required : {"cam0", "imu0"}) {
    if (!internal::IsDirectory((mav0 / required).string())) {
      return NotFoundError((mav0 / required).string() + "/: folder not found");
    }
  }
  Sequence sequence;
  sequence.root = dir;
  sequence.format = "euroc";

  // cam0 indexes the stereo pairs: its images must exist.
  const std::string cam0_csv = (mav0 / "cam0" / "data.csv").string();
  SensorStream cam0;
  EXO_ASSIGN_OR_RETURN(cam0.sensor, ReadCameraInfo("cam0", mav0 / "cam0", options));
  EXO_ASSIGN_OR_RETURN(const auto cam0_images, ReadCameraCsv(mav0 / "cam0", options));
  std::unordered_set<int64_t> cam0_ns;
  {
    CappedWarnings missing(&sequence.warnings, cam0_csv + ": missing files");
    for (const CsvImage& image : cam0_images) {
      EXO_ASSIGN_OR_RETURN(const bool present,
                           internal::CheckListedFile(image.path, cam0_csv, image.line,
                                                     options.skip_missing_frames, &missing));
      if (!present) continue;
      cam0.frames.push_back(ToFrame(image));
      cam0_ns.insert(image.timestamp_ns);
    }
  }

  // cam1: the published V1_01 lists timestamps without an image; those, and entries without a
  // cam0 partner, are warnings, never errors.
  std::optional<SensorStream> cam1;
  if (internal::IsDirectory((mav0 / "cam1").string())) {
    const std::string cam1_csv = (mav0 / "cam1" / "data.csv").string();
    cam1.emplace();
    EXO_ASSIGN_OR_RETURN(cam1->sensor, ReadCameraInfo("cam1", mav0 / "cam1", options));
    EXO_ASSIGN_OR_RETURN(const auto cam1_images, ReadCameraCsv(mav0 / "cam1", options));
    CappedWarnings unpaired(&sequence.warnings, cam1_csv + ": unpaired entries");
    std::unordered_set<int64_t> cam1_ns;
    for (const CsvImage& image : cam1_images) {
      const bool has_file = internal::IsRegularFile(image.path);
      const bool has_partner = cam0_ns.count(image.timestamp_ns) > 0;
      if (has_file && has_partner) {
        cam1->frames.push_back(ToFrame(image));
        cam1_ns.insert(image.timestamp_ns);
        continue;
      }
      std::string why = !has_file && !has_partner ? "image not found and no cam0 image"
                        : !has_file               ? "image not found"
                                                  : "no cam0 image at this timestamp";
      unpaired.Add(LineRef(cam1_csv, image.line) + ": " + why + " (" + image.path +
                   "); entry skipped");
    }
    unpaired.Flush();
    CappedWarnings mono(&sequence.warnings, cam0_csv + ": cam0 frames without cam1");
    for (const CsvImage& image : cam0_images) {
      if (cam0_ns.count(image.timestamp_ns) > 0 && cam1_ns.count(image.timestamp_ns) == 0) {
        mono.Add(LineRef(cam0_csv, image.line) + ": no cam1 image at this timestamp");
      }
    }
  }
  if (cam0.frames.empty()) return InvalidArgumentError(cam0_csv + ": no images");
  sequence.streams.push_back(std::move(cam0));
  if (cam1) sequence.streams.push_back(std::move(*cam1));

  EXO_ASSIGN_OR_RETURN(SensorStream imu0, ReadImuStream(mav0 / "imu0", options));
  sequence.streams.push_back(std::move(imu0));

  const std::string groundtruth_txt = (fs::path(dir) / "groundtruth.txt").string();
  if (internal::IsRegularFile(groundtruth_txt)) {
    EXO_ASSIGN_OR_RETURN(sequence.groundtruth,
                         internal::ReadGroundtruth(groundtruth_txt, options.max_index_file_bytes,
                                                   &sequence.warnings));
    sequence.groundtruth_up = Eigen::Vector3d::UnitZ();  // EuRoC's world frame is gravity-aligned.
  }
  return sequence;
}

}  // namespace exo::pipeline
