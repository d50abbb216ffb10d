// `exosense run`: the onboard loop, live (pipeline/live/live_loop.h), over a recording replayed
// at its timestamps, into a local store or streamed to the map server.
#include <signal.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <numeric>
#include <optional>
#include <thread>

#include "api/conversions.h"
#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/mapper_flags.h"
#include "clients/device/device_client.h"
#include "core/json_forms.h"
#include "core/trajectory.h"
#include "eval/terrain_render.h"
#include "pipeline/live/live_loop.h"
#include "pipeline/live/sensor_source.h"
#include "pipeline/place/relocaliser.h"
#include "pipeline/place/vocabulary.h"
#include "server/relocalisation_index.h"
#include "storage/map_store.h"

#include <opencv2/imgcodecs.hpp>

namespace exo::cli {
namespace {

namespace fs = std::filesystem;
using pipeline::live::LiveResult;
using pipeline::live::LiveStatus;
using pipeline::live::Quantile;
using pipeline::live::TerrainWindow;

std::atomic<bool> g_stop{false};
extern "C" void OnStopSignal(int) { g_stop.store(true); }

// Replaces `path` by `bytes` atomically (a reader sees the old file or the new one, never half).
Status ReplaceFile(const std::string& path, const std::string& bytes) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return InvalidArgumentError("cannot write '" + tmp + "'");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) return DataLossError("error writing '" + tmp + "'");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return DataLossError("cannot rename '" + tmp + "': " + ec.message());
  return Status::Ok();
}

// The pose stream: one TUM line per pose, flushed as written (a reader tails the file).
class PoseWriter {
 public:
  static StatusOr<std::unique_ptr<PoseWriter>> Open(const std::string& path) {
    std::FILE* file = std::fopen(path.c_str(), "w");
    if (file == nullptr) return InvalidArgumentError("cannot write '" + path + "'");
    std::fputs(core::kTumHeader, file);
    std::fflush(file);
    return std::unique_ptr<PoseWriter>(new PoseWriter(file));
  }
  ~PoseWriter() { std::fclose(file_); }
  void Write(double t, const core::SE3& T_world_body) {
    const std::string line = core::FormatTumPose({t, T_world_body});
    std::fwrite(line.data(), 1, line.size(), file_);
    std::fflush(file_);
  }

 private:
  explicit PoseWriter(std::FILE* file) : file_(file) {}
  std::FILE* file_;
};

// The terrain window stream (README "The live loop"): DIR/window.png (traversability, one RGBA
// pixel per cell, row 0 the cells of largest y (the body's left), columns along x (ahead),
// unknown cells transparent: eval::RenderGridOverlayPng) and
// DIR/window.json (its time, pose and geometry), each replaced atomically at every refresh, and
// DIR/windows.csv with one line per refresh.
class WindowWriter {
 public:
  static StatusOr<std::unique_ptr<WindowWriter>> Open(const std::string& dir) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    auto writer = std::unique_ptr<WindowWriter>(new WindowWriter(dir));
    writer->log_.open(dir + "/windows.csv", std::ios::trunc);
    if (ec || !writer->log_) {
      return InvalidArgumentError("--terrain-out: cannot write into '" + dir + "'");
    }
    writer->log_ << "t_s,age_ms,known_cells,traversable_cells\n";
    return writer;
  }
  void Write(const TerrainWindow& window) {
    const core::GridMap::Layer& t = window.grid.layer(pipeline::terrain::kTraversability);
    size_t known = 0, traversable = 0;
    for (int i = 0; i < t.size(); ++i) {
      const float v = t.data()[i];
      if (std::isnan(v)) continue;
      ++known;
      if (v >= 0.5f) ++traversable;
    }
    StatusOr<std::string> png =
        eval::RenderGridOverlayPng(window.grid, pipeline::terrain::kTraversability,
                                   eval::TerrainColouring::kTraversability, 0.0, 1.0);
    const double age_ms =
        1e3 *
        std::chrono::duration<double>(pipeline::live::Clock::now() - window.frame_arrival).count();
    nlohmann::json meta = {{"t_s", window.timestamp_s},
                           {"T_world_body", core::PoseToJson(window.T_world_body)},
                           {"frame", "body, gravity-aligned (x ahead, z up)"},
                           {"resolution_m", window.grid.resolution_m()},
                           {"size", {window.grid.size_x(), window.grid.size_y()}},
                           {"origin_m", {window.grid.origin_m().x(), window.grid.origin_m().y()}},
                           {"known_cells", known},
                           {"traversable_cells", traversable}};
    if (png.ok() && ReplaceFile(dir_ + "/window.png", *png).ok()) {
      (void)ReplaceFile(dir_ + "/window.json", meta.dump());
    }
    log_ << window.timestamp_s << "," << age_ms << "," << known << "," << traversable << "\n";
  }

 private:
  explicit WindowWriter(std::string dir) : dir_(std::move(dir)) {}
  std::string dir_;
  std::ofstream log_;
};

