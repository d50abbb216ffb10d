#include "sim/rig.h"

#include <cmath>

namespace exo::sim {
namespace {

// Camera frame (x right, y down, z forward) looking along body +x.
Eigen::Matrix3d ForwardCamera() {
  Eigen::Matrix3d R;
  R.col(0) = -Eigen::Vector3d::UnitY();  // Camera x (right) = body -y.
  R.col(1) = -Eigen::Vector3d::UnitZ();  // Camera y (down) = body -z.
  R.col(2) = Eigen::Vector3d::UnitX();   // Camera z (forward) = body x.
  return R;
}

core::SE3 Mount(double yaw_deg, double pitch_down_deg, const Eigen::Vector3d& t_body) {
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
      ForwardCamera() *
      Eigen::AngleAxisd(pitch_down_deg * M_PI / 180.0, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return core::SE3(R, t_body);
}

// Alphasense-like wide camera, mounted in portrait: 480 x 640 px, equidistant fisheye with
// 92.4 deg horizontal x 126 deg vertical field of view (paper Table I).
core::CameraIntrinsics WideIntrinsics() {
  core::CameraIntrinsics c;
  c.model = core::CameraModelType::kEquidistant;
  c.width = 480;
  c.height = 640;
  c.fx = 240.0 / (92.4 / 2 * M_PI / 180.0);  // Equidistant: r = f * theta at the image edge.
  c.fy = 320.0 / (126.0 / 2 * M_PI / 180.0);
  c.cx = 239.5;
  c.cy = 319.5;
  c.distortion = {0.0, 0.0, 0.0, 0.0};
  return c;
}

// Narrow pinhole of the camera study: 64 deg x 90 deg (H x V), portrait 480 x 640.
core::CameraIntrinsics NarrowIntrinsics() {
  return core::CameraIntrinsics::Pinhole(480, 640, 240.0 / std::tan(32.0 * M_PI / 180.0),
                                         320.0 / std::tan(45.0 * M_PI / 180.0), 239.5, 319.5);
}

std::vector<RigCamera> GlobalShutterCameras(bool wide, int count) {
  const core::CameraIntrinsics intrinsics = wide ? WideIntrinsics() : NarrowIntrinsics();
  std::vector<RigCamera> cameras;
  // Front stereo pair, 11 cm baseline, and a lateral camera looking to the right (outwards on a
  // right-leg unit).
  const std::vector<core::SE3> mounts = {Mount(0, 0, {0.03, 0.055, 0.0}),
                                         Mount(0, 0, {0.03, -0.055, 0.0}),
                                         Mount(-90, 0, {0.0, -0.07, 0.0})};
  for (int i = 0; i < count; ++i) {
    RigCamera cam;
    cam.name = "cam" + std::to_string(i);
    cam.intrinsics = intrinsics;
    cam.T_body_sensor = mounts[static_cast<size_t>(i)];
    cam.rate_hz = 20.0;  // Alphasense default frame rate used for odometry.
    cameras.push_back(cam);
  }
  return cameras;
}

std::vector<RigCamera> RgbdCameras() {
  RigCamera d435;
  d435.name = "rgbd_d435i";
  d435.rgbd = true;
  // D435i depth at 640x360: 87 x 58 deg (Intel D400 series datasheet, depth FoV).
  d435.intrinsics =
      core::CameraIntrinsics::Pinhole(640, 360, 320.0 / std::tan(43.5 * M_PI / 180),
                                      180.0 / std::tan(29.0 * M_PI / 180), 319.5, 179.5);
  d435.T_body_sensor = Mount(0, 35, {0.08, 0.0, -0.05});  // Looks at the ground ahead.
  d435.rate_hz = 15.0;
  d435.depth_noise.baseline_m = 0.050;
  d435.depth_noise.focal_px = d435.intrinsics.fx;

  RigCamera d455 = d435;
  d455.name = "rgbd_d455";
  // D455 at 640x400: 90 x 64 deg (colour-aligned stream of the datasheet's 87 x 58 depth + margin).
  d455.intrinsics =
      core::CameraIntrinsics::Pinhole(640, 400, 320.0 / std::tan(45.0 * M_PI / 180),
                                      200.0 / std::tan(32.0 * M_PI / 180), 319.5, 199.5);
  d455.T_body_sensor = Mount(0, 15, {0.08, 0.0, 0.05});
  d455.depth_noise.baseline_m = 0.095;  // D455: 95 mm baseline (Intel D400 series datasheet).
  d455.depth_noise.focal_px = d455.intrinsics.fx;
  d455.depth_noise.max_range_m = 10.0;
  return {d435, d455};
}

core::ImuNoise AlphasenseImuNoise() {
  core::ImuNoise noise;
  // Bosch BMI085 (the Alphasense IMU) datasheet: gyro 0.014 deg/s/sqrt(Hz), accel 120 ug/sqrt(Hz)
  // (high-performance mode); random walks as commonly used with Kalibr for this class of MEMS IMU.
  noise.gyro_noise_density = 0.014 * M_PI / 180.0;
  noise.accel_noise_density = 120e-6 * 9.81;
  noise.gyro_random_walk = 2.0e-5;
  noise.accel_random_walk = 3.0e-3;
  return noise;
}

}  // namespace

std::vector<std::string> RigNames() {
  return {"default", "wide3", "wide2", "narrow3", "narrow2", "rgbd"};
}

StatusOr<RigSpec> MakeRig(std::string_view name) {
  RigSpec rig;
  rig.name = std::string(name);
  rig.imu_noise = AlphasenseImuNoise();
  if (name == "default") {
    rig.cameras = GlobalShutterCameras(/*wide=*/true, 3);
    for (RigCamera& cam : RgbdCameras()) rig.cameras.push_back(cam);
  } else if (name == "rgbd") {
    rig.cameras = RgbdCameras();
  } else if (name == "wide3" || name == "wide2" || name == "narrow3" || name == "narrow2") {
    rig.cameras = GlobalShutterCameras(name[0] == 'w', name.back() - '0');
  } else {
    std::string known;
    for (const std::string& n : RigNames()) known += (known.empty() ? "" : ", ") + n;
    return InvalidArgumentError("unknown rig '" + std::string(name) + "' (known: " + known + ")");
  }
  return rig;
}

}  // namespace exo::sim
