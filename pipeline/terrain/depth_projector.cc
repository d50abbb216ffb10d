#include "pipeline/terrain/depth_projector.h"

#include <cmath>

#include <opencv2/core/mat.hpp>

namespace exo::pipeline::terrain {

Status DepthProjectorOptions::Validate() const {
  if (!(min_range_m > 0 && max_range_m > min_range_m)) {
    return InvalidArgumentError("depth range must satisfy 0 < min < max");
  }
  if (pixel_stride < 1 || pixel_stride > 64) {
    return InvalidArgumentError("pixel stride must be 1..64");
  }
  if (!(lateral_px >= 0)) return InvalidArgumentError("lateral noise must be >= 0");
  if (!(max_horizontal_sigma_m > 0)) {
    return InvalidArgumentError("max horizontal sigma must be > 0");
  }
  if (free_space_stride < 0 || free_space_stride > 64) {
    return InvalidArgumentError("free-space stride must be 0..64");
  }
  if (!(free_space_margin_m >= 0 && free_space_margin_m <= 1)) {
    return InvalidArgumentError("free-space margin must be in [0, 1] m");
  }
  return Status::Ok();
}

StatusOr<DepthProjector> DepthProjector::Create(const core::CameraIntrinsics& intrinsics,
                                                double depth_scale_m, const DepthNoise& noise,
                                                const DepthProjectorOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  if (!(depth_scale_m > 0)) return InvalidArgumentError("depth scale must be > 0");
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<core::CameraModel> camera,
                       core::CreateCameraModel(intrinsics));
  DepthProjector p;
  p.width_ = intrinsics.width;
  p.height_ = intrinsics.height;
  p.depth_scale_m_ = depth_scale_m;
  p.noise_ = noise;
  p.options_ = options;
  p.inv_focal_ = 2.0 / (intrinsics.fx + intrinsics.fy);
  const size_t n = static_cast<size_t>(p.width_) * p.height_;
  p.ray_x_.assign(n, std::numeric_limits<float>::quiet_NaN());
  p.ray_y_.assign(n, std::numeric_limits<float>::quiet_NaN());
  for (int v = 0; v < p.height_; ++v) {
    for (int u = 0; u < p.width_; ++u) {
      Eigen::Vector3d bearing;
      if (!camera->Unproject({u, v}, &bearing) || !(bearing.z() > 1e-6)) continue;
      p.ray_x_[static_cast<size_t>(v) * p.width_ + u] =
          static_cast<float>(bearing.x() / bearing.z());
      p.ray_y_[static_cast<size_t>(v) * p.width_ + u] =
          static_cast<float>(bearing.y() / bearing.z());
    }
  }
  return p;
}

Status DepthProjector::Project(const cv::Mat& depth, const core::SE3& T_map_camera,
                               std::vector<HeightMeasurement>* out,
                               std::vector<Eigen::Vector3f>* free_space_ends) const {
  out->clear();
  if (free_space_ends != nullptr) free_space_ends->clear();
  if (depth.type() != CV_16UC1) return InvalidArgumentError("depth must be 16-bit single-channel");
  if (depth.cols != width_ || depth.rows != height_) {
    return InvalidArgumentError("depth is " + std::to_string(depth.cols) + "x" +
                                std::to_string(depth.rows) + ", the intrinsics say " +
                                std::to_string(width_) + "x" + std::to_string(height_));
  }
  const Eigen::Matrix3f R = T_map_camera.RotationMatrix().cast<float>();
  const Eigen::Vector3f t = T_map_camera.translation().cast<float>();
  const float scale = static_cast<float>(depth_scale_m_);
  const uint16_t min_d =
      static_cast<uint16_t>(std::min(std::ceil(options_.min_range_m / depth_scale_m_), 65535.0));
  const double max_units = std::floor(options_.max_range_m / depth_scale_m_);
  const uint16_t max_d = static_cast<uint16_t>(std::min(max_units, 65535.0));
  const float z_cut = t.z() + static_cast<float>(options_.max_height_above_sensor_m);
  const float a = static_cast<float>(noise_.sigma_a_m);
  const float b = static_cast<float>(noise_.sigma_b_per_m);
  const float lateral = static_cast<float>(options_.lateral_px * inv_focal_);  // [m per m depth]
  // Height change per unit change along the camera axes: the map z row of R.
  const float r20 = R(2, 0), r21 = R(2, 1), r22 = R(2, 2);
  const float lateral2 = lateral * lateral * (r20 * r20 + r21 * r21);
  const int stride = options_.pixel_stride;
  const float max_xy2 =
      static_cast<float>(options_.max_horizontal_sigma_m * options_.max_horizontal_sigma_m);
  out->reserve(static_cast<size_t>(width_ / stride + 1) * (height_ / stride + 1));
  if (free_space_ends != nullptr && options_.free_space_stride > 0) {
    const int fs = options_.free_space_stride;
    const float margin = static_cast<float>(options_.free_space_margin_m);
    for (int v = fs / 2; v < height_; v += fs) {
      const uint16_t* row = depth.ptr<uint16_t>(v);
      const float* rx = &ray_x_[static_cast<size_t>(v) * width_];
      const float* ry = &ray_y_[static_cast<size_t>(v) * width_];
      for (int u = fs / 2; u < width_; u += fs) {
        const uint16_t d = row[u];
        if (d < min_d || d > max_d || std::isnan(rx[u])) continue;
        const float z = d * scale;
        const float sigma = a + b * z * z;
        // The ray (x, y, 1) has length sqrt(ray2) per unit depth: pull back by the margin.
        const float length = z * std::sqrt(rx[u] * rx[u] + ry[u] * ry[u] + 1.0f);
        const float keep = 1.0f - (3.0f * sigma + margin) / length;
        if (!(keep > 0.0f)) continue;
        const Eigen::Vector3f p_camera(rx[u] * z * keep, ry[u] * z * keep, z * keep);
        free_space_ends->push_back(R * p_camera + t);
      }
    }
  }
  for (int v = 0; v < height_; v += stride) {
    const uint16_t* row = depth.ptr<uint16_t>(v);
    const float* rx = &ray_x_[static_cast<size_t>(v) * width_];
    const float* ry = &ray_y_[static_cast<size_t>(v) * width_];
    for (int u = 0; u < width_; u += stride) {
      const uint16_t d = row[u];
      if (d < min_d || d > max_d || std::isnan(rx[u])) continue;
      const float z = d * scale;
      const float px = rx[u] * z, py = ry[u] * z;
      const float wz = r20 * px + r21 * py + r22 * z + t.z();
      if (wz > z_cut) continue;
      const float sigma = a + b * z * z;
      // Axial noise moves the point along its ray (x, y, 1) * dz; lateral noise across it.
      const float along = r20 * rx[u] + r21 * ry[u] + r22;
      const float ray2 = rx[u] * rx[u] + ry[u] * ry[u] + 1.0f;
      if (sigma * sigma * (ray2 - along * along) > max_xy2) continue;
      const float variance = sigma * sigma * along * along + lateral2 * z * z;
      out->push_back({R(0, 0) * px + R(0, 1) * py + R(0, 2) * z + t.x(),
                      R(1, 0) * px + R(1, 1) * py + R(1, 2) * z + t.y(), wz, variance});
    }
  }
  return Status::Ok();
}

}  // namespace exo::pipeline::terrain
