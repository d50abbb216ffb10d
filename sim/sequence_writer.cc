#include "sim/sequence_writer.h"

#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/json_forms.h"
#include "core/trajectory.h"
#include "sim/imu_model.h"
#include "sim/renderer.h"
#include "sim/rig.h"
#include "sim/scene.h"
#include "sim/sensor_noise.h"

namespace exo::sim {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

constexpr double kExposureTime_s = 0.004;  // Global-shutter exposure for motion blur.

// Frame PNGs (grey and 16-bit depth): OpenCV's fast path, zlib level 1 with run-length matching
// and the Sub filter on every row. Naming IMWRITE_PNG_COMPRESSION instead switches to zlib's
// default strategy and libpng's adaptive per-row filter choice: on these noisy frames that took
// 2.4-2.7x the time for 5-6% larger files (measured on flat-small frames, 12.3 vs 4.6 ms per grey
// image). Lossless either way.
std::vector<int> FramePngParams() {
  return {cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_RLE};
}

// Deterministic per-frame seed, independent of the order frames are rendered in.
uint64_t FrameSeed(uint64_t seed, size_t camera, size_t frame) {
  uint64_t h =
      seed * 0x9E3779B97F4A7C15ull + camera * 0xBF58476D1CE4E5B9ull + frame * 0x94D049BB133111EBull;
  h ^= h >> 31;
  return h * 0xD6E8FEB86659FD93ull;
}

Status WriteText(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) return DataLossError("cannot write '" + path.string() + "'");
  return Status::Ok();
}

Status WriteImage(const fs::path& path, const cv::Mat& image, const std::vector<int>& params) {
  try {
    if (!cv::imwrite(path.string(), image, params)) {
      return DataLossError("cannot write image '" + path.string() + "'");
    }
  } catch (const cv::Exception& e) {
    return DataLossError("cannot write image '" + path.string() + "': " + e.what());
  }
  return Status::Ok();
}

std::string FrameName(size_t index, const char* ext) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%06zu.%s", index, ext);
  return buffer;
}

struct CameraJob {
  size_t camera;
  size_t frame;
  double t_s;
};

Status WriteGroundTruthMaps(const SceneSpec& scene, const SceneGeometry& geometry,
                            const GroundTruthOptions& options, const fs::path& dir, int floors) {
  for (int floor = 0; floor < floors; ++floor) {
    const core::GridMap map = FloorGroundTruth(scene, geometry, floor, options);
    const std::string stem = "floor" + std::to_string(floor);
    // Grid rows are x (i), columns y (j): images are written with row = i.
    const int nx = map.size_x(), ny = map.size_y();
    cv::Mat elevation(nx, ny, CV_32FC1), traversable(nx, ny, CV_8UC1), room(nx, ny, CV_16UC1);
    for (int i = 0; i < nx; ++i) {
      for (int j = 0; j < ny; ++j) {
        elevation.at<float>(i, j) = map.layer(kElevationLayer)(i, j);
        const float t = map.layer(kTraversableLayer)(i, j);
        traversable.at<uint8_t>(i, j) = std::isnan(t) ? 128 : (t > 0.5f ? 255 : 0);
        const float r = map.layer(kRoomLayer)(i, j);
        room.at<uint16_t>(i, j) = std::isnan(r) ? 0 : static_cast<uint16_t>(r + 1);
      }
    }
    EXO_RETURN_IF_ERROR(WriteImage(dir / (stem + "_elevation.tiff"), elevation, {}));
    EXO_RETURN_IF_ERROR(WriteImage(dir / (stem + "_traversable.png"), traversable, {}));
    EXO_RETURN_IF_ERROR(WriteImage(dir / (stem + "_room.png"), room, {}));
    const Json meta = {{"floor", floor},
                       {"floor_z_m", scene.FloorZ(floor)},
                       {"resolution_m", map.resolution_m()},
                       {"origin_xy_m", {map.origin_m().x(), map.origin_m().y()}},
                       {"size_x", nx},
                       {"size_y", ny},
                       {"layout",
                        "image row = x index i, column = y index j; cell (i, j) spans "
                        "[origin + i*res, origin + (i+1)*res) in x"},
                       {"step_height_m", options.step_height_m},
                       {"edge_radius_m", options.edge_radius_m}};
    EXO_RETURN_IF_ERROR(WriteText(dir / (stem + ".json"), meta.dump(1)));
  }
  Json rooms = Json::array();
  for (size_t r = 0; r < scene.rooms.size(); ++r) {
    const RoomSpec& room = scene.rooms[r];
    rooms.push_back({{"index", r},
                     {"name", room.name},
                     {"type", RoomTypeName(room.type)},
                     {"floor", room.floor},
                     {"floor_z_m", scene.FloorZ(room.floor)},
                     {"outline_xy",
                      {{room.min_xy.x(), room.min_xy.y()},
                       {room.max_xy.x(), room.min_xy.y()},
                       {room.max_xy.x(), room.max_xy.y()},
                       {room.min_xy.x(), room.max_xy.y()}}}});
  }
  return WriteText(dir / "rooms.json", rooms.dump(1));
}

}  // namespace

