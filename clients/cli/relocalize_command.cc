// `exosense relocalize`: relocalises every frame of a dataset's RGB-D stream against a stored map
// version and prints, per frame, the camera pose in the map frame (TUM order) or why it was not
// localised, with timing; when the dataset has ground truth, each fix's error and a summary
// (fixes within 5 cm / 3 degrees, wrong fixes over 0.25 m / 5 degrees).

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <ostream>
#include <sstream>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/progress.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/place/relocaliser.h"
#include "pipeline/place/vocabulary.h"
#include "server/relocalisation_index.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

double AngleDeg(const Eigen::Quaterniond& q) {
  return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w())) * 180.0 / M_PI;
}

}  // namespace

int RunRelocalizeCommand(const std::vector<std::string>& args, std::ostream& out,
                         std::ostream& err) {
  std::string db, map_name, dataset, frames, version = "latest", vocabulary_path = "default",
                                             rgbd_sensor;
  double depth_factor = 5000.0;
  std::string intrinsics_flag;
  int every = 1;
  bool json = false, quiet = false;
  pipeline::place::RelocaliserOptions options;
  int candidates = static_cast<int>(options.candidates);
  FlagSet flags(
      "relocalize",
      "Relocalises each frame of a dataset's RGB-D stream (colour + depth) against a stored map\n"
      "version: bag-of-words candidates, descriptor matches with the keyframes' stored 3D\n"
      "points, PnP RANSAC and refinement, acceptance gates. Prints per frame the camera pose in\n"
      "the map frame (t tx ty tz qx qy qz qw) or the reason it was not localised, with timing;\n"
      "with the dataset's ground truth (same world frame as the map), each fix's error.\n"
      "Exit codes: 0 ok (whether or not frames localised), 1 a file or map could not be read,\n"
      "2 bad flags.");
  flags.AddString("db", &db, "map store file", true);
  flags.AddString("map", &map_name, "map name", true);
  flags.AddString("dataset", &dataset, "dataset folder (TUM, EuRoC or exosense layout)", true);
  flags.AddString("frames", &frames, "frames A:B of the RGB-D stream (A: = to the end)");
  flags.AddInt("every", &every, "query every n-th frame of the range");
  flags.AddString("version", &version, "version id, or 'latest'");
  flags.AddString("vocabulary", &vocabulary_path, "vocabulary file, or 'default' (shipped)");
  flags.AddString("rgbd-sensor", &rgbd_sensor, "RGB-D stream to query (default: the first)");
  flags.AddString("intrinsics", &intrinsics_flag,
                  "TUM layout: colour intrinsics fx,fy,cx,cy[,width,height] instead of the "
                  "folder's camera-intrinsics.txt (7-Scenes: that file holds the depth camera's "
                  "585; its colour camera is nearer 525)");
  flags.AddDouble("depth-factor", &depth_factor,
                  "TUM layout: depth units per metre (5000 TUM, 1000 7-Scenes)");
  flags.AddInt("candidates", &candidates, "places verified per query");
  flags.AddInt("min-inliers", &options.min_inliers, "PnP inliers of an accepted fix");
  flags.AddBool("json", &json, "print the result as JSON");
  flags.AddBool("quiet", &quiet, "no progress on stderr");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense relocalize: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  size_t first = 0, end = 0;
  if (Status s = ParseFrameRange(frames, &first, &end); !s.ok()) {
    err << "exosense relocalize: " << s.message() << "\n";
    return 2;
  }
  options.candidates = static_cast<size_t>(std::max(candidates, 0));
  std::optional<int64_t> version_id;
  if (version != "latest") {
    try {
      version_id = std::stoll(version);
    } catch (const std::exception&) {
      err << "exosense relocalize: --version must be a number or 'latest'\n";
      return 2;
    }
  }
  if (Status s = options.Validate(); !s.ok() || every < 1 || !(depth_factor > 0.0)) {
    err << "exosense relocalize: "
        << (s.ok() ? "--every must be >= 1 and --depth-factor > 0" : s.message()) << "\n";
    return 2;
  }

  StatusOr<pipeline::place::Vocabulary> vocabulary = pipeline::place::Vocabulary::Load(
      vocabulary_path == "default" ? pipeline::place::DefaultVocabularyPath() : vocabulary_path);
  if (!vocabulary.ok()) {
    err << "exosense relocalize: --vocabulary: " << vocabulary.status().message() << "\n";
    return 1;
  }
  if (!std::filesystem::is_regular_file(db)) {
    err << "exosense relocalize: map store '" << db << "' does not exist\n";
    return 1;
  }
  storage::SqliteMapStoreOptions store_options;
  store_options.read_only = true;
  StatusOr<std::unique_ptr<storage::MapStore>> store =
      storage::OpenSqliteMapStore(db, store_options);
  if (!store.ok()) {
    err << "exosense relocalize: " << store.status().message() << "\n";
    return 1;
  }
  StatusOr<storage::MapSummary> map = (*store)->FindMap(map_name);
  if (!map.ok()) {
    err << "exosense relocalize: map '" << map_name << "': " << map.status().message() << "\n";
    return 1;
  }
  server::RelocalisationIndexStats index_stats;
  StatusOr<std::unique_ptr<pipeline::place::Relocaliser>> relocaliser = server::LoadRelocaliser(
      store->get(), map->id, version_id,
      std::make_shared<const pipeline::place::Vocabulary>(*std::move(vocabulary)), options,
      &index_stats);
  if (!relocaliser.ok()) {
    err << "exosense relocalize: " << relocaliser.status().message() << "\n";
    return 1;
  }
  if (index_stats.indexed == 0) {
    err << "exosense relocalize: map '" << map_name << "' version " << index_stats.version_id
        << " has no keyframe features (mapped with --vocabulary none?)\n";
    return 1;
  }

  pipeline::SequenceOptions sequence_options;
  sequence_options.tum_depth_scale_m = 1.0 / depth_factor;
  if (!intrinsics_flag.empty()) {
    StatusOr<core::CameraIntrinsics> intrinsics = ParseIntrinsics(intrinsics_flag);
    if (!intrinsics.ok()) {
      err << "exosense relocalize: " << intrinsics.status().message() << "\n";
      return 2;
    }
    sequence_options.tum_intrinsics = *intrinsics;
  }
  StatusOr<pipeline::Sequence> sequence = pipeline::OpenSequence(dataset, sequence_options);
  if (!sequence.ok()) {
    err << "exosense relocalize: " << sequence.status().message() << "\n";
    return 1;
  }
  const pipeline::SensorStream* stream = rgbd_sensor.empty()
                                             ? sequence->FindFirst(pipeline::SensorKind::kRgbd)
                                             : sequence->Find(rgbd_sensor);
  if (stream == nullptr || stream->sensor.kind != pipeline::SensorKind::kRgbd ||
      stream->frames.empty()) {
    err << "exosense relocalize: " << dataset << ": no RGB-D stream"
        << (rgbd_sensor.empty() ? "" : " named '" + rgbd_sensor + "'") << " with frames\n";
    return 1;
  }
  end = end == 0 ? stream->frames.size() : std::min(end, stream->frames.size());
  if (first >= end) {
    err << "exosense relocalize: --frames selects none of the stream's " << stream->frames.size()
        << " frames\n";
    return 2;
  }

  const auto progress =
      quiet ? std::function<void(size_t, size_t)>() : ProgressPrinter(err, "relocalize");
  nlohmann::json per_frame = nlohmann::json::array();
  std::ostringstream text;
  text << std::fixed;
  size_t queried = 0, localised = 0, with_gt = 0, within = 0, wrong = 0;
  std::vector<double> total_ms, position_errors;
  for (size_t i = first; i < end; i += static_cast<size_t>(every)) {
    if (progress) progress(i - first + 1, end - first);
    StatusOr<core::RgbdFrame> frame = pipeline::LoadRgbdFrame(*stream, i);
    if (!frame.ok()) {
      err << "exosense relocalize: frame " << i << ": " << frame.status().message() << "\n";
      return 1;
    }
    pipeline::place::RelocalisationQuery query;
    query.color = &frame->color;
    query.depth = &frame->depth;
    query.depth_scale_m = frame->depth_scale_m;
    query.intrinsics = frame->intrinsics;
    const auto t0 = std::chrono::steady_clock::now();
    StatusOr<pipeline::place::RelocalisationResult> r = (*relocaliser)->Localise(query);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (!r.ok()) {
      err << "exosense relocalize: frame " << i << ": " << r.status().message() << "\n";
      return 1;
    }
    ++queried;
    total_ms.push_back(ms);
    nlohmann::json entry = {{"frame", i},
                            {"t", frame->timestamp_s},
                            {"localised", r->localised},
                            {"ms", ms},
                            {"matches", r->matches},
                            {"inliers", r->inliers},
                            {"features", r->query_features},
                            {"extract_ms", r->extract_ms},
                            {"search_ms", r->search_ms},
                            {"verify_ms", r->verify_ms}};
    text << std::setprecision(6) << frame->timestamp_s << " frame " << i;
    if (r->localised) {
      ++localised;
      const core::SE3& T = r->T_world_camera;
      const Eigen::Quaterniond& q = T.rotation();
      entry["pose"] = {frame->timestamp_s,
                       T.translation().x(),
                       T.translation().y(),
                       T.translation().z(),
                       q.x(),
                       q.y(),
                       q.z(),
                       q.w()};
      entry["keyframe"] = {{"session", r->keyframe.session_id}, {"seq", r->keyframe.seq}};
      entry["reprojection_rms_px"] = r->reprojection_rms_px;
      text << std::setprecision(4) << " " << T.translation().x() << " " << T.translation().y()
           << " " << T.translation().z() << " " << q.x() << " " << q.y() << " " << q.z() << " "
           << q.w() << " inliers " << r->inliers;
      StatusOr<core::SE3> gt_body =
          sequence->groundtruth.empty()
              ? StatusOr<core::SE3>(NotFoundError("no ground truth"))
              : core::InterpolatePose(sequence->groundtruth, frame->timestamp_s);
      if (gt_body.ok()) {
        const core::SE3 gt = *gt_body * stream->sensor.T_body_sensor;
        const core::SE3 d = gt.Inverse() * T;
        const double e_t = d.translation().norm();
        const double e_r = AngleDeg(d.rotation());
        ++with_gt;
        within += e_t <= 0.05 && e_r <= 3.0;
        wrong += e_t > 0.25 || e_r > 5.0;
        position_errors.push_back(e_t);
        entry["error_m"] = e_t;
        entry["error_deg"] = e_r;
        text << std::setprecision(3) << " error " << e_t << " m " << e_r << " deg";
      }
    } else {
      entry["reason"] = r->reason;
      text << " not localised: " << r->reason;
    }
    text << std::setprecision(1) << " (" << ms << " ms)\n";
    per_frame.push_back(std::move(entry));
  }
  nlohmann::json summary = {{"map", map_name},
                            {"version", index_stats.version_id},
                            {"keyframes_indexed", index_stats.indexed},
                            {"index_load_ms", index_stats.load_ms},
                            {"queried", queried},
                            {"localised", localised},
                            {"median_ms", Median(total_ms)}};
  if (with_gt > 0) {
    summary["within_5cm_3deg"] = within;
    summary["wrong_over_25cm_5deg"] = wrong;
    summary["median_error_m"] = Median(position_errors);
  }
  if (json) {
    out << nlohmann::json{{"summary", summary}, {"frames", per_frame}}.dump(1) << "\n";
  } else {
    out << text.str() << "summary: " << summary.dump() << "\n";
  }
  return 0;
}

}  // namespace exo::cli