std::string StatusLine(const LiveStatus& s) {
  char line[320];
  std::snprintf(line, sizeof(line),
                "run %6.1f s sensor / %6.1f s wall (%.2fx) | sets %zu | dropped %zu, depth %zu | "
                "keyframes %zu (+%zu deferred) | queued cam %zu depth %zu kf %zu sink %zu | "
                "window %.1f Hz | chunks %zu | fixes %zu",
                s.sensor_time_s, s.wall_s, s.wall_s > 0 ? s.sensor_time_s / s.wall_s : 0.0,
                s.frame_sets, s.frames_dropped, s.depth_dropped, s.keyframes, s.keyframes_deferred,
                s.camera_queued, s.depth_queued, s.keyframes_queued, s.sink_pending, s.window_hz,
                s.chunks_sent, s.fixes_accepted);
  return line;
}

nlohmann::json StatusJson(const LiveStatus& s) {
  return {{"sensor_time_s", s.sensor_time_s},
          {"wall_s", s.wall_s},
          {"frame_sets", s.frame_sets},
          {"frames_dropped", s.frames_dropped},
          {"depth_dropped", s.depth_dropped},
          {"keyframes", s.keyframes},
          {"keyframes_deferred", s.keyframes_deferred},
          {"chunks_sent", s.chunks_sent},
          {"camera_queued", s.camera_queued},
          {"depth_queued", s.depth_queued},
          {"keyframes_queued", s.keyframes_queued},
          {"sink_pending", s.sink_pending},
          {"window_hz", s.window_hz},
          {"fixes_accepted", s.fixes_accepted}};
}

double Ms(double seconds) { return std::isnan(seconds) ? seconds : 1e3 * seconds; }

