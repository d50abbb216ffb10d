#include "pipeline/place/features.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include <tbb/task_group.h>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

namespace exo::pipeline::place {
namespace {

constexpr size_t kBytesPerFeature = 2 + 2 + 1 + 3 * 2 + 32;
constexpr int16_t kNoPoint = std::numeric_limits<int16_t>::min();

// Median depth [m] of the valid pixels of the 3x3 patch around depth pixel (x, y), or NaN when
// there are none or they spread over more than `max_spread` of their median.
float PatchDepth(const cv::Mat& depth, int x, int y, double scale, const FeatureOptions& o) {
  float values[9];
  int n = 0;
  for (int dy = -1; dy <= 1; ++dy) {
    const int yy = y + dy;
    if (yy < 0 || yy >= depth.rows) continue;
    const uint16_t* row = depth.ptr<uint16_t>(yy);
    for (int dx = -1; dx <= 1; ++dx) {
      const int xx = x + dx;
      if (xx < 0 || xx >= depth.cols || row[xx] == 0) continue;
      const float z = static_cast<float>(row[xx] * scale);
      if (z >= o.min_depth_m && z <= o.max_depth_m) values[n++] = z;
    }
  }
  if (n == 0) return std::numeric_limits<float>::quiet_NaN();
  for (int i = 1; i < n; ++i) {  // Insertion sort of at most 9 values.
    for (int j = i; j > 0 && values[j] < values[j - 1]; --j) std::swap(values[j], values[j - 1]);
  }
  const float median = values[n / 2];
  if (values[n - 1] - values[0] > o.max_depth_spread * median) {
    return std::numeric_limits<float>::quiet_NaN();
  }
  return median;
}

void PutU16(std::string* out, uint16_t v) {
  out->push_back(static_cast<char>(v & 0xff));
  out->push_back(static_cast<char>(v >> 8));
}

uint16_t GetU16(const unsigned char* p) { return static_cast<uint16_t>(p[0] | (p[1] << 8)); }

int16_t ToMillimetres(float v) {
  return static_cast<int16_t>(std::clamp(std::lround(v * 1000.0f), -32767L, 32767L));
}

}  // namespace

Status FeatureOptions::Validate() const {
  if (max_features < 1 || max_features > 100000) {
    return InvalidArgumentError("features: max_features must be in 1..100000");
  }
  if (pyramid_levels < 1 || pyramid_levels > 16) {
    return InvalidArgumentError("features: pyramid_levels must be in 1..16");
  }
  if (!(scale_factor > 1.0 && scale_factor <= 2.0)) {
    return InvalidArgumentError("features: scale_factor must be in (1, 2]");
  }
  if (fast_threshold < 1 || fast_threshold > 255) {
    return InvalidArgumentError("features: fast_threshold must be in 1..255");
  }
  if (!(min_depth_m >= 0.0 && max_depth_m > min_depth_m && max_depth_m < 30.0)) {
    return InvalidArgumentError("features: depth range must satisfy 0 <= min < max < 30 m");
  }
  if (!(max_depth_spread > 0.0 && max_depth_spread <= 1.0)) {
    return InvalidArgumentError("features: max_depth_spread must be in (0, 1]");
  }
  return Status::Ok();
}

StatusOr<std::vector<Feature>> DetectFeatures(const cv::Mat& image, const core::CameraModel& camera,
                                              const FeatureOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3)) {
    return InvalidArgumentError("features: the image must be 8-bit grey or BGR");
  }
  if (image.cols != camera.width() || image.rows != camera.height()) {
    return InvalidArgumentError("features: image is " + std::to_string(image.cols) + "x" +
                                std::to_string(image.rows) + " but the camera is " +
                                std::to_string(camera.width()) + "x" +
                                std::to_string(camera.height()));
  }
  cv::Mat grey;
  if (image.channels() == 3) {
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  } else {
    grey = image;
  }

  // OpenCV's ORB, one pyramid level at a time: each level's ORB runs as a task as soon as the
  // level is resized, so the levels share the cores (cv::ORB does them one after another). The
  // result is cv::ORB's own, keypoint for keypoint and bit for bit (place_test checks it): the
  // levels are resized from the previous one with INTER_LINEAR_EXACT at cv::ORB's sizes, each
  // level keeps cv::ORB's share of the features, and detection, Harris ranking, orientation,
  // smoothing and descriptors are cv::ORB's on that level.
  const int levels = options.pyramid_levels;
  const int budget = options.max_features;
  // cv::ORB keeps its float scale factor in a double: (double)1.2f, not 1.2.
  const double scale_factor = static_cast<float>(options.scale_factor);
  std::vector<int> per_level(static_cast<size_t>(levels));
  {  // cv::ORB's split of the budget (a geometric series), in its float arithmetic.
    const float factor = static_cast<float>(1.0 / scale_factor);
    float desired =
        budget * (1 - factor) / (1 - static_cast<float>(std::pow(double{factor}, levels)));
    int sum = 0;
    for (int level = 0; level + 1 < levels; ++level) {
      per_level[level] = cvRound(desired);
      sum += per_level[level];
      desired *= factor;
    }
    per_level[levels - 1] = std::max(budget - sum, 0);
  }
  struct Level {
    cv::Mat image;
    float scale = 1.0f;
    std::vector<cv::KeyPoint> keypoints;
    cv::Mat descriptors;
  };
  std::vector<Level> pyramid(static_cast<size_t>(levels));
  auto detect = [&](int level) {
    Level& l = pyramid[level];
    if (per_level[level] == 0) return;
    cv::Ptr<cv::ORB> orb =
        cv::ORB::create(per_level[level], static_cast<float>(scale_factor), 1, 31, 0, 2,
                        cv::ORB::HARRIS_SCORE, 31, options.fast_threshold);
    orb->detectAndCompute(l.image, cv::noArray(), l.keypoints, l.descriptors);
    for (cv::KeyPoint& k : l.keypoints) {
      k.octave = level;
      k.pt *= l.scale;
    }
  };
  tbb::task_group tasks;
  pyramid[0].image = grey;
  tasks.run([&] { detect(0); });
  for (int level = 1; level < levels; ++level) {
    Level& l = pyramid[level];
    l.scale = static_cast<float>(std::pow(scale_factor, level));
    const cv::Size size(cvRound(grey.cols / l.scale), cvRound(grey.rows / l.scale));
    cv::resize(pyramid[level - 1].image, l.image, size, 0, 0, cv::INTER_LINEAR_EXACT);
    tasks.run([&, level] { detect(level); });
  }
  tasks.wait();

  std::vector<Feature> features;
  features.reserve(static_cast<size_t>(budget));
  for (const Level& l : pyramid) {
    for (size_t i = 0; i < l.keypoints.size(); ++i) {
      Feature f;
      f.uv = Eigen::Vector2f(l.keypoints[i].pt.x, l.keypoints[i].pt.y);
      f.octave = l.keypoints[i].octave;
      std::memcpy(f.descriptor.data(), l.descriptors.ptr<uint8_t>(static_cast<int>(i)), 32);
      features.push_back(f);
    }
  }
  return features;
}

