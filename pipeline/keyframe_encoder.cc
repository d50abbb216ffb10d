#include "pipeline/keyframe_encoder.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "pipeline/dataset/sequence.h"

namespace exo::pipeline {
namespace {

StatusOr<std::string> Encode(const char* ext, const cv::Mat& image,
                             const std::vector<int>& params) {
  std::vector<uchar> buffer;
  try {
    if (!cv::imencode(ext, image, buffer, params)) {
      return InternalError(std::string("OpenCV could not encode ") + ext);
    }
  } catch (const cv::Exception& e) {
    return InternalError(std::string("OpenCV could not encode ") + ext + ": " + e.what());
  }
  return std::string(buffer.begin(), buffer.end());
}

constexpr char kVstCodec[] = "depth-vst16";
constexpr char kVstMagic[4] = {'E', 'X', 'V', 'D'};
constexpr uint32_t kVstVersion = 1;
constexpr size_t kVstHeaderBytes = 40;

// The variance-stabilising transform of sigma(z) = a + b z^2 and its inverse (header comment).
struct Vst {
  double a, b, step;
  double Index(double z) const { return std::atan(z * std::sqrt(b / a)) / std::sqrt(a * b) / step; }
  double Depth(double index) const {
    return std::tan(index * step * std::sqrt(a * b)) / std::sqrt(b / a);
  }
  // The largest index + 1 (z -> infinity).
  double MaxIndex() const { return M_PI / 2.0 / std::sqrt(a * b) / step + 1.0; }
};

// Each 2x2 block -> the mean of its valid pixels within 3 sigma(z) + 3% of z of the block's nearest
// one: the noise, plus a slanted surface's depth change across a block (3% for a surface seen 86
// degrees off its normal at 1/500 rad per pixel), but not a jump to another surface.
cv::Mat HalveDepth(const cv::Mat& depth, double scale_m, const DepthNoise& noise) {
  cv::Mat out(depth.rows / 2, depth.cols / 2, CV_16UC1);
  for (int v = 0; v < out.rows; ++v) {
    const uint16_t* r0 = depth.ptr<uint16_t>(2 * v);
    const uint16_t* r1 = depth.ptr<uint16_t>(2 * v + 1);
    uint16_t* o = out.ptr<uint16_t>(v);
    for (int u = 0; u < out.cols; ++u) {
      const uint16_t d[4] = {r0[2 * u], r0[2 * u + 1], r1[2 * u], r1[2 * u + 1]};
      int nearest = 65536;
      for (const uint16_t x : d) {
        if (x > 0) nearest = std::min<int>(nearest, x);
      }
      if (nearest == 65536) {
        o[u] = 0;
        continue;
      }
      const double z = nearest * scale_m;
      const double limit =
          (3.0 * (noise.sigma_a_m + noise.sigma_b_per_m * z * z) + 0.03 * z) / scale_m;
      int sum = 0, n = 0;
      for (const uint16_t x : d) {
        if (x > 0 && x - nearest <= limit) sum += x, ++n;
      }
      o[u] = static_cast<uint16_t>((sum + n / 2) / n);
    }
  }
  return out;
}

template <typename T>
void Put(std::string* out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out->append(bytes, sizeof(T));
}

template <typename T>
T Get(const std::string& in, size_t offset) {
  T value;
  std::memcpy(&value, in.data() + offset, sizeof(T));
  return value;
}

StatusOr<cv::Mat> DecodePng16(const char* data, size_t size, const std::string& codec) {
  cv::Mat decoded;
  try {
    const cv::Mat raw(1, static_cast<int>(size), CV_8UC1, const_cast<char*>(data));
    decoded = cv::imdecode(raw, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return DataLossError("could not decode " + codec + " image: " + e.what());
  }
  if (decoded.empty()) return DataLossError("could not decode " + codec + " image");
  if (decoded.type() != CV_16UC1) {
    return DataLossError(codec + " image is not 16-bit single-channel");
  }
  return decoded;
}

StatusOr<cv::Mat> DecodeVst(const std::string& bytes) {
  if (bytes.size() < kVstHeaderBytes || std::memcmp(bytes.data(), kVstMagic, 4) != 0) {
    return DataLossError("depth-vst16 image has no valid header");
  }
  if (Get<uint32_t>(bytes, 4) != kVstVersion) {
    return DataLossError("depth-vst16 version " + std::to_string(Get<uint32_t>(bytes, 4)) +
                         " is not supported (this build reads version 1)");
  }
  const Vst vst{Get<double>(bytes, 8), Get<double>(bytes, 16), Get<double>(bytes, 24)};
  const double scale_m = Get<double>(bytes, 32);
  for (const double x : {vst.a, vst.b, vst.step, scale_m}) {
    if (!(x > 0.0) || !std::isfinite(x)) return DataLossError("depth-vst16 header is corrupt");
  }
  EXO_ASSIGN_OR_RETURN(cv::Mat index, DecodePng16(bytes.data() + kVstHeaderBytes,
                                                  bytes.size() - kVstHeaderBytes, kVstCodec));
  double max_index = 0.0;
  cv::minMaxLoc(index, nullptr, &max_index);
  if (max_index > vst.MaxIndex()) return DataLossError("depth-vst16 index beyond its range");
  std::vector<uint16_t> units(static_cast<size_t>(max_index) + 1, 0);
  for (size_t n = 1; n < units.size(); ++n) {
    const double d = vst.Depth(static_cast<double>(n) - 1.0) / scale_m;
    units[n] = static_cast<uint16_t>(std::clamp(std::lround(d), 1L, 65535L));
  }
  for (int v = 0; v < index.rows; ++v) {
    uint16_t* row = index.ptr<uint16_t>(v);
    for (int u = 0; u < index.cols; ++u) row[u] = units[row[u]];
  }
  return index;
}

}  // namespace

Status ImageEncoderOptions::Validate() const {
  if (jpeg_quality < 1 || jpeg_quality > 100) {
    return InvalidArgumentError("jpeg_quality must be in 1..100, got " +
                                std::to_string(jpeg_quality));
  }
  if (png_compression < 0 || png_compression > 9) {
    return InvalidArgumentError("png_compression must be in 0..9, got " +
                                std::to_string(png_compression));
  }
  if (depth_downsample != 1 && depth_downsample != 2) {
    return InvalidArgumentError("depth_downsample must be 1 or 2, got " +
                                std::to_string(depth_downsample));
  }
  if (!(depth_step_sigmas >= 0.0) || !(depth_step_sigmas <= 4.0)) {
    return InvalidArgumentError("depth_step_sigmas must be in 0..4, got " +
                                std::to_string(depth_step_sigmas));
  }
  return Status::Ok();
}

StatusOr<core::EncodedImage> EncodeColorJpeg(const cv::Mat& color,
                                             const ImageEncoderOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  if (color.empty() || (color.type() != CV_8UC3 && color.type() != CV_8UC1)) {
    return InvalidArgumentError("colour image must be non-empty 8-bit with 1 or 3 channels");
  }
  EXO_ASSIGN_OR_RETURN(std::string bytes,
                       Encode(".jpg", color, {cv::IMWRITE_JPEG_QUALITY, options.jpeg_quality}));
  return core::EncodedImage{"jpeg", std::move(bytes), color.cols, color.rows};
}

StatusOr<core::EncodedImage> EncodeDepthPng16(const cv::Mat& depth,
                                              const ImageEncoderOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  if (depth.empty() || depth.type() != CV_16UC1) {
    return InvalidArgumentError("depth image must be non-empty 16-bit single-channel");
  }
  EXO_ASSIGN_OR_RETURN(
      std::string bytes,
      Encode(".png", depth, {cv::IMWRITE_PNG_COMPRESSION, options.png_compression}));
  return core::EncodedImage{"png16", std::move(bytes), depth.cols, depth.rows};
}

StatusOr<core::EncodedImage> EncodeKeyframeDepth(const cv::Mat& depth, double depth_scale_m,
                                                 const DepthNoise& noise,
                                                 const ImageEncoderOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  if (depth.empty() || depth.type() != CV_16UC1) {
    return InvalidArgumentError("depth image must be non-empty 16-bit single-channel");
  }
  if (!(depth_scale_m > 0.0) || !std::isfinite(depth_scale_m)) {
    return InvalidArgumentError("depth_scale_m must be > 0");
  }
  if (options.depth_downsample == 2 && (depth.cols < 2 || depth.rows < 2)) {
    return InvalidArgumentError("depth image is too small to downsample");
  }
  const cv::Mat stored =
      options.depth_downsample == 2 ? HalveDepth(depth, depth_scale_m, noise) : depth;
  const Vst vst{std::max(noise.sigma_a_m, depth_scale_m), noise.sigma_b_per_m,
                options.depth_step_sigmas};
  if (!(vst.step > 0.0) || !(vst.b > 0.0) || !(vst.MaxIndex() < 65535.0)) {
    return EncodeDepthPng16(stored, options);
  }
  cv::Mat index(stored.size(), CV_16UC1);
  for (int v = 0; v < stored.rows; ++v) {
    const uint16_t* in = stored.ptr<uint16_t>(v);
    uint16_t* out = index.ptr<uint16_t>(v);
    for (int u = 0; u < stored.cols; ++u) {
      out[u] =
          in[u] == 0 ? 0 : static_cast<uint16_t>(std::lround(vst.Index(in[u] * depth_scale_m)) + 1);
    }
  }
  EXO_ASSIGN_OR_RETURN(
      std::string png,
      Encode(".png", index, {cv::IMWRITE_PNG_COMPRESSION, options.png_compression}));
  std::string bytes(kVstMagic, 4);
  Put(&bytes, kVstVersion);
  for (const double x : {vst.a, vst.b, vst.step, depth_scale_m}) Put(&bytes, x);
  bytes += png;
  return core::EncodedImage{kVstCodec, std::move(bytes), stored.cols, stored.rows};
}

StatusOr<cv::Mat> DecodeImage(const core::EncodedImage& image) {
  if (image.codec == "png16") {
    return DecodePng16(image.bytes.data(), image.bytes.size(), image.codec);
  }
  if (image.codec == kVstCodec) return DecodeVst(image.bytes);
  if (image.codec != "jpeg") {
    return InvalidArgumentError("unknown image codec '" + image.codec + "'");
  }
  cv::Mat decoded;
  try {
    const cv::Mat raw(1, static_cast<int>(image.bytes.size()), CV_8UC1,
                      const_cast<char*>(image.bytes.data()));
    decoded = cv::imdecode(raw, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    return DataLossError(std::string("could not decode jpeg image: ") + e.what());
  }
  if (decoded.empty()) return DataLossError("could not decode jpeg image");
  return decoded;
}

}  // namespace exo::pipeline