nlohmann::json SummaryJson(const LiveResult& r, double rate) {
  nlohmann::json streams = nlohmann::json::array();
  size_t dropped = 0;
  for (const pipeline::live::StreamCounts& s : r.streams) {
    streams.push_back({{"name", s.name},
                       {"delivered", s.delivered},
                       {"used", s.used},
                       {"dropped", s.dropped},
                       {"late", s.late},
                       {"error", s.error}});
    dropped += s.dropped + s.late;
  }
  const double window_mean_period =
      r.window_period_s.empty()
          ? NAN
          : std::accumulate(r.window_period_s.begin(), r.window_period_s.end(), 0.0) /
                static_cast<double>(r.window_period_s.size());
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  return {{"session_id", r.map.session_id},
          {"version_id", r.map.version_id},
          {"rate", rate == 0.0 ? nlohmann::json("max") : nlohmann::json(rate)},
          {"stopped", r.stopped},
          {"frames", r.map.frames},
          {"frames_without_pose", r.map.frames_without_pose},
          {"frame_sets", r.frame_sets},
          {"degraded_frame_sets", r.degraded},
          {"odometry",
           {{"window_solves", r.window_solves},
            {"tracked_ahead", r.tracked_ahead},
            {"track_s", r.track_s},
            {"estimate_s", r.estimate_s}}},
          {"keyframes", r.map.keyframe_frames.size()},
          {"keyframe_frames", r.map.keyframe_frames},
          {"keyframes_deferred", r.keyframes_deferred},
          {"chunks_sent", r.chunks_sent},
          {"rooms", r.map.rooms},
          {"loops",
           {{"candidates", r.map.loops.candidates},
            {"accepted", r.map.loops.accepted},
            {"rejected", r.map.loops.rejected}}},
          {"streams", streams},
          {"frames_dropped", dropped},
          {"depth_dropped", r.depth_dropped},
          {"queue_high",
           {{"camera", r.camera_queue_high},
            {"depth", r.depth_queue_high},
            {"keyframes", r.keyframe_queue_high}}},
          {"pose_latency_ms",
           {{"p50", Ms(Quantile(r.pose_latency_s, 0.5))},
            {"p90", Ms(Quantile(r.pose_latency_s, 0.9))},
            {"p99", Ms(Quantile(r.pose_latency_s, 0.99))},
            {"max", Ms(Quantile(r.pose_latency_s, 1.0))}}},
          {"window",
           {{"refreshes", r.window_age_s.size()},
            {"hz", std::isnan(window_mean_period) ? 0.0 : 1.0 / window_mean_period},
            {"period_p99_ms", Ms(Quantile(r.window_period_s, 0.99))},
            {"age_p50_ms", Ms(Quantile(r.window_age_s, 0.5))},
            {"age_p99_ms", Ms(Quantile(r.window_age_s, 0.99))}}},
          {"terrain",
           {{"depth_frames", r.map.terrain.frames}, {"measurements", r.map.terrain.measurements}}},
          {"wall_s", r.wall_s},
          {"cpu_s", r.cpu_s},
          {"cpu_percent_of_cores", r.wall_s > 0 ? 100.0 * r.cpu_s / r.wall_s / cores : 0.0},
          // A recording's decoding is the replay's work, not the loop's (a camera driver hands over
          // raw frames): the CPU without it.
          {"source_decode_cpu_s", r.source_decode_cpu_s},
          {"cpu_percent_of_cores_without_decoding",
           r.wall_s > 0 ? 100.0 * (r.cpu_s - r.source_decode_cpu_s) / r.wall_s / cores : 0.0},
          {"sequence_s", r.sequence_s},
          {"realtime_factor", r.wall_s > 0 ? r.sequence_s / r.wall_s : 0.0},
          {"warnings", r.map.warnings}};
}

// Localisation against a local store's map: its latest version, loaded once at the start.
StatusOr<pipeline::live::RelocaliseFn> LocalRelocaliser(
    storage::MapStore* store, const std::string& map_name,
    std::shared_ptr<std::unique_ptr<pipeline::place::Relocaliser>>* keep) {
  EXO_ASSIGN_OR_RETURN(storage::MapSummary map, store->FindMap(map_name));
  EXO_ASSIGN_OR_RETURN(pipeline::place::Vocabulary vocabulary,
                       pipeline::place::Vocabulary::Load(pipeline::place::DefaultVocabularyPath()));
  EXO_ASSIGN_OR_RETURN(
      std::unique_ptr<pipeline::place::Relocaliser> relocaliser,
      server::LoadRelocaliser(
          store, map.id, std::nullopt,
          std::make_shared<const pipeline::place::Vocabulary>(std::move(vocabulary)), {}));
  auto shared =
      std::make_shared<std::unique_ptr<pipeline::place::Relocaliser>>(std::move(relocaliser));
  *keep = shared;
  return pipeline::live::RelocaliseFn(
      [shared](const core::RgbdFrame& frame,
               const core::SE3& T_body_camera) -> StatusOr<std::optional<core::SE3>> {
        pipeline::place::RelocalisationQuery query;
        query.color = &frame.color;
        query.depth = &frame.depth;
        query.depth_scale_m = frame.depth_scale_m;
        query.intrinsics = frame.intrinsics;
        EXO_ASSIGN_OR_RETURN(pipeline::place::RelocalisationResult r, (*shared)->Localise(query));
        if (!r.localised) return std::optional<core::SE3>();
        return std::optional<core::SE3>(r.T_world_camera * T_body_camera.Inverse());
      });
}