Status AddFeaturePoints(const cv::Mat& depth, double depth_scale_m, const core::CameraModel& camera,
                        const FeatureOptions& options, std::vector<Feature>* features) {
  if (depth.empty()) return Status::Ok();
  if (depth.type() != CV_16UC1) return InvalidArgumentError("features: depth must be 16-bit");
  if (!(depth_scale_m > 0.0 && std::isfinite(depth_scale_m))) {
    return InvalidArgumentError("features: depth scale must be finite and > 0");
  }
  const int depth_factor = camera.width() / depth.cols;
  if (depth_factor < 1 || depth.cols * depth_factor != camera.width() ||
      depth.rows * depth_factor != camera.height()) {
    return InvalidArgumentError("features: depth " + std::to_string(depth.cols) + "x" +
                                std::to_string(depth.rows) +
                                " is not the image size divided by an integer");
  }
  for (Feature& f : *features) {
    const int dx = static_cast<int>(f.uv.x()) / depth_factor;
    const int dy = static_cast<int>(f.uv.y()) / depth_factor;
    const float z = PatchDepth(depth, dx, dy, depth_scale_m, options);
    Eigen::Vector3d bearing;
    if (std::isfinite(z) && camera.Unproject(f.uv.cast<double>(), &bearing) && bearing.z() > 1e-6) {
      f.p_cam = (bearing / bearing.z() * z).cast<float>();
    }
  }
  return Status::Ok();
}

