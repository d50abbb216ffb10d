// A recorded sequence, read from one of the supported layouts:
//  - TUM RGB-D (rgb.txt, depth.txt, associations.txt, groundtruth.txt; depth factor configurable:
//    5000 for TUM, 1000 for 7-Scenes),
//  - EuRoC MAV (mav0/ with cam0, cam1, imu0 data.csv and sensor.yaml),
//  - the project's own layout: a folder with `manifest.json` describing every sensor and stream
//    (section "Own layout" below).
//
// Opening a sequence reads the index files and checks that every listed file exists; images are
// decoded on demand by LoadRgbdFrame / LoadGreyImage. Errors name the file and 1-based line.
//
// TUM RGB-D
// ---------
// associations.txt ("t_rgb rgb_path t_depth depth_path") is used when present; else rgb.txt and
// depth.txt ("t path") are associated by nearest timestamp within 0.02 s, each frame used at most
// once (the rule of TUM's associate.py); unmatched frames become warnings. One RGB-D stream named
// "rgbd" whose body frame is the camera frame. Intrinsics: SequenceOptions::tum_intrinsics, else
// camera-intrinsics.txt (3x3 matrix, 7-Scenes; image size from the first depth PNG), else TUM's
// 525/525/319.5/239.5 at 640x480 with a warning. groundtruth.txt (TUM format) when present.
//
// EuRoC MAV
// ---------
// mav0/cam0, mav0/cam1 (optional) and mav0/imu0, each with data.csv and sensor.yaml. Streams
// "cam0", "cam1", "imu0". Stereo is indexed by cam0: a cam1 entry without an image or without a
// cam0 image of the same timestamp is a warning (V1_01 lists such entries), a missing cam0 image
// an error. groundtruth.txt (TUM format, T_world_body) in the sequence root when present.
//
// Own layout
// ----------
// A folder with `manifest.json` (strict: unknown keys, missing required keys and wrong types are
// errors naming the key path, e.g. "manifest.json: sensors[1].camera: unknown key 'fxx'"):
//
//   {"format": "exosense-sequence",             // required
//    "version": 1,                              // required; this build reads version 1
//    "sensors": [                               // required, at least one; names unique
//      {"name": "rgbd_front", "kind": "rgbd",   // kind: "rgbd" | "camera" | "imu"
//       "rate_hz": 15,                          // optional, default 0 (unknown)
//       "camera": {"model": "pinhole-radtan",   // or "equidistant" (core/camera_model.h)
//                  "width": 640, "height": 480,
//                  "fx": 600, "fy": 600, "cx": 320, "cy": 240,
//                  "distortion": []},           // optional, default none
//       "T_body_sensor": {"translation": [0.1, 0, 0],          // optional, default identity;
//                         "quaternion_xyzw": [0, 0, 0, 1]},    // normalised on read
//       "depth_factor": 1000,                   // rgbd, required: depth units per metre (> 0)
//       "depth_noise": {"sigma_a_m": 0.0012, "sigma_b_per_m": 0.0019},  // rgbd, optional
//       "frames": "rgbd_front/frames.txt"},     // rgbd: lines "t color_path depth_path"
//      {"name": "cam0", "kind": "camera", "camera": {...}, "T_body_sensor": {...},
//       "frames": "cam0/frames.txt"},           // camera: lines "t path"
//      {"name": "imu0", "kind": "imu", "rate_hz": 200,
//       "noise": {"gyro_noise_density": 1.7e-4, "gyro_random_walk": 1.9e-5,   // optional; all
//                 "accel_noise_density": 2.0e-3, "accel_random_walk": 3.0e-3}, // four if given
//       "samples": "imu0/imu.csv"}],            // lines "t gx gy gz ax ay az" (space or comma)
//    "groundtruth": "groundtruth.txt",          // optional; TUM format, T_world_body
//    "groundtruth_up": [0, 0, 1]}               // optional: the ground truth's world is
//                                               // gravity-aligned with this up direction
//
// Paths are relative to the folder. Index files: one record per line, '#' starts a comment line,
// timestamps in seconds, strictly increasing; IMU in rad/s and m/s^2 in the body (IMU) frame.
#ifndef EXO_PIPELINE_DATASET_SEQUENCE_H_
#define EXO_PIPELINE_DATASET_SEQUENCE_H_

#include <optional>
#include <string>
#include <vector>

#include "core/camera_model.h"
#include "core/imu_sample.h"
#include "core/rgbd_frame.h"
#include "core/se3.h"
#include "core/status.h"
#include "core/trajectory.h"

namespace cv {
class Mat;
}