// Localisation through the server, on a connection of its own (never behind a chunk upload):
// the frame as a device sends it, colour JPEG and 16-bit depth PNG.
StatusOr<pipeline::live::RelocaliseFn> RemoteRelocaliser(client::DeviceClientOptions options,
                                                         const std::string& map_name) {
  options.max_attempts = 1;  // A late answer is worth less than the next query.
  options.timeout_s = 2.0;
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<client::DeviceClient> created,
                       client::DeviceClient::Create(options));
  std::shared_ptr<client::DeviceClient> client = std::move(created);
  EXO_ASSIGN_OR_RETURN(api::v1::MapList maps, client->ListMaps());
  int64_t map_id = 0;
  for (const api::v1::MapSummary& m : maps.maps()) {
    if (m.name() == map_name) map_id = m.id();
  }
  if (map_id == 0) {
    return NotFoundError("--localize: the server has no map '" + map_name +
                         "' this token may use to localise against");
  }
  return pipeline::live::RelocaliseFn(
      [client, map_id](const core::RgbdFrame& frame,
                       const core::SE3& T_body_camera) -> StatusOr<std::optional<core::SE3>> {
        std::vector<uint8_t> jpeg, png;
        if (!cv::imencode(".jpg", frame.color, jpeg, {cv::IMWRITE_JPEG_QUALITY, 90}) ||
            !cv::imencode(".png", frame.depth, png)) {
          return InternalError("cannot encode the query frame");
        }
        api::v1::RelocaliseRequest request;
        request.set_color(std::string(jpeg.begin(), jpeg.end()));
        request.set_depth(std::string(png.begin(), png.end()));
        request.set_depth_scale_m(frame.depth_scale_m);
        *request.mutable_intrinsics() = api::ToProto(frame.intrinsics);
        EXO_ASSIGN_OR_RETURN(api::v1::RelocaliseResult answer, client->Relocalise(map_id, request));
        if (!answer.localised()) return std::optional<core::SE3>();
        // No T_body_camera was sent: the body the server answers for is the camera.
        EXO_ASSIGN_OR_RETURN(core::SE3 T_map_camera, api::FromProto(answer.t_world_body()));
        return std::optional<core::SE3>(T_map_camera * T_body_camera.Inverse());
      });
}

// `exosense run` as its steps: flags, the recording, the sink, localisation, the outputs, the
// walk, the summary. Each step returns a Status; InvalidArgument is a usage error (exit 2).
class RunCommand {
 public:
  RunCommand(std::ostream& out, std::ostream& err) : out_(out), err_(err) {}

  int Main(const std::vector<std::string>& args) {
    bool help = false;
    Status s = ParseFlags(args, &help);
    if (s.ok() && !help) s = Execute();
    if (s.ok()) return 0;
    err_ << "exosense run: " << s.message() << "\n";
    return s.code() == StatusCode::kInvalidArgument ? 2 : 1;
  }

 private:
  Status ParseFlags(const std::vector<std::string>& args, bool* help);
  Status Execute() {
    EXO_RETURN_IF_ERROR(OpenRecording());
    EXO_RETURN_IF_ERROR(OpenSink());
    if (localize_) EXO_RETURN_IF_ERROR(SetUpLocalisation());
    EXO_RETURN_IF_ERROR(OpenOutputs());
    EXO_ASSIGN_OR_RETURN(LiveResult result, Walk());
    return Report(result);
  }
  Status OpenRecording();
  Status OpenSink();
  Status SetUpLocalisation();
  Status OpenOutputs();
  StatusOr<LiveResult> Walk();
  Status Report(const LiveResult& result);

  std::ostream& out_;
  std::ostream& err_;
  // Flags.
  std::string dataset_, db_, server_, token_, queue_, map_name_, pose_out_, terrain_out_,
      status_json_, localize_db_, map_pose_out_, fixes_out_;
  bool json_ = false, quiet_ = false, localize_ = false;
  pipeline::live::LiveLoopOptions options_;
  pipeline::live::ReplayOptions replay_;
  std::unique_ptr<MapperFlags> mapper_;
  // What the steps open, in order.
  std::optional<pipeline::Sequence> sequence_;
  std::unique_ptr<storage::MapStore> store_;
  client::DeviceClientOptions client_options_;
  std::unique_ptr<client::DeviceClient> client_;
  std::unique_ptr<core::MapSink> http_sink_;
  core::MapSink* sink_ = nullptr;
  std::unique_ptr<storage::MapStore> localize_store_;
  std::shared_ptr<std::unique_ptr<pipeline::place::Relocaliser>> relocaliser_;
  std::unique_ptr<PoseWriter> poses_, map_poses_;
  std::unique_ptr<WindowWriter> windows_;
};