Status SimOptions::Validate() const {
  if (out_dir.empty()) return InvalidArgumentError("--out must name a folder");
  if (session < 0) return InvalidArgumentError("--session must be >= 0");
  if (!std::isfinite(duration_s) || duration_s < 0)
    return InvalidArgumentError("--duration must be >= 0");
  if (!std::isfinite(exposure_variation) || exposure_variation < 0 || exposure_variation >= 1) {
    return InvalidArgumentError("exposure variation must be in [0, 1)");
  }
  if (threads < 1 || threads > 64) return InvalidArgumentError("threads must be in 1..64");
  return gait.Validate();
}

StatusOr<SimResult> SimulateSequence(const SimOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_ASSIGN_OR_RETURN(const SceneSpec scene, LoadScene(options.scene));
  if (static_cast<size_t>(options.session) >= scene.routes.size()) {
    return InvalidArgumentError("scene '" + scene.name + "' has " +
                                std::to_string(scene.routes.size()) +
                                " routes; --session must be below that");
  }
  EXO_ASSIGN_OR_RETURN(const RigSpec rig, MakeRig(options.rig));
  EXO_ASSIGN_OR_RETURN(
      const GaitTrajectory gait,
      GaitTrajectory::Create(scene.routes[static_cast<size_t>(options.session)], options.gait));
  const double duration =
      options.duration_s > 0 ? std::min(options.duration_s, gait.duration_s()) : gait.duration_s();
  const fs::path out(options.out_dir);
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_empty(out, ec)) {
    return AlreadyExistsError("output folder '" + options.out_dir + "' exists and is not empty");
  }
  fs::create_directories(out / "groundtruth", ec);
  if (ec) return InvalidArgumentError("cannot create '" + options.out_dir + "': " + ec.message());
  auto progress = [&](double fraction, const std::string& what) {
    if (options.progress) options.progress(fraction, what);
  };

  const SceneGeometry geometry = BuildGeometry(scene);
  const Raycaster raycaster(geometry);

  // Cameras and their frame times.
  std::vector<std::unique_ptr<core::CameraModel>> models;
  std::vector<std::vector<double>> times(rig.cameras.size());
  std::vector<CameraJob> jobs;
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    const RigCamera& cam = rig.cameras[c];
    EXO_ASSIGN_OR_RETURN(auto model, core::CreateCameraModel(cam.intrinsics));
    models.push_back(std::move(model));
    fs::create_directories(out / cam.name / (cam.rgbd ? "color" : ""), ec);
    if (cam.rgbd) fs::create_directories(out / cam.name / "depth", ec);
    for (size_t i = 0;; ++i) {
      const double t = static_cast<double>(i) / cam.rate_hz;
      if (t > duration + 1e-9) break;
      times[c].push_back(t);
      jobs.push_back({c, i, t});
    }
  }

  // Render in parallel; every frame's noise is seeded by (seed, camera, frame).
  std::atomic<size_t> next{0}, done{0};
  std::mutex error_mutex;
  Status first_error;
  auto worker = [&] {
    RenderOptions render;
    render.threads = 1;
    for (size_t k = next++; k < jobs.size(); k = next++) {
      const CameraJob& job = jobs[k];
      const RigCamera& cam = rig.cameras[job.camera];
      const core::SE3 T_world_camera = gait.Evaluate(job.t_s).T_world_body * cam.T_body_sensor;
      render.exposure = 1.0 + options.exposure_variation * std::sin(2 * M_PI * job.t_s / 7.0);
      render.blur_T_world_camera.clear();
      if (options.motion_blur) {
        for (double dt : {-0.5 * kExposureTime_s, 0.0, 0.5 * kExposureTime_s}) {
          render.blur_T_world_camera.push_back(gait.Evaluate(job.t_s + dt).T_world_body *
                                               cam.T_body_sensor);
        }
      }
      RenderedView view = Render(raycaster, *models[job.camera], T_world_camera, render);
      std::mt19937_64 rng(FrameSeed(options.seed, job.camera, job.frame));
      Status status;
      if (cam.rgbd) {
        AddImageNoise(view.color, cam.image_noise_sigma, rng);
        const cv::Mat depth =
            ApplyDepthNoise(view.depth_m, cam.depth_noise, cam.depth_scale_m, rng);
        status = WriteImage(out / cam.name / "color" / FrameName(job.frame, "jpg"), view.color,
                            {cv::IMWRITE_JPEG_QUALITY, 92});
        if (status.ok()) {
          status = WriteImage(out / cam.name / "depth" / FrameName(job.frame, "png"), depth,
                              FramePngParams());
        }
      } else {
        cv::Mat grey = ToGrey(view.color);
        AddImageNoise(grey, cam.image_noise_sigma, rng);
        status = WriteImage(out / cam.name / FrameName(job.frame, "png"), grey, FramePngParams());
      }
      if (!status.ok()) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (first_error.ok()) first_error = status;
        next = jobs.size();
      }
      ++done;
    }
  };
  std::vector<std::thread> workers;
  for (int i = 0; i < options.threads; ++i) workers.emplace_back(worker);
  while (done < jobs.size() && first_error.ok()) {
    progress(0.9 * static_cast<double>(done) / std::max<size_t>(1, jobs.size()), "rendering");
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  for (std::thread& w : workers) w.join();
  EXO_RETURN_IF_ERROR(first_error);

  // Frame lists, per-sensor ground-truth poses, manifest.
  Json sensors = Json::array();
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    const RigCamera& cam = rig.cameras[c];
    std::string frames = "# t " + std::string(cam.rgbd ? "color depth" : "image") + "\n";
    core::Trajectory poses;
    char buffer[128];
    for (size_t i = 0; i < times[c].size(); ++i) {
      std::snprintf(buffer, sizeof(buffer), "%.6f", times[c][i]);
      frames += buffer;
      if (cam.rgbd) {
        frames += " " + cam.name + "/color/" + FrameName(i, "jpg") + " " + cam.name + "/depth/" +
                  FrameName(i, "png") + "\n";
      } else {
        frames += " " + cam.name + "/" + FrameName(i, "png") + "\n";
      }
      poses.push_back({times[c][i], gait.Evaluate(times[c][i]).T_world_body * cam.T_body_sensor});
    }
    EXO_RETURN_IF_ERROR(WriteText(out / cam.name / "frames.txt", frames));
    EXO_RETURN_IF_ERROR(core::WriteTumTrajectory(
        (out / "groundtruth" / ("T_world_" + cam.name + ".txt")).string(), poses));
    Json sensor = {{"name", cam.name},
                   {"kind", cam.rgbd ? "rgbd" : "camera"},
                   {"rate_hz", cam.rate_hz},
                   {"camera", core::IntrinsicsToJson(cam.intrinsics)},
                   {"T_body_sensor", core::PoseToJson(cam.T_body_sensor)},
                   {"frames", cam.name + "/frames.txt"}};
    if (cam.rgbd) {
      sensor["depth_factor"] = 1.0 / cam.depth_scale_m;
      // sigma(z) = a + b z^2 with a = 0 and b = subpixel / (focal * baseline).
      sensor["depth_noise"] = {{"sigma_a_m", 0.0}, {"sigma_b_per_m", cam.depth_noise.SigmaAt(1.0)}};
    }
    sensors.push_back(std::move(sensor));
  }

  progress(0.92, "imu");
  ImuSimOptions imu_options;
  imu_options.rate_hz = rig.imu_rate_hz;
  imu_options.noise = rig.imu_noise;
  imu_options.seed = options.seed;
  std::vector<core::ImuSample> imu = SimulateImu(gait, imu_options);
  while (!imu.empty() && imu.back().timestamp_s > duration + 1e-9) imu.pop_back();
  fs::create_directories(out / "imu0", ec);
  std::string imu_text = "# t gx gy gz ax ay az (rad/s, m/s^2, body = IMU frame)\n";
  core::Trajectory body;
  double path_length = 0.0;
  for (const core::ImuSample& s : imu) {
    char line[256];
    std::snprintf(line, sizeof(line), "%.6f %.9f %.9f %.9f %.9f %.9f %.9f\n", s.timestamp_s,
                  s.gyro_rad_s.x(), s.gyro_rad_s.y(), s.gyro_rad_s.z(), s.accel_m_s2.x(),
                  s.accel_m_s2.y(), s.accel_m_s2.z());
    imu_text += line;
    body.push_back({s.timestamp_s, gait.Evaluate(s.timestamp_s).T_world_body});
    if (body.size() > 1) {
      path_length += (body.back().T_world_body.translation() -
                      body[body.size() - 2].T_world_body.translation())
                         .norm();
    }
  }
  EXO_RETURN_IF_ERROR(WriteText(out / "imu0" / "imu.csv", imu_text));
  EXO_RETURN_IF_ERROR(core::WriteTumTrajectory((out / "groundtruth.txt").string(), body));
  const core::ImuNoise& n = rig.imu_noise;
  sensors.push_back({{"name", "imu0"},
                     {"kind", "imu"},
                     {"rate_hz", rig.imu_rate_hz},
                     {"noise",
                      {{"gyro_noise_density", n.gyro_noise_density},
                       {"gyro_random_walk", n.gyro_random_walk},
                       {"accel_noise_density", n.accel_noise_density},
                       {"accel_random_walk", n.accel_random_walk}}},
                     {"samples", "imu0/imu.csv"}});
  const Json manifest = {{"format", "exosense-sequence"},
                         {"version", 1},
                         {"sensors", sensors},
                         {"groundtruth", "groundtruth.txt"},
                         {"groundtruth_up", {0.0, 0.0, 1.0}}};  // The scene's world is z-up.
  EXO_RETURN_IF_ERROR(WriteText(out / "manifest.json", manifest.dump(1)));
  EXO_RETURN_IF_ERROR(WriteText(out / "scene.json", SceneToJson(scene)));

  // Room labels at the frame times of the first camera (RGB-D when the rig has one).
  size_t label_camera = 0;
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    if (rig.cameras[c].rgbd) {
      label_camera = c;
      break;
    }
  }
  std::string labels = "# t room_index room_type floor (room of the body; -1 none)\n";
  for (double t : times[label_camera]) {
    const Eigen::Vector3d p = gait.Evaluate(t).T_world_body.translation();
    const int floor = scene.FloorOf(p.z() - options.gait.sensor_height_m);
    const int room = scene.RoomAt(p.head<2>(), floor);
    char line[160];
    std::snprintf(
        line, sizeof(line), "%.6f %d %s %d\n", t, room,
        room >= 0 ? std::string(RoomTypeName(scene.rooms[static_cast<size_t>(room)].type)).c_str()
                  : "none",
        floor);
    labels += line;
  }
  EXO_RETURN_IF_ERROR(WriteText(out / "groundtruth" / "rooms_per_frame.txt", labels));

  progress(0.94, "ground truth");
  const int floors = FloorCount(scene);
  EXO_RETURN_IF_ERROR(
      WriteGroundTruthMaps(scene, geometry, options.ground_truth, out / "groundtruth", floors));
  if (options.point_cloud) {
    progress(0.97, "point cloud");
    EXO_RETURN_IF_ERROR(
        WritePly((out / "groundtruth" / "surfaces.ply").string(), SampleSurfacePoints(geometry)));
  }
  progress(1.0, "done");

  SimResult result;
  result.duration_s = duration;
  result.path_length_m = path_length;
  for (const auto& t : times) result.images += t.size();
  result.imu_samples = imu.size();
  result.floors = floors;
  return result;
}

}  // namespace exo::sim