StatusOr<std::vector<Feature>> ExtractFeatures(const cv::Mat& image, const cv::Mat& depth,
                                               double depth_scale_m,
                                               const core::CameraModel& camera,
                                               const FeatureOptions& options) {
  EXO_ASSIGN_OR_RETURN(std::vector<Feature> features, DetectFeatures(image, camera, options));
  EXO_RETURN_IF_ERROR(AddFeaturePoints(depth, depth_scale_m, camera, options, &features));
  return features;
}

core::Blob EncodeFeatures(const std::vector<Feature>& features) {
  core::Blob blob;
  blob.codec = kFeatureCodec;
  std::string& out = blob.bytes;
  out.reserve(4 + features.size() * kBytesPerFeature);
  const uint32_t n = static_cast<uint32_t>(features.size());
  for (int b = 0; b < 4; ++b) out.push_back(static_cast<char>((n >> (8 * b)) & 0xff));
  for (const Feature& f : features) {
    PutU16(&out, static_cast<uint16_t>(std::clamp(std::lround(f.uv.x() * 8.0f), 0L, 65535L)));
    PutU16(&out, static_cast<uint16_t>(std::clamp(std::lround(f.uv.y() * 8.0f), 0L, 65535L)));
    out.push_back(static_cast<char>(std::clamp(f.octave, 0, 255)));
    for (int k = 0; k < 3; ++k) {
      const int16_t mm = f.has_point() ? ToMillimetres(f.p_cam[k]) : kNoPoint;
      PutU16(&out, static_cast<uint16_t>(mm));
    }
    const size_t at = out.size();
    out.resize(at + 32);
    std::memcpy(out.data() + at, f.descriptor.data(), 32);
  }
  return blob;
}

StatusOr<std::vector<Feature>> DecodeFeatures(const core::Blob& blob) {
  if (blob.codec != kFeatureCodec) {
    return DataLossError("features: codec '" + blob.codec + "' is not " + kFeatureCodec);
  }
  const auto* p = reinterpret_cast<const unsigned char*>(blob.bytes.data());
  if (blob.bytes.size() < 4) return DataLossError("features: payload shorter than its header");
  const uint32_t n = p[0] | (p[1] << 8) | (p[2] << 16) | (static_cast<uint32_t>(p[3]) << 24);
  if ((blob.bytes.size() - 4) / kBytesPerFeature < n ||
      blob.bytes.size() != 4 + static_cast<size_t>(n) * kBytesPerFeature) {
    return DataLossError("features: payload of " + std::to_string(blob.bytes.size()) +
                         " bytes does not hold " + std::to_string(n) + " features");
  }
  std::vector<Feature> features(n);
  p += 4;
  for (Feature& f : features) {
    f.uv = Eigen::Vector2f(GetU16(p) / 8.0f, GetU16(p + 2) / 8.0f);
    f.octave = p[4];
    const int16_t x = static_cast<int16_t>(GetU16(p + 5));
    const int16_t y = static_cast<int16_t>(GetU16(p + 7));
    const int16_t z = static_cast<int16_t>(GetU16(p + 9));
    if (x != kNoPoint && y != kNoPoint && z != kNoPoint) {
      f.p_cam = Eigen::Vector3f(x, y, z) * 1e-3f;
    }
    std::memcpy(f.descriptor.data(), p + 11, 32);
    p += kBytesPerFeature;
  }
  return features;
}

}  // namespace exo::pipeline::place
