// `exosense relocalize` and `exosense localize`: a dataset's RGB-D frames against a stored map
// version. relocalize answers "where am I?" for each frame on its own (the camera pose in the map
// frame, TUM order, or why it was not localised); localize runs localisation mode over the whole
// sequence (pipeline/place/localiser.h: fixes gated by the odometry, odometry between them) and
// writes the fused body trajectory. With the dataset's ground truth both report each fix's error,
// in the map's frame aligned to the truth's (truth_alignment.h).

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <ostream>
#include <sstream>

#include "api/conversions.h"
#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/progress.h"
#include "clients/cli/store_access.h"
#include "clients/cli/truth_alignment.h"
#include "clients/device/device_client.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/odometry/odometry.h"
#include "pipeline/place/localiser.h"
#include "pipeline/place/relocaliser.h"
#include "pipeline/place/vocabulary.h"
#include "pipeline/rooms/room_labeler.h"
#include "server/relocalisation_index.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

using pipeline::place::RelocalisationResult;

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

double AngleDeg(const Eigen::Quaterniond& q) { return core::RotationAngle(q) * 180.0 / M_PI; }

// Flags both commands take.
struct MapQueryFlags {
  std::string db, map_name, dataset, frames, version = "latest", vocabulary = "default",
                                             rgbd_sensor, intrinsics, room_labeller, server, token;
  double depth_factor = 5000.0;
  int every = 1;
  int send_depth = 1;  // With --server: the depth is sent at 1/send_depth of its resolution.
  int candidates = 5;
  bool json = false, quiet = false;
  pipeline::place::RelocaliserOptions options;

  void Add(FlagSet* flags) {
    flags->AddString("db", &db, "map store file (or --server)");
    flags->AddString("server", &server,
                     "ask a map server instead of a local store, e.g. http://127.0.0.1:8080, "
                     "through the device client (the frames' image files are sent as they are)");
    flags->AddString("token", &token, "with --server: a device token (default: $EXOSENSE_TOKEN)");
    flags->AddInt("send-depth", &send_depth,
                  "with --server: send the depth at 1/1, 1/2 or 1/4 of its resolution (every "
                  "n-th pixel, as a 16-bit PNG: a quarter of the bytes at 2)");
    flags->AddString("map", &map_name, "map name", true);
    flags->AddString("dataset", &dataset, "dataset folder (TUM, EuRoC or exosense layout)", true);
    flags->AddString("frames", &frames, "frames A:B of the RGB-D stream (A: = to the end)");
    flags->AddInt("every", &every, "relocalise every n-th frame of the range");
    flags->AddString("version", &version, "version id, or 'latest'");
    flags->AddString("vocabulary", &vocabulary, "vocabulary file, or 'default' (shipped)");
    flags->AddString("rgbd-sensor", &rgbd_sensor, "RGB-D stream to query (default: the first)");
    flags->AddString("intrinsics", &intrinsics,
                     "TUM layout: colour intrinsics fx,fy,cx,cy[,width,height] instead of the "
                     "folder's camera-intrinsics.txt");
    flags->AddDouble("depth-factor", &depth_factor,
                     "TUM layout: depth units per metre (5000 TUM, 1000 7-Scenes)");
    flags->AddInt("candidates", &candidates, "places verified per query");
    flags->AddInt("min-inliers", &options.min_inliers, "PnP inliers of an accepted fix");
    flags->AddString("room-labeller", &room_labeller,
                     "label each query's image (a prototypes file or onnx:MODEL.onnx,CLASSES.json) "
                     "and verify only keyframes of rooms with that label (hierarchical place "
                     "recognition); a query the labeller rejects searches every room");
    flags->AddBool("json", &json, "print the result as JSON");
    flags->AddBool("quiet", &quiet, "no progress on stderr");
  }
};