Status RunCommand::ParseFlags(const std::vector<std::string>& args, bool* help) {
  std::string rate = "1", cameras, device = "exosense-run";
  FlagSet flags(
      "run",
      "The onboard loop, live: replays a recording at its timestamps (each stream on its own\n"
      "thread, as drivers deliver frames) through odometry, the terrain window around the body,\n"
      "keyframes and the store or server, as the unit runs while the patient walks. Stages\n"
      "that fall behind drop frames by rule and count them (README, 'The live loop').");
  flags.AddString("dataset", &dataset_, "recording to replay", true);
  flags.AddString("rate", &rate,
                  "replay speed: 1 (real time), 2, any factor > 0, or max (as fast as the loop "
                  "takes them: nothing dropped, the same map as `exosense map`)");
  flags.AddString("db", &db_, "local map store to write the session into");
  flags.AddString("server", &server_, "or: map server URL to stream the session to");
  flags.AddString("token", &token_, "device token for --server (default: $EXOSENSE_TOKEN)");
  flags.AddString("queue", &queue_,
                  "with --server: offline queue directory for chunks while the server is away "
                  "(default: DATASET-named folder under the system's temp dir)");
  flags.AddString("map", &map_name_, "map (home) name; created when missing", true);
  flags.AddString("device", &device, "device name recorded with the session");
  flags.AddString("cameras", &cameras, "odometry: camera streams to track, a,b,... (default all)");
  mapper_ = std::make_unique<MapperFlags>(&flags, &options_.mapper);
  flags.AddString("pose-out", &pose_out_, "pose stream: TUM file, one line per pose, flushed");
  flags.AddString("terrain-out", &terrain_out_,
                  "terrain window stream: DIR/window.png + window.json replaced at each refresh, "
                  "DIR/windows.csv one line per refresh");
  flags.AddDouble("window", &options_.window_m, "side of the terrain window around the body [m]");
  flags.AddDouble("stride", &options_.traversability.stride_m, "patient's stride s* [m]");
  flags.AddDouble("step", &options_.traversability.step_height_m, "patient's step height h* [m]");
  flags.AddBool("localize", &localize_,
                "localisation mode while walking: relocalise every keyframe (and degraded "
                "frames) against the home's map as it was at the start (--server's, or "
                "--localize-db's, default --db's), asynchronously, fusing accepted fixes");
  flags.AddString("localize-db", &localize_db_, "with --localize: the store to localise against");
  flags.AddString("map-pose-out", &map_pose_out_,
                  "with --localize: the pose stream in the map's frame (TUM), once localised");
  flags.AddString("fixes", &fixes_out_, "with --localize: the accepted fixes' body poses (TUM)");
  flags.AddString("status-json", &status_json_, "the latest status as JSON, replaced every second");
  flags.AddBool("json", &json_, "print the final summary as JSON");
  flags.AddBool("quiet", &quiet_, "no status line on stderr");
  if (Status s = flags.Parse(args); !s.ok()) return InvalidArgumentError(s.message());
  if (flags.help_requested()) {
    out_ << flags.Usage();
    *help = true;
    return Status::Ok();
  }
  if (rate == "max") {
    replay_.rate = 0.0;
  } else {
    char* end = nullptr;
    replay_.rate = std::strtod(rate.c_str(), &end);
    if (end == rate.c_str() || *end != '\0' || !(replay_.rate > 0.0) ||
        !std::isfinite(replay_.rate)) {
      return InvalidArgumentError("--rate must be a factor > 0 or max, got '" + rate + "'");
    }
  }
  if (db_.empty() == server_.empty()) {
    return InvalidArgumentError("give exactly one of --db (local store) and --server");
  }
  if (!queue_.empty() && server_.empty()) return InvalidArgumentError("--queue needs --server");
  if (!localize_ && (!localize_db_.empty() || !map_pose_out_.empty() || !fixes_out_.empty())) {
    return InvalidArgumentError("--localize-db, --map-pose-out and --fixes need --localize");
  }
  EXO_RETURN_IF_ERROR(mapper_->Resolve(dataset_, false));
  options_.mapper.device = device;
  for (size_t start = 0; !cameras.empty() && start <= cameras.size();) {
    const size_t comma = std::min(cameras.find(',', start), cameras.size());
    options_.odometry.cameras.push_back(cameras.substr(start, comma - start));
    start = comma + 1;
  }
  if (Status s = options_.Validate(); !s.ok()) return InvalidArgumentError(s.message());
  return Status::Ok();
}

