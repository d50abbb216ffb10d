// ORB features of a keyframe or a relocalisation query (paper III-C, III-F): keypoints, 256-bit
// descriptors and, where the depth image has a valid measurement, the 3D point in the camera
// frame. Stored with a keyframe as the "orb-v1" payload (core::KeyframeData::features).
#ifndef EXO_PIPELINE_PLACE_FEATURES_H_
#define EXO_PIPELINE_PLACE_FEATURES_H_

#include <array>
#include <bit>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/camera_model.h"
#include "core/map_sink.h"
#include "core/status.h"

namespace cv {
class Mat;
}

namespace exo::pipeline::place {

// A 256-bit binary descriptor (ORB), as four 64-bit words.
using Descriptor = std::array<uint64_t, 4>;

inline int HammingDistance(const Descriptor& a, const Descriptor& b) {
  return std::popcount(a[0] ^ b[0]) + std::popcount(a[1] ^ b[1]) + std::popcount(a[2] ^ b[2]) +
         std::popcount(a[3] ^ b[3]);
}

struct Feature {
  Eigen::Vector2f uv = Eigen::Vector2f::Zero();  // Pixel in the colour image.
  int octave = 0;                                // Pyramid level it was detected at.
  // Point in the camera frame [m] from the depth image; NaN when there is no valid depth.
  Eigen::Vector3f p_cam = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
  Descriptor descriptor{};

  bool has_point() const { return std::isfinite(p_cam.z()); }
};

struct FeatureOptions {
  int max_features = 1000;    // Default: 1000, ORB-SLAM's budget for 640x480.
  int pyramid_levels = 8;     // Default: 8.
  double scale_factor = 1.2;  // Between pyramid levels. Default: 1.2.
  int fast_threshold = 20;    // FAST corner threshold. Default: 20.
  double min_depth_m = 0.2;   // Depth outside [min, max] counts as missing. Default 0.2 m.
  double max_depth_m = 6.0;   // Default: 6 m (Kinect-class sensors are too noisy beyond).
  // The depth of a feature is the median of the valid pixels in a 3x3 depth patch around it,
  // kept when they agree within this fraction of the depth (no point straddling an edge).
  double max_depth_spread = 0.05;

  Status Validate() const;
};

// ORB features of `image` (8-bit grey or BGR). `depth` (16-bit, `depth_scale_m` metres per unit,
// 0 = no measurement) is registered to the image and may be smaller by an integer factor; it may be
// empty (no 3D points). `camera` is the colour camera (its unprojection gives the rays).
StatusOr<std::vector<Feature>> ExtractFeatures(const cv::Mat& image, const cv::Mat& depth,
                                               double depth_scale_m,
                                               const core::CameraModel& camera,
                                               const FeatureOptions& options);

// The two halves of ExtractFeatures, for a caller that decodes the depth image meanwhile:
// keypoints and descriptors only (no 3D points), then the 3D points from `depth` (as above;
// empty = none).
StatusOr<std::vector<Feature>> DetectFeatures(const cv::Mat& image, const core::CameraModel& camera,
                                              const FeatureOptions& options);
Status AddFeaturePoints(const cv::Mat& depth, double depth_scale_m, const core::CameraModel& camera,
                        const FeatureOptions& options, std::vector<Feature>* features);

// "orb-v1": little-endian u32 count, then per feature u16 u*8, u16 v*8, u8 octave, 3 x i16 point
// [mm] (INT16_MIN = none), 32 descriptor bytes (43 bytes per feature).
inline constexpr char kFeatureCodec[] = "orb-v1";
core::Blob EncodeFeatures(const std::vector<Feature>& features);
// DataLoss when the payload is truncated, has trailing bytes or another codec.
StatusOr<std::vector<Feature>> DecodeFeatures(const core::Blob& blob);

}  // namespace exo::pipeline::place

#endif  // EXO_PIPELINE_PLACE_FEATURES_H_