struct MapQuery {
  // With --server: the device client, the map's id on the server and the version asked for.
  std::unique_ptr<client::DeviceClient> client;
  int64_t remote_map_id = 0;
  int64_t remote_version_id = 0;  // 0 = latest.
  int send_depth = 1;             // The depth is sent at 1/send_depth of its resolution.
  std::unique_ptr<storage::MapStore> store;
  std::unique_ptr<pipeline::place::Relocaliser> relocaliser;
  std::shared_ptr<const pipeline::rooms::RoomLabeler> room_labeler;  // Null: every room.
  server::RelocalisationIndexStats index;
  pipeline::Sequence sequence;
  const pipeline::SensorStream* stream = nullptr;
  size_t first = 0, end = 0;
  // Where the map's frame lies in the dataset's ground truth (truth_alignment.h): from the map's
  // keyframes with --db, from the accepted fixes with --server; else why no score applies.
  std::optional<TruthAlignment> truth;
  std::string unscored;
};

int OpenDataset(const std::string& prefix, const MapQueryFlags& f,
                const pipeline::SequenceOptions& sequence_options, MapQuery* q, std::ostream& err);

// --server: the device client and the id of map `f.map_name` among the token's homes.
Status OpenRemoteMap(const MapQueryFlags& f, std::optional<int64_t> version_id, MapQuery* q) {
  client::DeviceClientOptions options;
  options.server = f.server;
  options.token = f.token;
  if (options.token.empty() && std::getenv("EXOSENSE_TOKEN") != nullptr) {
    options.token = std::getenv("EXOSENSE_TOKEN");
  }
  EXO_ASSIGN_OR_RETURN(q->client, client::DeviceClient::Create(options));
  EXO_ASSIGN_OR_RETURN(api::v1::MapList maps, q->client->ListMaps());
  for (const api::v1::MapSummary& m : maps.maps()) {
    if (m.name() == f.map_name) q->remote_map_id = m.id();
  }
  if (q->remote_map_id == 0) {
    return NotFoundError("the server has no map '" + f.map_name + "' this token may use");
  }
  q->remote_version_id = version_id.value_or(0);
  return Status::Ok();
}