Status RunCommand::OpenRecording() {
  StatusOr<pipeline::Sequence> sequence = mapper_->OpenDataset(dataset_);
  if (!sequence.ok()) return DataLossError(sequence.status().message());
  sequence_ = *std::move(sequence);
  for (const std::string& warning : sequence_->warnings) err_ << "warning: " << warning << "\n";
  // With an IMU the odometry's world is gravity-aligned (z up): keyframe turns are headings.
  if (options_.odometry.use_imu && sequence_->FindFirst(pipeline::SensorKind::kImu) != nullptr) {
    mapper_->UseGravityAlignedOdometry();
  }
  return Status::Ok();
}

Status RunCommand::OpenSink() {
  if (!db_.empty()) {
    StatusOr<std::unique_ptr<storage::MapStore>> opened = storage::OpenSqliteMapStore(db_);
    if (!opened.ok()) return DataLossError(opened.status().message());
    store_ = *std::move(opened);
    sink_ = store_.get();
    return Status::Ok();
  }
  client_options_.server = server_;
  client_options_.token = token_;
  if (token_.empty() && std::getenv("EXOSENSE_TOKEN") != nullptr) {
    client_options_.token = std::getenv("EXOSENSE_TOKEN");
  }
  // A chunk waits on disk rather than hold the sink for long: a few quick attempts.
  client_options_.max_attempts = 3;
  client_options_.timeout_s = 10.0;
  StatusOr<std::unique_ptr<client::DeviceClient>> created =
      client::DeviceClient::Create(client_options_);
  if (!created.ok()) return InvalidArgumentError(created.status().message());
  client_ = *std::move(created);
  if (queue_.empty()) {
    queue_ = (fs::temp_directory_path() /
              ("exosense-run-queue-" + fs::path(sequence_->root).filename().string()))
                 .string();
  }
  http_sink_ = std::make_unique<client::HttpMapSink>(client_.get(), queue_);
  options_.mapper.commit_graph_edges = false;  // The upload takes poses and rooms.
  sink_ = http_sink_.get();
  return Status::Ok();
}

Status RunCommand::SetUpLocalisation() {
  StatusOr<pipeline::live::RelocaliseFn> fn = InvalidArgumentError("");
  if (localize_db_.empty() && !server_.empty()) {
    fn = RemoteRelocaliser(client_options_, map_name_);
  } else {
    storage::MapStore* from = store_.get();
    if (!localize_db_.empty()) {
      StatusOr<std::unique_ptr<storage::MapStore>> opened =
          storage::OpenSqliteMapStore(localize_db_);
      if (!opened.ok()) return DataLossError("--localize-db: " + opened.status().message());
      localize_store_ = *std::move(opened);
      from = localize_store_.get();
    }
    fn = LocalRelocaliser(from, map_name_, &relocaliser_);
  }
  if (!fn.ok()) return Status(fn.status().code(), "--localize: " + fn.status().message());
  options_.relocalise = *std::move(fn);
  return Status::Ok();
}