namespace exo::pipeline {

enum class SensorKind { kCamera, kRgbd, kImu };

// "camera", "rgbd", "imu" (the manifest's spelling).
const char* SensorKindName(SensorKind kind);

struct DepthNoise {
  // sigma(z) = a + b * z^2 [m] (Nguyen et al. 2012 style axial noise). Default: Kinect-like.
  double sigma_a_m = 0.0012;
  double sigma_b_per_m = 0.0019;
};

struct SensorInfo {
  std::string name;  // Unique within the sequence: "cam0", "rgbd_front", "imu0".
  SensorKind kind = SensorKind::kCamera;
  core::SE3 T_body_sensor;  // Extrinsics; the body frame is the IMU's.
  double rate_hz = 0.0;     // Nominal rate; 0 when unknown.
  // Cameras and RGB-D sensors:
  core::CameraIntrinsics intrinsics;
  // RGB-D sensors: metres per depth unit (1/5000 TUM, 1/1000 7-Scenes) and noise model.
  double depth_scale_m = 1.0 / 5000.0;
  DepthNoise depth_noise;
  // IMUs:
  core::ImuNoise imu_noise;
};

// One image (or colour + depth pair) of one sensor.
struct FrameRecord {
  double timestamp_s = 0.0;
  std::string image_path;  // Absolute or relative to the working directory. Grey or colour.
  std::string depth_path;  // RGB-D only; empty otherwise.
};

struct SensorStream {
  SensorInfo sensor;
  std::vector<FrameRecord> frames;   // Cameras and RGB-D; sorted by timestamp.
  std::vector<core::ImuSample> imu;  // IMUs; sorted by timestamp.
};

struct Sequence {
  std::string root;    // The folder that was opened.
  std::string format;  // "tum", "euroc" or "exosense".
  std::vector<SensorStream> streams;
  // Ground-truth body poses when the dataset has them (else empty). For TUM/7-Scenes the body
  // frame is the camera frame (no IMU).
  core::Trajectory groundtruth;
  // The up direction (unit) of the ground truth's world frame when it is gravity-aligned: +z for
  // EuRoC (Vicon/Leica frame) and the own layout's optional manifest key "groundtruth_up" (the
  // simulator writes +z); unknown for TUM (7-Scenes' frame is its first camera's).
  std::optional<Eigen::Vector3d> groundtruth_up;
  // Non-fatal findings, each naming the file (and line): e.g. frames skipped because their files
  // are missing when SequenceOptions::skip_missing_frames is set, or EuRoC cam1 timestamps
  // without a cam0 image. Never silently dropped: the CLI prints them.
  std::vector<std::string> warnings;

  // The first stream of a kind, or nullptr.
  const SensorStream* FindFirst(SensorKind kind) const;
  const SensorStream* Find(const std::string& sensor_name) const;
};

struct SequenceOptions {
  // TUM only: metres per depth unit. Default: TUM's 1/5000. 7-Scenes needs 1/1000.
  // Ignored by EuRoC and by the own layout (its manifest says).
  double tum_depth_scale_m = 1.0 / 5000.0;
  // TUM only: intrinsics of the colour camera. Default: TUM's fr1 ROS defaults are NOT assumed;
  // when unset, a `camera-intrinsics.txt` (3x3 matrix, 7-Scenes style) in the folder is read,
  // else the TUM default 525/525/319.5/239.5 at 640x480 is used and a warning is recorded.
  std::optional<core::CameraIntrinsics> tum_intrinsics;
  // When a listed image file is missing: false = fail naming it; true = skip the frame and record
  // a warning naming it.
  bool skip_missing_frames = false;
  // Largest accepted IMU csv / index file, as a guard against a wrong path [bytes].
  // Default: 512 MiB.
  size_t max_index_file_bytes = 512u << 20;
};

// Detects the layout: manifest.json -> own layout; mav0/ -> EuRoC; rgb.txt or associations.txt ->
// TUM. Fails with NotFound naming what was looked for.
StatusOr<Sequence> OpenSequence(const std::string& dir, const SequenceOptions& options = {});

StatusOr<Sequence> OpenTumSequence(const std::string& dir, const SequenceOptions& options = {});
StatusOr<Sequence> OpenEurocSequence(const std::string& dir, const SequenceOptions& options = {});
StatusOr<Sequence> OpenExosenseSequence(const std::string& dir,
                                        const SequenceOptions& options = {});

// Decodes frame `index` of an RGB-D stream: colour as CV_8UC3 BGR, depth as CV_16UC1. Fails naming
// the file when it cannot be decoded, when depth is not a 16-bit single-channel PNG, or when the
// image sizes disagree with each other or with the intrinsics.
StatusOr<core::RgbdFrame> LoadRgbdFrame(const SensorStream& stream, size_t index);

// Decodes only the depth of frame `index` of an RGB-D stream (CV_16UC1), checked as LoadRgbdFrame
// checks it. For terrain mapping, which needs no colour.
StatusOr<cv::Mat> LoadDepthImage(const SensorStream& stream, size_t index);

// Decodes frame `index` of a camera stream as 8-bit grey (CV_8UC1).
StatusOr<cv::Mat> LoadGreyImage(const SensorStream& stream, size_t index);

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_DATASET_SEQUENCE_H_
