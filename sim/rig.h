// The simulated sensor rig, after the paper's unit (Sec. III-A): a Sevensense Alphasense with three
// hardware-synchronised wide-angle global-shutter cameras (a front stereo pair and a lateral one)
// and an IMU, plus Intel RealSense D435i and D455 RGB-D cameras, rigidly mounted on the thigh.
// Body frame = IMU frame: x forward, y left, z up when the thigh is vertical.
#ifndef EXO_SIM_RIG_H_
#define EXO_SIM_RIG_H_

#include <string>
#include <string_view>
#include <vector>

#include "core/camera_model.h"
#include "core/imu_sample.h"
#include "core/se3.h"
#include "core/status.h"
#include "sim/sensor_noise.h"

namespace exo::sim {

struct RigCamera {
  std::string name;   // "cam0", "rgbd_d435i", ...
  bool rgbd = false;  // Colour + depth; else a grey global-shutter camera.
  core::CameraIntrinsics intrinsics;
  core::SE3 T_body_sensor;
  double rate_hz = 20.0;
  double image_noise_sigma = 2.0;  // Grey levels of read noise.
  StereoDepthNoise depth_noise;    // RGB-D only.
  double depth_scale_m = 0.001;    // RGB-D only: millimetre depth units, as RealSense's z16.
};

struct RigSpec {
  std::string name;
  std::vector<RigCamera> cameras;
  double imu_rate_hz = 200.0;
  core::ImuNoise imu_noise;
};

// "default" (3 wide cameras + IMU + 2 RGB-D) and the camera-study variants "wide3", "wide2",
// "narrow3", "narrow2" (global-shutter cameras + IMU only; paper Table I: wide = 92.4 x 126 deg,
// narrow = 64 x 90 deg, H x V), and "rgbd" (the two RGB-D cameras + IMU: enough to map from
// ground-truth poses at a third of the default's rendering time).
std::vector<std::string> RigNames();
StatusOr<RigSpec> MakeRig(std::string_view name);

}  // namespace exo::sim

#endif  // EXO_SIM_RIG_H_