// Relocalises frame i through the server: the frame's own image files, as a device sends them.
StatusOr<RelocalisationResult> RelocaliseRemote(const MapQuery& q, size_t i,
                                                const core::RgbdFrame& frame) {
  auto read = [](const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  const pipeline::FrameRecord& record = q.stream->frames[i];
  api::v1::RelocaliseRequest request;
  request.set_version_id(q.remote_version_id);
  request.set_color(read(record.image_path));
  if (q.send_depth > 1 && !frame.depth.empty()) {
    cv::Mat small;
    cv::resize(frame.depth, small, frame.depth.size() / q.send_depth, 0, 0, cv::INTER_NEAREST);
    std::vector<uint8_t> png;
    if (!cv::imencode(".png", small, png)) return InternalError("cannot encode the depth as PNG");
    request.set_depth(std::string(png.begin(), png.end()));
  } else if (!record.depth_path.empty()) {
    request.set_depth(read(record.depth_path));
  }
  request.set_depth_scale_m(frame.depth_scale_m);
  *request.mutable_intrinsics() = api::ToProto(frame.intrinsics);
  EXO_ASSIGN_OR_RETURN(api::v1::RelocaliseResult answer,
                       q.client->Relocalise(q.remote_map_id, request));
  RelocalisationResult r;
  r.localised = answer.localised();
  r.reason = answer.reason();
  r.inliers = answer.inliers();
  if (r.localised) {
    // No T_body_camera was sent: the body the server answers for is the camera.
    EXO_ASSIGN_OR_RETURN(r.T_world_camera, api::FromProto(answer.t_world_body()));
  }
  r.extract_ms = answer.decode_ms();
  r.verify_ms = answer.localise_ms();
  return r;
}

// Opens the store, the map's relocaliser and the dataset. Returns 0, or the exit code after
// printing the error.
int OpenMapQuery(const std::string& command, MapQueryFlags& f, std::ostream& err, MapQuery* q) {
  const std::string prefix = "exosense " + command + ": ";
  if (Status s = ParseFrameRange(f.frames, &q->first, &q->end); !s.ok()) {
    err << prefix << s.message() << "\n";
    return 2;
  }
  f.options.candidates = static_cast<size_t>(std::max(f.candidates, 0));
  StatusOr<std::optional<int64_t>> version_id = ParseId("version", f.version, "latest");
  if (!version_id.ok()) {
    err << prefix << version_id.status().message() << "\n";
    return 2;
  }
  if (Status s = f.options.Validate(); !s.ok() || f.every < 1 || !(f.depth_factor > 0.0)) {
    err << prefix << (s.ok() ? "--every must be >= 1 and --depth-factor > 0" : s.message()) << "\n";
    return 2;
  }
  pipeline::SequenceOptions sequence_options;
  sequence_options.tum_depth_scale_m = 1.0 / f.depth_factor;
  if (!f.intrinsics.empty()) {
    StatusOr<core::CameraIntrinsics> intrinsics = ParseIntrinsics(f.intrinsics);
    if (!intrinsics.ok()) {
      err << prefix << intrinsics.status().message() << "\n";
      return 2;
    }
    sequence_options.tum_intrinsics = *intrinsics;
  }

  if (f.db.empty() == f.server.empty()) {
    err << prefix << "give a local store (--db) or a map server (--server), not both\n";
    return 2;
  }
  if (f.send_depth != 1 && (f.server.empty() || (f.send_depth != 2 && f.send_depth != 4))) {
    err << prefix << "--send-depth is 1, 2 or 4, and only with --server\n";
    return 2;
  }
  q->send_depth = f.send_depth;
  if (!f.server.empty()) {
    if (!f.room_labeller.empty()) {
      err << prefix << "--room-labeller works on a local store only\n";
      return 2;
    }
    if (Status s = OpenRemoteMap(f, *version_id, q); !s.ok()) {
      err << prefix << s.message() << "\n";
      return s.code() == StatusCode::kInvalidArgument ? 2 : 1;
    }
    return OpenDataset(prefix, f, sequence_options, q, err);
  }
  if (!f.room_labeller.empty()) {
    StatusOr<std::shared_ptr<const pipeline::rooms::RoomLabeler>> labeler =
        LoadRoomLabeler(f.room_labeller);
    if (!labeler.ok()) {
      err << prefix << "--room-labeller: " << labeler.status().message() << "\n";
      return 2;
    }
    q->room_labeler = *std::move(labeler);
  }
  StatusOr<pipeline::place::Vocabulary> vocabulary = pipeline::place::Vocabulary::Load(
      f.vocabulary == "default" ? pipeline::place::DefaultVocabularyPath() : f.vocabulary);
  if (!vocabulary.ok()) {
    err << prefix << "--vocabulary: " << vocabulary.status().message() << "\n";
    return 1;
  }
  StatusOr<StoreMap> opened = OpenMapForReading(f.db, f.map_name);
  if (!opened.ok()) {
    err << prefix << opened.status().message() << "\n";
    return 1;
  }
  q->store = std::move(opened->store);
  const storage::MapSummary* map = &opened->map;
  StatusOr<std::unique_ptr<pipeline::place::Relocaliser>> relocaliser = server::LoadRelocaliser(
      q->store.get(), map->id, *version_id,
      std::make_shared<const pipeline::place::Vocabulary>(*std::move(vocabulary)), f.options,
      &q->index);
  if (!relocaliser.ok()) {
    err << prefix << relocaliser.status().message() << "\n";
    return 1;
  }
  q->relocaliser = std::move(*relocaliser);
  if (q->index.indexed == 0) {
    err << prefix << "map '" << f.map_name << "' version " << q->index.version_id
        << " has no keyframe features (mapped with --vocabulary none?)\n";
    return 1;
  }
  if (int code = OpenDataset(prefix, f, sequence_options, q, err); code != 0) return code;
  if (!q->sequence.groundtruth.empty()) {
    StatusOr<TruthAlignment> truth =
        AlignMapToTruth(q->store.get(), map->id, q->index.version_id, q->sequence);
    if (truth.ok()) {
      q->truth = *std::move(truth);
    } else {
      q->unscored = truth.status().message();
    }
  }
  return 0;
}

int OpenDataset(const std::string& prefix, const MapQueryFlags& f,
                const pipeline::SequenceOptions& sequence_options, MapQuery* q, std::ostream& err) {
  StatusOr<pipeline::Sequence> sequence = pipeline::OpenSequence(f.dataset, sequence_options);
  if (!sequence.ok()) {
    err << prefix << sequence.status().message() << "\n";
    return 1;
  }
  q->sequence = std::move(*sequence);
  q->stream = f.rgbd_sensor.empty() ? q->sequence.FindFirst(pipeline::SensorKind::kRgbd)
                                    : q->sequence.Find(f.rgbd_sensor);
  if (q->stream == nullptr || q->stream->sensor.kind != pipeline::SensorKind::kRgbd ||
      q->stream->frames.empty()) {
    err << prefix << f.dataset << ": no RGB-D stream"
        << (f.rgbd_sensor.empty() ? "" : " named '" + f.rgbd_sensor + "'") << " with frames\n";
    return 1;
  }
  q->end = q->end == 0 ? q->stream->frames.size() : std::min(q->end, q->stream->frames.size());
  if (q->first >= q->end) {
    err << prefix << "--frames selects none of the stream's " << q->stream->frames.size()
        << " frames\n";
    return 2;
  }
  return 0;
}

// Relocalises frame i; *frame receives the decoded frame.
StatusOr<RelocalisationResult> Relocalise(const MapQuery& q, size_t i, core::RgbdFrame* frame,
                                          double* ms) {
  EXO_ASSIGN_OR_RETURN(*frame, pipeline::LoadRgbdFrame(*q.stream, i));
  if (q.client) {
    const auto t0 = std::chrono::steady_clock::now();
    StatusOr<RelocalisationResult> r = RelocaliseRemote(q, i, *frame);
    *ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return r;
  }
  pipeline::place::RelocalisationQuery query;
  query.color = &frame->color;
  query.depth = &frame->depth;
  query.depth_scale_m = frame->depth_scale_m;
  query.intrinsics = frame->intrinsics;
  const auto t0 = std::chrono::steady_clock::now();
  if (q.room_labeler) {
    EXO_ASSIGN_OR_RETURN(pipeline::rooms::RoomLabelResult label,
                         q.room_labeler->LabelImage(frame->color));
    if (!label.rejected) query.room = pipeline::rooms::TopLabel(label.labels);
  }
  StatusOr<RelocalisationResult> r = q.relocaliser->Localise(query);
  *ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

// The ground-truth pose of `sensor` (T_body_sensor; identity = the body) at t in the truth's
// frame, when known.
std::optional<core::SE3> GroundTruth(const pipeline::Sequence& sequence, double t,
                                     const core::SE3& T_body_sensor) {
  if (sequence.groundtruth.empty()) return std::nullopt;
  StatusOr<core::SE3> body = core::InterpolatePose(sequence.groundtruth, t);
  if (!body.ok()) return std::nullopt;
  return *body * T_body_sensor;
}

// Over --server the map's keyframes are not at hand: the truth alignment comes from the accepted
// fixes themselves (robustly), when there are 3 or more.
void AlignByFixes(const std::vector<std::pair<core::SE3, core::SE3>>& fix_and_truth, MapQuery* q) {
  if (q->truth || !q->client || q->sequence.groundtruth.empty()) return;
  StatusOr<TruthAlignment> truth = FitFixesToTruth(fix_and_truth);
  if (truth.ok()) {
    q->truth = *std::move(truth);
  } else {
    q->unscored = "fewer than 3 fixes to align the map's frame to the ground truth by";
  }
}

// The summary's account of the score's frame: the alignment, or why there is no score.
void AddScoreBasis(const MapQuery& q, nlohmann::json* summary) {
  if (q.truth) {
    (*summary)["truth_alignment"] = q.truth->ToJson();
  } else if (!q.sequence.groundtruth.empty()) {
    (*summary)["score"] = "none: " + q.unscored;
  }
}

}  // namespace

int RunRelocalizeCommand(const std::vector<std::string>& args, std::ostream& out,
                         std::ostream& err) {
  MapQueryFlags f;
  FlagSet flags(
      "relocalize",
      "Relocalises each frame of a dataset's RGB-D stream (colour + depth) against a stored map\n"
      "version: bag-of-words candidates, descriptor matches with the keyframes' stored 3D\n"
      "points, PnP RANSAC and refinement, acceptance gates. Prints per frame the camera pose in\n"
      "the map frame (t tx ty tz qx qy qz qw) or the reason it was not localised, with timing;\n"
      "with the dataset's ground truth, each fix's error in the map's frame aligned to the\n"
      "truth's: by the map's keyframes against their recordings' ground truth (--db, when those\n"
      "folders are at hand), or by the accepted fixes themselves (--server); else no score.\n"
      "Exit codes: 0 ok (whether or not frames localised), 1 a file or map could not be read,\n"
      "2 bad flags.");
  f.Add(&flags);
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense relocalize: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  MapQuery q;
  if (int code = OpenMapQuery("relocalize", f, err, &q); code != 0) return code;

  const auto progress =
      f.quiet ? std::function<void(size_t, size_t)>() : ProgressPrinter(err, "relocalize");
  nlohmann::json per_frame = nlohmann::json::array();
  std::vector<std::string> lines;  // Per frame, without the error and the time.
  std::vector<double> total_ms;
  // The fixes with the ground truth at their time (truth frame), and their frames' index.
  std::vector<std::pair<core::SE3, core::SE3>> fix_and_truth;
  std::vector<size_t> fix_entry;
  size_t queried = 0, localised = 0;
  for (size_t i = q.first; i < q.end; i += static_cast<size_t>(f.every)) {
    if (progress) progress(i - q.first + 1, q.end - q.first);
    core::RgbdFrame frame;
    double ms = 0.0;
    StatusOr<RelocalisationResult> r = Relocalise(q, i, &frame, &ms);
    if (!r.ok()) {
      err << "exosense relocalize: frame " << i << ": " << r.status().message() << "\n";
      return 1;
    }
    ++queried;
    total_ms.push_back(ms);
    nlohmann::json entry = {{"frame", i},
                            {"t", frame.timestamp_s},
                            {"localised", r->localised},
                            {"ms", ms},
                            {"matches", r->matches},
                            {"inliers", r->inliers},
                            {"features", r->query_features},
                            {"extract_ms", r->extract_ms},
                            {"search_ms", r->search_ms},
                            {"verify_ms", r->verify_ms}};
    std::ostringstream text;
    text << std::fixed << std::setprecision(6) << frame.timestamp_s << " frame " << i;
    if (r->localised) {
      ++localised;
      const core::SE3& T = r->T_world_camera;
      const Eigen::Quaterniond& qr = T.rotation();
      entry["pose"] = {frame.timestamp_s,
                       T.translation().x(),
                       T.translation().y(),
                       T.translation().z(),
                       qr.x(),
                       qr.y(),
                       qr.z(),
                       qr.w()};
      entry["keyframe"] = {{"session", r->keyframe.session_id}, {"seq", r->keyframe.seq}};
      entry["reprojection_rms_px"] = r->reprojection_rms_px;
      text << std::setprecision(4) << " " << T.translation().x() << " " << T.translation().y()
           << " " << T.translation().z() << " " << qr.x() << " " << qr.y() << " " << qr.z() << " "
           << qr.w() << " inliers " << r->inliers;
      if (std::optional<core::SE3> gt =
              GroundTruth(q.sequence, frame.timestamp_s, q.stream->sensor.T_body_sensor)) {
        fix_and_truth.emplace_back(T, *gt);
        fix_entry.push_back(per_frame.size());
      }
    } else {
      entry["reason"] = r->reason;
      text << " not localised: " << r->reason;
    }
    lines.push_back(text.str());
    per_frame.push_back(std::move(entry));
  }
  // Scores, in the map's frame aligned to the truth's.
  AlignByFixes(fix_and_truth, &q);
  size_t within = 0, wrong = 0;
  std::vector<double> position_errors;
  std::vector<std::string> error_text(per_frame.size());
  for (size_t k = 0; q.truth && k < fix_and_truth.size(); ++k) {
    const core::SE3 d =
        (q.truth->T_map_truth * fix_and_truth[k].second).Inverse() * fix_and_truth[k].first;
    const double e_t = d.translation().norm();
    const double e_r = AngleDeg(d.rotation());
    within += e_t <= 0.05 && e_r <= 3.0;
    wrong += e_t > 0.25 || e_r > 5.0;
    position_errors.push_back(e_t);
    nlohmann::json& entry = per_frame[fix_entry[k]];
    entry["error_m"] = e_t;
    entry["error_deg"] = e_r;
    std::ostringstream text;
    text << std::fixed << std::setprecision(3) << " error " << e_t << " m " << e_r << " deg";
    error_text[fix_entry[k]] = text.str();
  }
  std::ostringstream text;
  text << std::fixed << std::setprecision(1);
  for (size_t k = 0; k < lines.size(); ++k) {
    text << lines[k] << error_text[k] << " (" << total_ms[k] << " ms)\n";
  }
  nlohmann::json summary = {{"map", f.map_name},
                            {"version", q.index.version_id},
                            {"keyframes_indexed", q.index.indexed},
                            {"index_load_ms", q.index.load_ms},
                            {"queried", queried},
                            {"localised", localised},
                            {"median_ms", Median(total_ms)}};
  if (q.truth && !fix_and_truth.empty()) {
    summary["within_5cm_3deg"] = within;
    summary["wrong_over_25cm_5deg"] = wrong;
    summary["median_error_m"] = Median(position_errors);
  }
  AddScoreBasis(q, &summary);
  if (f.json) {
    out << nlohmann::json{{"summary", summary}, {"frames", per_frame}}.dump(1) << "\n";
  } else {
    out << text.str() << "summary: " << summary.dump() << "\n";
  }
  return 0;
}

int RunLocalizeCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  MapQueryFlags f;
  std::string output, fixes_output, poses = "odometry";
  double mapped_radius_m = 1.0;
  pipeline::place::LocaliserOptions localiser_options;
  FlagSet flags(
      "localize",
      "Localisation mode over a whole sequence against a stored map version: every --every-th\n"
      "RGB-D frame is relocalised, fixes are accepted when they agree with the odometry (the\n"
      "first needs a second that agrees with it), and between fixes the odometry carries the\n"
      "pose. Writes the fused body trajectory (TUM) for the frames after the first correction.\n"
      "With ground truth (aligned to the map's frame as relocalize aligns it): accepted fixes\n"
      "per metre walked in mapped areas (--db only)\n"
      "(within --mapped-radius of a map keyframe), wrong accepted fixes (> 0.25 m or 5 deg), and\n"
      "the fused trajectory's error.");
  f.Add(&flags);
  flags.AddString("out", &output, "fused trajectory file to write (TUM)", true);
  flags.AddString("fixes", &fixes_output, "also write the accepted fixes' body poses here (TUM)");
  flags.AddString(
      "poses", &poses,
      "odometry: the visual-inertial odometry run on the dataset; groundtruth; or a TUM "
      "file of body poses (e.g. OpenVINS output)");
  flags.AddDouble("mapped-radius", &mapped_radius_m,
                  "a place is mapped within this distance of a map keyframe [m]");
  flags.AddDouble("tolerance", &localiser_options.tolerance_m,
                  "a fix agrees with the odometry within this [m] plus 5% of the distance walked");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense localize: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (Status s = localiser_options.Validate(); !s.ok() || !(mapped_radius_m > 0.0)) {
    err << "exosense localize: " << (s.ok() ? "--mapped-radius must be > 0" : s.message()) << "\n";
    return 2;
  }
  MapQuery q;
  if (int code = OpenMapQuery("localize", f, err, &q); code != 0) return code;

  core::Trajectory odometry;
  if (poses == "groundtruth") {
    odometry = q.sequence.groundtruth;
  } else if (poses == "odometry") {
    pipeline::OdometryOptions options;
    if (!f.quiet) options.progress = ProgressPrinter(err, "odometry");
    StatusOr<pipeline::OdometryResult> estimated = pipeline::RunOdometry(q.sequence, options);
    if (!estimated.ok()) {
      err << "exosense localize: odometry: " << estimated.status().message() << "\n";
      return 1;
    }
    odometry = std::move(estimated->trajectory);
  } else {
    StatusOr<core::Trajectory> external = core::ReadTumTrajectory(poses);
    if (!external.ok()) {
      err << "exosense localize: --poses: " << external.status().message() << "\n";
      return 1;
    }
    odometry = *std::move(external);
  }
  if (odometry.empty()) {
    err << "exosense localize: --poses " << poses << " gives no poses\n";
    return 1;
  }

  // The map keyframes' positions (with --db; over --server they are not at hand).
  std::vector<Eigen::Vector3d> map_positions;
  for (size_t k = 0; q.relocaliser && k < q.relocaliser->size(); ++k) {
    map_positions.push_back(q.relocaliser->keyframe(k).T_world_camera.translation());
  }
  auto mapped = [&](const Eigen::Vector3d& p) {
    return std::any_of(map_positions.begin(), map_positions.end(),
                       [&](const Eigen::Vector3d& m) { return (m - p).norm() <= mapped_radius_m; });
  };

  const core::SE3 T_sensor_body = q.stream->sensor.T_body_sensor.Inverse();
  pipeline::place::Localiser localiser(localiser_options);
  const auto progress =
      f.quiet ? std::function<void(size_t, size_t)>() : ProgressPrinter(err, "localize");
  // Per frame: the truth (its own frame) and, when there was one, the accepted fix and the fused
  // pose; scored once the map's frame is aligned to the truth's.
  struct Step {
    std::optional<core::SE3> gt;
    std::optional<core::SE3> fix;
    std::optional<core::SE3> fused;
  };
  std::vector<Step> steps;
  core::Trajectory fused, accepted_fixes;
  size_t frames = 0, offered = 0, accepted = 0, rejected_by_odometry = 0;
  std::vector<double> ms_all;
  std::map<std::string, size_t> reasons;
  for (size_t i = q.first; i < q.end; i += static_cast<size_t>(f.every)) {
    if (progress) progress(i - q.first + 1, q.end - q.first);
    const double t = q.stream->frames[i].timestamp_s;
    StatusOr<core::SE3> T_odom_body = core::InterpolatePose(odometry, t);
    if (!T_odom_body.ok()) continue;  // Outside the odometry's span.
    core::RgbdFrame frame;
    double ms = 0.0;
    StatusOr<RelocalisationResult> r = Relocalise(q, i, &frame, &ms);
    if (!r.ok()) {
      err << "exosense localize: frame " << i << ": " << r.status().message() << "\n";
      return 1;
    }
    ++frames;
    ms_all.push_back(ms);
    std::optional<core::SE3> fix;
    if (r->localised) {
      fix = r->T_world_camera * T_sensor_body;
      ++offered;
    } else {
      reasons[r->reason.substr(0, r->reason.find(" ("))]++;
    }
    const pipeline::place::LocaliserUpdate u = localiser.Step(*T_odom_body, fix);
    if (u.fix_offered && !u.fix_accepted && u.rejection.rfind("disagrees", 0) == 0) {
      ++rejected_by_odometry;
    }
    Step step{GroundTruth(q.sequence, t, core::SE3()), std::nullopt, std::nullopt};
    if (u.fix_accepted) {
      ++accepted;
      accepted_fixes.push_back({t, *fix});
      step.fix = fix;
    }
    if (u.localised) {
      fused.push_back({t, u.T_world_body});
      step.fused = u.T_world_body;
    }
    steps.push_back(step);
  }
  std::vector<std::pair<core::SE3, core::SE3>> fix_and_truth;
  for (const Step& step : steps) {
    if (step.fix && step.gt) fix_and_truth.emplace_back(*step.fix, *step.gt);
  }
  AlignByFixes(fix_and_truth, &q);
  size_t wrong = 0, accepted_in_mapped = 0;
  double walked_m = 0.0, walked_mapped_m = 0.0;
  std::optional<Eigen::Vector3d> last_gt;
  std::vector<double> fused_errors, fix_errors;
  for (const Step& step : steps) {
    if (!q.truth || !step.gt) continue;
    const core::SE3 gt = q.truth->T_map_truth * *step.gt;  // In the map's frame.
    const bool in_mapped = mapped(gt.translation());
    if (last_gt) {
      const double walked = (gt.translation() - *last_gt).norm();
      walked_m += walked;
      if (in_mapped) walked_mapped_m += walked;
    }
    last_gt = gt.translation();
    if (step.fix) {
      accepted_in_mapped += in_mapped ? 1 : 0;
      const core::SE3 d = gt.Inverse() * *step.fix;
      fix_errors.push_back(d.translation().norm());
      wrong += d.translation().norm() > 0.25 || AngleDeg(d.rotation()) > 5.0;
    }
    if (step.fused) fused_errors.push_back((gt.translation() - step.fused->translation()).norm());
  }
  if (Status s = core::WriteTumTrajectory(output, fused); !s.ok()) {
    err << "exosense localize: " << s.message() << "\n";
    return 1;
  }
  if (!fixes_output.empty()) {
    if (Status s = core::WriteTumTrajectory(fixes_output, accepted_fixes); !s.ok()) {
      err << "exosense localize: --fixes: " << s.message() << "\n";
      return 1;
    }
  }
  nlohmann::json summary = {{"map", f.map_name},
                            {"version", q.index.version_id},
                            {"keyframes_indexed", q.index.indexed},
                            {"frames", frames},
                            {"localised_frames", fused.size()},
                            {"fixes_offered", offered},
                            {"fixes_accepted", accepted},
                            {"fixes_rejected_by_odometry", rejected_by_odometry},
                            {"not_localised_reasons", reasons},
                            {"median_ms", Median(ms_all)},
                            {"out", output}};
  if (!fixes_output.empty()) summary["fixes"] = fixes_output;
  if (!fused_errors.empty() || walked_m > 0.0) {
    double sq = 0.0;
    for (double e : fused_errors) sq += e * e;
    summary["walked_m"] = walked_m;
    if (!map_positions.empty()) {
      summary["walked_mapped_m"] = walked_mapped_m;
      summary["accepted_in_mapped"] = accepted_in_mapped;
      summary["metres_per_accepted_fix_mapped"] =
          accepted_in_mapped > 0 ? walked_mapped_m / static_cast<double>(accepted_in_mapped) : -1.0;
    }
    summary["wrong_accepted_fixes"] = wrong;
    summary["median_fix_error_m"] = Median(fix_errors);
    summary["fused_rmse_m"] =
        fused_errors.empty() ? -1.0 : std::sqrt(sq / static_cast<double>(fused_errors.size()));
  }
  AddScoreBasis(q, &summary);
  out << (f.json ? summary.dump(2) : summary.dump()) << "\n";
  return 0;
}

}  // namespace exo::cli
