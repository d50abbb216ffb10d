#include "pipeline/dataset/sequence.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <string_view>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/dataset/internal/text_index.h"

namespace exo::pipeline {

namespace {

// Images larger than this are refused before decoding (a 4K 16-bit PNG is ~50 MB).
constexpr size_t kMaxImageFileBytes = 256u << 20;

// "8-bit 3-channel", "16-bit 1-channel", "32-bit float 1-channel".
std::string DescribeType(int type) {
  std::string depth;
  switch (CV_MAT_DEPTH(type)) {
    case CV_8U:
      depth = "8-bit";
      break;
    case CV_8S:
      depth = "8-bit signed";
      break;
    case CV_16U:
      depth = "16-bit";
      break;
    case CV_16S:
      depth = "16-bit signed";
      break;
    case CV_32S:
      depth = "32-bit signed";
      break;
    case CV_32F:
      depth = "32-bit float";
      break;
    case CV_64F:
      depth = "64-bit float";
      break;
    default:
      depth = "unknown-depth";
      break;
  }
  const int channels = CV_MAT_CN(type);
  return depth + " " + (channels == 1 ? std::string("single") : std::to_string(channels)) +
         "-channel";
}

bool HasJpegExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext == ".jpg" || ext == ".jpeg";
}

// libjpeg decodes a truncated file into a partly grey image with only a warning on stderr, so a
// JPEG must end with its EOI marker (FF D9), possibly followed by a little padding.
bool JpegLooksComplete(const std::string& bytes) {
  if (bytes.size() < 4 || static_cast<unsigned char>(bytes[0]) != 0xFF ||
      static_cast<unsigned char>(bytes[1]) != 0xD8) {
    return false;
  }
  const size_t eoi = bytes.rfind("\xFF\xD9");
  return eoi != std::string::npos && eoi >= 2 && bytes.size() - (eoi + 2) <= 1024;
}

// Reads and decodes an image file as stored (cv::IMREAD_UNCHANGED). Decoding from a buffer rather
// than cv::imread lets a missing file, an unreadable file and an undecodable one be told apart.
StatusOr<cv::Mat> DecodeImage(const std::string& path) {
  if (!internal::IsRegularFile(path)) return NotFoundError(path + ": image file not found");
  auto bytes = internal::ReadTextFile(path, kMaxImageFileBytes, "image file size limit");
  if (!bytes.ok()) return bytes.status();
  if (bytes->empty()) return DataLossError(path + ": image file is empty");
  if (HasJpegExtension(path) && !JpegLooksComplete(*bytes)) {
    return DataLossError(path + ": JPEG is truncated or corrupt (no start/end marker)");
  }
  cv::Mat image;
  try {
    const cv::Mat buffer(1, static_cast<int>(bytes->size()), CV_8UC1, bytes->data());
    image = cv::imdecode(buffer, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return DataLossError(path + ": cannot decode image: " + e.what());
  }
  if (image.empty()) return DataLossError(path + ": cannot decode image (corrupt or not an image)");
  return image;
}

Status CheckFrameIndex(const SensorStream& stream, size_t index) {
  if (index >= stream.frames.size()) {
    return OutOfRangeError("stream '" + stream.sensor.name + "': frame " + std::to_string(index) +
                           " out of range (" + std::to_string(stream.frames.size()) + " frames)");
  }
  return Status::Ok();
}

Status CheckSizeMatchesIntrinsics(const cv::Mat& image, const std::string& path,
                                  const core::CameraIntrinsics& intrinsics) {
  if (intrinsics.width <= 0 || intrinsics.height <= 0) return Status::Ok();
  if (image.cols != intrinsics.width || image.rows != intrinsics.height) {
    return InvalidArgumentError(path + ": image is " + std::to_string(image.cols) + "x" +
                                std::to_string(image.rows) + " but the intrinsics are for " +
                                std::to_string(intrinsics.width) + "x" +
                                std::to_string(intrinsics.height));
  }
  return Status::Ok();
}

}  // namespace

const char* SensorKindName(SensorKind kind) {
  switch (kind) {
    case SensorKind::kCamera:
      return "camera";
    case SensorKind::kRgbd:
      return "rgbd";
    case SensorKind::kImu:
      return "imu";
  }
  return "unknown";
}

const SensorStream* Sequence::FindFirst(SensorKind kind) const {
  for (const SensorStream& stream : streams) {
    if (stream.sensor.kind == kind) return &stream;
  }
  return nullptr;
}

const SensorStream* Sequence::Find(const std::string& sensor_name) const {
  for (const SensorStream& stream : streams) {
    if (stream.sensor.name == sensor_name) return &stream;
  }
  return nullptr;
}

StatusOr<Sequence> OpenSequence(const std::string& dir, const SequenceOptions& options) {
  namespace fs = std::filesystem;
  if (!internal::IsDirectory(dir)) return NotFoundError(dir + ": sequence folder not found");
  const fs::path root(dir);
  if (internal::IsRegularFile((root / "manifest.json").string())) {
    return OpenExosenseSequence(dir, options);
  }
  if (internal::IsDirectory((root / "mav0").string())) return OpenEurocSequence(dir, options);
  if (internal::IsRegularFile((root / "associations.txt").string()) ||
      internal::IsRegularFile((root / "rgb.txt").string())) {
    return OpenTumSequence(dir, options);
  }
  return NotFoundError(dir +
                       ": no sequence found: looked for manifest.json (own layout), mav0/ "
                       "(EuRoC MAV), associations.txt or rgb.txt (TUM RGB-D)");
}

StatusOr<core::RgbdFrame> LoadRgbdFrame(const SensorStream& stream, size_t index) {
  if (stream.sensor.kind != SensorKind::kRgbd) {
    return InvalidArgumentError("stream '" + stream.sensor.name + "' is a " +
                                SensorKindName(stream.sensor.kind) + " stream, not RGB-D");
  }
  EXO_RETURN_IF_ERROR(CheckFrameIndex(stream, index));
  const FrameRecord& record = stream.frames[index];

  EXO_ASSIGN_OR_RETURN(cv::Mat color, DecodeImage(record.image_path));
  EXO_ASSIGN_OR_RETURN(cv::Mat depth, DecodeImage(record.depth_path));
  try {
    if (color.depth() != CV_8U) {
      return InvalidArgumentError(record.image_path + ": colour image must be 8-bit, got " +
                                  DescribeType(color.type()));
    }
    if (color.channels() == 1) {
      cv::cvtColor(color, color, cv::COLOR_GRAY2BGR);
    } else if (color.channels() == 4) {
      cv::cvtColor(color, color, cv::COLOR_BGRA2BGR);
    } else if (color.channels() != 3) {
      return InvalidArgumentError(record.image_path +
                                  ": colour image must have 1, 3 or 4 "
                                  "channels, got " +
                                  DescribeType(color.type()));
    }
  } catch (const cv::Exception& e) {
    return InternalError(record.image_path + ": colour conversion failed: " + e.what());
  }
  if (depth.type() != CV_16UC1) {
    return InvalidArgumentError(record.depth_path +
                                ": depth image must be 16-bit single-channel PNG, got " +
                                DescribeType(depth.type()));
  }
  if (color.size() != depth.size()) {
    return InvalidArgumentError(record.depth_path + ": depth image is " +
                                std::to_string(depth.cols) + "x" + std::to_string(depth.rows) +
                                " but the colour image " + record.image_path + " is " +
                                std::to_string(color.cols) + "x" + std::to_string(color.rows));
  }
  EXO_RETURN_IF_ERROR(
      CheckSizeMatchesIntrinsics(color, record.image_path, stream.sensor.intrinsics));

  core::RgbdFrame frame;
  frame.timestamp_s = record.timestamp_s;
  frame.color = std::move(color);
  frame.depth = std::move(depth);
  frame.depth_scale_m = stream.sensor.depth_scale_m;
  frame.intrinsics = stream.sensor.intrinsics;
  return frame;
}

StatusOr<cv::Mat> LoadDepthImage(const SensorStream& stream, size_t index) {
  if (stream.sensor.kind != SensorKind::kRgbd) {
    return InvalidArgumentError("stream '" + stream.sensor.name + "' is a " +
                                SensorKindName(stream.sensor.kind) + " stream, not RGB-D");
  }
  EXO_RETURN_IF_ERROR(CheckFrameIndex(stream, index));
  const FrameRecord& record = stream.frames[index];
  EXO_ASSIGN_OR_RETURN(cv::Mat depth, DecodeImage(record.depth_path));
  if (depth.type() != CV_16UC1) {
    return InvalidArgumentError(record.depth_path +
                                ": depth image must be 16-bit single-channel PNG, got " +
                                DescribeType(depth.type()));
  }
  EXO_RETURN_IF_ERROR(
      CheckSizeMatchesIntrinsics(depth, record.depth_path, stream.sensor.intrinsics));
  return depth;
}

StatusOr<cv::Mat> LoadGreyImage(const SensorStream& stream, size_t index) {
  if (stream.sensor.kind == SensorKind::kImu) {
    return InvalidArgumentError("stream '" + stream.sensor.name + "' is an IMU stream");
  }
  EXO_RETURN_IF_ERROR(CheckFrameIndex(stream, index));
  const FrameRecord& record = stream.frames[index];
  EXO_ASSIGN_OR_RETURN(cv::Mat image, DecodeImage(record.image_path));
  if (image.depth() != CV_8U) {
    return InvalidArgumentError(record.image_path + ": image must be 8-bit, got " +
                                DescribeType(image.type()));
  }
  try {
    if (image.channels() == 3) {
      cv::cvtColor(image, image, cv::COLOR_BGR2GRAY);
    } else if (image.channels() == 4) {
      cv::cvtColor(image, image, cv::COLOR_BGRA2GRAY);
    } else if (image.channels() != 1) {
      return InvalidArgumentError(record.image_path + ": image must have 1, 3 or 4 channels, got " +
                                  DescribeType(image.type()));
    }
  } catch (const cv::Exception& e) {
    return InternalError(record.image_path + ": grey conversion failed: " + e.what());
  }
  EXO_RETURN_IF_ERROR(
      CheckSizeMatchesIntrinsics(image, record.image_path, stream.sensor.intrinsics));
  return image;
}

}  // namespace exo::pipeline
