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

namespace {

// What every step of a simulation reads.
struct SimRun {
  const SimOptions& options;
  const SceneSpec& scene;
  const RigSpec& rig;
  const GaitTrajectory& gait;
  const fs::path out;
  const double duration_s;
  void Progress(double fraction, const std::string& what) const {
    if (options.progress) options.progress(fraction, what);
  }
};

// Each camera's frame times over the walk, and the folders its images go to.
std::vector<std::vector<double>> PlanFrames(const SimRun& run) {
  std::vector<std::vector<double>> times(run.rig.cameras.size());
  std::error_code ec;
  for (size_t c = 0; c < run.rig.cameras.size(); ++c) {
    const RigCamera& cam = run.rig.cameras[c];
    fs::create_directories(run.out / cam.name / (cam.rgbd ? "color" : ""), ec);
    if (cam.rgbd) fs::create_directories(run.out / cam.name / "depth", ec);
    for (size_t i = 0;; ++i) {
      const double t = static_cast<double>(i) / cam.rate_hz;
      if (t > run.duration_s + 1e-9) break;
      times[c].push_back(t);
    }
  }
  return times;
}

// Renders and writes one frame: its noise is seeded by (seed, camera, frame).
Status RenderFrame(const SimRun& run, const Raycaster& raycaster, const core::CameraModel& model,
                   const CameraJob& job) {
  const RigCamera& cam = run.rig.cameras[job.camera];
  const core::SE3 T_world_camera = run.gait.Evaluate(job.t_s).T_world_body * cam.T_body_sensor;
  RenderOptions render;
  render.threads = 1;
  render.exposure = 1.0 + run.options.exposure_variation * std::sin(2 * M_PI * job.t_s / 7.0);
  if (run.options.motion_blur) {
    for (double dt : {-0.5 * kExposureTime_s, 0.0, 0.5 * kExposureTime_s}) {
      render.blur_T_world_camera.push_back(run.gait.Evaluate(job.t_s + dt).T_world_body *
                                           cam.T_body_sensor);
    }
  }
  RenderedView view = Render(raycaster, model, T_world_camera, render);
  std::mt19937_64 rng(FrameSeed(run.options.seed, job.camera, job.frame));
  if (!cam.rgbd) {
    cv::Mat grey = ToGrey(view.color);
    AddImageNoise(grey, cam.image_noise_sigma, rng);
    return WriteImage(run.out / cam.name / FrameName(job.frame, "png"), grey, FramePngParams());
  }
  AddImageNoise(view.color, cam.image_noise_sigma, rng);
  const cv::Mat depth = ApplyDepthNoise(view.depth_m, cam.depth_noise, cam.depth_scale_m, rng);
  EXO_RETURN_IF_ERROR(WriteImage(run.out / cam.name / "color" / FrameName(job.frame, "jpg"),
                                 view.color, {cv::IMWRITE_JPEG_QUALITY, 92}));
  return WriteImage(run.out / cam.name / "depth" / FrameName(job.frame, "png"), depth,
                    FramePngParams());
}

// Every camera's frames, on options.threads threads; the first error stops the rest.
Status RenderFrames(const SimRun& run, const Raycaster& raycaster,
                    const std::vector<std::vector<double>>& times) {
  std::vector<std::unique_ptr<core::CameraModel>> models;
  std::vector<CameraJob> jobs;
  for (size_t c = 0; c < run.rig.cameras.size(); ++c) {
    EXO_ASSIGN_OR_RETURN(auto model, core::CreateCameraModel(run.rig.cameras[c].intrinsics));
    models.push_back(std::move(model));
    for (size_t i = 0; i < times[c].size(); ++i) jobs.push_back({c, i, times[c][i]});
  }
  std::atomic<size_t> next{0}, done{0};
  std::mutex error_mutex;
  Status first_error;
  auto worker = [&] {
    for (size_t k = next++; k < jobs.size(); k = next++) {
      const Status status = RenderFrame(run, raycaster, *models[jobs[k].camera], jobs[k]);
      if (!status.ok()) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (first_error.ok()) first_error = status;
        next = jobs.size();
      }
      ++done;
    }
  };
  std::vector<std::thread> workers;
  for (int i = 0; i < run.options.threads; ++i) workers.emplace_back(worker);
  while (done < jobs.size() && first_error.ok()) {
    run.Progress(0.9 * static_cast<double>(done) / std::max<size_t>(1, jobs.size()), "rendering");
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  for (std::thread& w : workers) w.join();
  return first_error;
}

// Each camera's frame list and ground-truth poses; their manifest entries.
StatusOr<Json> WriteCameraStreams(const SimRun& run,
                                  const std::vector<std::vector<double>>& times) {
  Json sensors = Json::array();
  for (size_t c = 0; c < run.rig.cameras.size(); ++c) {
    const RigCamera& cam = run.rig.cameras[c];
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
      poses.push_back(
          {times[c][i], run.gait.Evaluate(times[c][i]).T_world_body * cam.T_body_sensor});
    }
    EXO_RETURN_IF_ERROR(WriteText(run.out / cam.name / "frames.txt", frames));
    EXO_RETURN_IF_ERROR(core::WriteTumTrajectory(
        (run.out / "groundtruth" / ("T_world_" + cam.name + ".txt")).string(), poses));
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
  return sensors;
}

struct ImuWritten {
  size_t samples = 0;
  double path_length_m = 0.0;
  Json sensor;  // Its manifest entry.
};

// The IMU's samples and the body's ground truth at their times.
StatusOr<ImuWritten> WriteImu(const SimRun& run) {
  ImuSimOptions imu_options;
  imu_options.rate_hz = run.rig.imu_rate_hz;
  imu_options.noise = run.rig.imu_noise;
  imu_options.seed = run.options.seed;
  std::vector<core::ImuSample> imu = SimulateImu(run.gait, imu_options);
  while (!imu.empty() && imu.back().timestamp_s > run.duration_s + 1e-9) imu.pop_back();
  std::error_code ec;
  fs::create_directories(run.out / "imu0", ec);
  std::string imu_text = "# t gx gy gz ax ay az (rad/s, m/s^2, body = IMU frame)\n";
  core::Trajectory body;
  ImuWritten written;
  for (const core::ImuSample& s : imu) {
    char line[256];
    std::snprintf(line, sizeof(line), "%.6f %.9f %.9f %.9f %.9f %.9f %.9f\n", s.timestamp_s,
                  s.gyro_rad_s.x(), s.gyro_rad_s.y(), s.gyro_rad_s.z(), s.accel_m_s2.x(),
                  s.accel_m_s2.y(), s.accel_m_s2.z());
    imu_text += line;
    body.push_back({s.timestamp_s, run.gait.Evaluate(s.timestamp_s).T_world_body});
    if (body.size() > 1) {
      written.path_length_m += (body.back().T_world_body.translation() -
                                body[body.size() - 2].T_world_body.translation())
                                   .norm();
    }
  }
  EXO_RETURN_IF_ERROR(WriteText(run.out / "imu0" / "imu.csv", imu_text));
  EXO_RETURN_IF_ERROR(core::WriteTumTrajectory((run.out / "groundtruth.txt").string(), body));
  const core::ImuNoise& n = run.rig.imu_noise;
  written.samples = imu.size();
  written.sensor = {{"name", "imu0"},
                    {"kind", "imu"},
                    {"rate_hz", run.rig.imu_rate_hz},
                    {"noise",
                     {{"gyro_noise_density", n.gyro_noise_density},
                      {"gyro_random_walk", n.gyro_random_walk},
                      {"accel_noise_density", n.accel_noise_density},
                      {"accel_random_walk", n.accel_random_walk}}},
                    {"samples", "imu0/imu.csv"}};
  return written;
}

// Room labels at the frame times of the first camera (RGB-D when the rig has one).
Status WriteRoomLabels(const SimRun& run, const std::vector<std::vector<double>>& times) {
  size_t label_camera = 0;
  for (size_t c = 0; c < run.rig.cameras.size(); ++c) {
    if (run.rig.cameras[c].rgbd) {
      label_camera = c;
      break;
    }
  }
  std::string labels = "# t room_index room_type floor (room of the body; -1 none)\n";
  for (double t : times[label_camera]) {
    const Eigen::Vector3d p = run.gait.Evaluate(t).T_world_body.translation();
    const int floor = run.scene.FloorOf(p.z() - run.options.gait.sensor_height_m);
    const int room = run.scene.RoomAt(p.head<2>(), floor);
    char line[160];
    std::snprintf(
        line, sizeof(line), "%.6f %d %s %d\n", t, room,
        room >= 0
            ? std::string(RoomTypeName(run.scene.rooms[static_cast<size_t>(room)].type)).c_str()
            : "none",
        floor);
    labels += line;
  }
  return WriteText(run.out / "groundtruth" / "rooms_per_frame.txt", labels);
}

}  // namespace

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
  const fs::path out(options.out_dir);
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_empty(out, ec)) {
    return AlreadyExistsError("output folder '" + options.out_dir + "' exists and is not empty");
  }
  fs::create_directories(out / "groundtruth", ec);
  if (ec) return InvalidArgumentError("cannot create '" + options.out_dir + "': " + ec.message());
  const SimRun run{
      options,
      scene,
      rig,
      gait,
      out,
      options.duration_s > 0 ? std::min(options.duration_s, gait.duration_s()) : gait.duration_s()};

  const SceneGeometry geometry = BuildGeometry(scene);
  const Raycaster raycaster(geometry);
  const std::vector<std::vector<double>> times = PlanFrames(run);
  EXO_RETURN_IF_ERROR(RenderFrames(run, raycaster, times));
  EXO_ASSIGN_OR_RETURN(Json sensors, WriteCameraStreams(run, times));
  run.Progress(0.92, "imu");
  EXO_ASSIGN_OR_RETURN(ImuWritten imu, WriteImu(run));
  sensors.push_back(std::move(imu.sensor));
  const Json manifest = {{"format", "exosense-sequence"},
                         {"version", 1},
                         {"sensors", sensors},
                         {"groundtruth", "groundtruth.txt"},
                         {"groundtruth_up", {0.0, 0.0, 1.0}}};  // The scene's world is z-up.
  EXO_RETURN_IF_ERROR(WriteText(out / "manifest.json", manifest.dump(1)));
  EXO_RETURN_IF_ERROR(WriteText(out / "scene.json", SceneToJson(scene)));
  EXO_RETURN_IF_ERROR(WriteRoomLabels(run, times));

  run.Progress(0.94, "ground truth");
  const int floors = FloorCount(scene);
  EXO_RETURN_IF_ERROR(
      WriteGroundTruthMaps(scene, geometry, options.ground_truth, out / "groundtruth", floors));
  if (options.point_cloud) {
    run.Progress(0.97, "point cloud");
    EXO_RETURN_IF_ERROR(
        WritePly((out / "groundtruth" / "surfaces.ply").string(), SampleSurfacePoints(geometry)));
  }
  run.Progress(1.0, "done");

  SimResult result;
  result.duration_s = run.duration_s;
  result.path_length_m = imu.path_length_m;
  for (const auto& t : times) result.images += t.size();
  result.imu_samples = imu.samples;
  result.floors = floors;
  return result;
}

}  // namespace exo::sim