Status RunCommand::OpenOutputs() {
  auto open = [](const std::string& flag, const std::string& path,
                 std::unique_ptr<PoseWriter>* writer) -> Status {
    if (path.empty()) return Status::Ok();
    StatusOr<std::unique_ptr<PoseWriter>> opened = PoseWriter::Open(path);
    if (!opened.ok()) return InvalidArgumentError(flag + ": " + opened.status().message());
    *writer = *std::move(opened);
    return Status::Ok();
  };
  EXO_RETURN_IF_ERROR(open("--pose-out", pose_out_, &poses_));
  EXO_RETURN_IF_ERROR(open("--map-pose-out", map_pose_out_, &map_poses_));
  if (poses_) {
    options_.on_pose = [this](double t, const pipeline::EstimatorState& state) {
      poses_->Write(t, state.T_world_body);
    };
  }
  if (map_poses_) {
    options_.on_map_pose = [this](double t, const core::SE3& T_map_body) {
      map_poses_->Write(t, T_map_body);
    };
  }
  if (!terrain_out_.empty()) {
    EXO_ASSIGN_OR_RETURN(windows_, WindowWriter::Open(terrain_out_));
    options_.on_window = [this](const TerrainWindow& window) { windows_->Write(window); };
  }
  options_.on_status = [this](const LiveStatus& status) {
    if (!quiet_) err_ << StatusLine(status) << "\n";
    if (!status_json_.empty()) (void)ReplaceFile(status_json_, StatusJson(status).dump());
  };
  return Status::Ok();
}

StatusOr<LiveResult> RunCommand::Walk() {
  StatusOr<std::unique_ptr<pipeline::live::SensorSource>> source =
      pipeline::live::CreateReplaySource(*sequence_, replay_);
  if (!source.ok()) return InvalidArgumentError(source.status().message());
  // SIGINT/SIGTERM end the walk: what arrived so far is committed.
  g_stop.store(false);
  options_.stop = &g_stop;
  struct sigaction action {
  }, old_int{}, old_term{};
  action.sa_handler = OnStopSignal;
  sigaction(SIGINT, &action, &old_int);
  sigaction(SIGTERM, &action, &old_term);
  StatusOr<LiveResult> result = pipeline::live::RunLive(**source, map_name_, options_, sink_);
  sigaction(SIGINT, &old_int, nullptr);
  sigaction(SIGTERM, &old_term, nullptr);
  if (!result.ok()) return DataLossError(result.status().message());
  return result;
}

Status RunCommand::Report(const LiveResult& result) {
  nlohmann::json summary = SummaryJson(result, replay_.rate);
  summary["map"] = map_name_;
  if (store_) {
    summary["db"] = db_;
    if (StatusOr<storage::MapSummary> m = store_->FindMap(map_name_); m.ok()) {
      summary["map_id"] = m->id;
    }
  } else {
    summary["server"] = server_;
    summary["retries"] = client_->retries();
  }
  if (localize_) {
    const pipeline::live::LocalisationCounts& l = result.localisation;
    summary["localisation"] = {{"queries", l.queries},
                               {"replaced", l.replaced},
                               {"errors", l.errors},
                               {"fixes_offered", l.offered},
                               {"fixes_accepted", l.accepted},
                               {"map_poses", l.map_poses.size()},
                               {"round_trip_ms",
                                {{"p50", Ms(Quantile(l.round_trip_s, 0.5))},
                                 {"p99", Ms(Quantile(l.round_trip_s, 0.99))}}}};
    if (!fixes_out_.empty()) {
      if (Status s = core::WriteTumTrajectory(fixes_out_, l.fixes); !s.ok()) {
        return DataLossError("--fixes: " + s.message());
      }
    }
  }
  if (json_) {
    out_ << summary.dump(2) << "\n";
    return Status::Ok();
  }
  for (const std::string& warning : result.map.warnings) err_ << "warning: " << warning << "\n";
  out_ << "ran " << FormatFixed(result.sequence_s, 1) << " s of sensor data in "
       << FormatFixed(result.wall_s, 1) << " s (" << summary["frame_sets"] << " frame sets, "
       << summary["frames_dropped"] << " frames dropped): " << summary["keyframes"]
       << " keyframes, " << result.map.rooms << " rooms -> session " << result.map.session_id
       << ", version " << result.map.version_id << "; pose latency p50 "
       << FormatFixed(summary["pose_latency_ms"]["p50"].get<double>(), 1) << " ms, p99 "
       << FormatFixed(summary["pose_latency_ms"]["p99"].get<double>(), 1) << " ms\n";
  return Status::Ok();
}

}  // namespace

int RunRunCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  return RunCommand(out, err).Main(args);
}

}  // namespace exo::cli
