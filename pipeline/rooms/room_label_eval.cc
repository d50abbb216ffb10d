// Accuracy of the built-in room labeller on simulated sessions (issue 7 target: >= 95% of
// keyframes correct). Keyframes are selected as the mapper does (KeyframeSelector on the ground
// truth at the colour frames' times, heading about the sequence's up axis); their true room type
// is the nearest sample of groundtruth/rooms_per_frame.txt.
//
//   exo_room_label_eval --train SIM_DIR_A [--per-type N | --per-room N] --test SIM_DIR_B ...
//                       [--prototypes-out FILE] [--montage PREFIX] [--model histogram|nearest]
//                       [--texture-weight W] [--smoothing S] [--logit-scale L] [--reject R]
//                       [--lead M]   (RoomSegmentationOptions::view_lead_m)
//                       [--bow-weight W]  (experiment: + W x best ORB BoW score per class)
// --montage writes PREFIXprototypes.png and PREFIXerrors<i>.png (misclassified test keyframes).
// Prototypes: N keyframes per room type (--per-type N) or per room (--per-room N: hall and
// upper hall each) of the training session, evenly spread over its keyframes in time. Test
// keyframes that were training keyframes are skipped. Prints raw accuracy (top label), accuracy
// after SegmentRooms smoothing, per type, and the rooms found.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/dataset/sequence.h"
#include "pipeline/keyframe_selector.h"
#include "pipeline/offline_mapper.h"
#include "pipeline/place/features.h"
#include "pipeline/place/place_database.h"
#include "pipeline/place/vocabulary.h"
#include "pipeline/rooms/prototype_room_labeler.h"
#include "pipeline/rooms/room_segmentation.h"

namespace exo::pipeline::rooms {
namespace {

// Thumbnails in rows of 8, each captioned, as one PNG (for looking at prototypes and errors).
void WriteMontage(const std::string& path,
                  const std::vector<std::pair<cv::Mat, std::string>>& tiles) {
  if (path.empty() || tiles.empty()) return;
  const int w = 160, h = 200, per_row = 8;
  const int rows = (static_cast<int>(tiles.size()) + per_row - 1) / per_row;
  cv::Mat canvas(rows * h, per_row * w, CV_8UC3, cv::Scalar::all(0));
  for (size_t i = 0; i < tiles.size(); ++i) {
    cv::Mat tile;
    cv::resize(tiles[i].first, tile, cv::Size(w, h - 20), 0, 0, cv::INTER_AREA);
    const int x = static_cast<int>(i % per_row) * w, y = static_cast<int>(i / per_row) * h;
    tile.copyTo(canvas(cv::Rect(x, y, w, h - 20)));
    cv::putText(canvas, tiles[i].second, {x + 2, y + h - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.35,
                cv::Scalar::all(255), 1);
  }
  cv::imwrite(path, canvas);
}

struct Keyframe {
  std::string dir;
  size_t frame = 0;
  double t_s = 0.0;
  Eigen::Vector3d p_world = Eigen::Vector3d::Zero();
  std::string label;  // Ground truth; "" = in no room.
  int room = -1;      // Ground-truth room index.
  std::string path;
  core::CameraIntrinsics intrinsics;
};

// Experiment (--bow-weight): ORB bag-of-words of a keyframe's image, no depth.
StatusOr<place::BowVector> ImageBow(const place::Vocabulary& vocabulary, const cv::Mat& image,
                                    const core::CameraIntrinsics& intrinsics) {
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<core::CameraModel> camera,
                       core::CreateCameraModel(intrinsics));
  EXO_ASSIGN_OR_RETURN(std::vector<place::Feature> features,
                       place::ExtractFeatures(image, cv::Mat(), 1e-3, *camera, {}));
  return place::MakeBowVector(vocabulary, place::QuantiseFeatures(vocabulary, features));
}

StatusOr<std::vector<Keyframe>> SelectSessionKeyframes(const std::string& dir) {
  EXO_ASSIGN_OR_RETURN(Sequence sequence, OpenSequence(dir));
  const SensorStream* stream = sequence.FindFirst(SensorKind::kRgbd);
  if (stream == nullptr) return FailedPreconditionError(dir + ": no RGB-D stream");
  EXO_ASSIGN_OR_RETURN(std::vector<RoomLabelSample> truth,
                       ReadRoomLabels(dir + "/groundtruth/rooms_per_frame.txt"));
  if (truth.empty()) return FailedPreconditionError(dir + ": empty rooms_per_frame.txt");
  KeyframeSelectorOptions options;
  options.up_world = sequence.groundtruth_up;
  KeyframeSelector selector(options);
  std::vector<Keyframe> out;
  for (size_t i = 0; i < stream->frames.size(); ++i) {
    const double t = stream->frames[i].timestamp_s;
    StatusOr<core::SE3> T_world_body = core::InterpolatePose(sequence.groundtruth, t);
    if (!T_world_body.ok() || !selector.Consider(*T_world_body)) continue;
    auto it = std::lower_bound(truth.begin(), truth.end(), t,
                               [](const RoomLabelSample& s, double v) { return s.t_s < v; });
    if (it == truth.end()) --it;
    if (it != truth.begin() && t - std::prev(it)->t_s < it->t_s - t) --it;
    out.push_back({dir, i, t, T_world_body->translation(), it->room >= 0 ? it->label : "", it->room,
                   stream->frames[i].image_path, stream->sensor.intrinsics});
  }
  return out;
}

int Run(int argc, char** argv) {
  std::string train_dir, prototypes_out, montage_prefix;
  std::vector<std::string> test_dirs;
  int per_type = 3;
  bool per_room = false;
  double bow_weight = 0.0;  // N per ground-truth room (instance) rather than per room type.
  PrototypeLabelerOptions options;
  RoomSegmentationOptions segmentation;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
    if (arg == "--train") {
      train_dir = value();
    } else if (arg == "--test") {
      test_dirs.push_back(value());
    } else if (arg == "--per-type") {
      per_type = std::atoi(value().c_str());
    } else if (arg == "--model") {
      const std::string model = value();
      if (model == "nearest") options.model = PrototypeLabelerOptions::Model::kNearestPrototype;
    } else if (arg == "--texture-weight") {
      options.texture_weight = std::stof(value());
    } else if (arg == "--smoothing") {
      options.smoothing = std::stof(value());
    } else if (arg == "--logit-scale") {
      options.logit_scale = std::stof(value());
    } else if (arg == "--reject") {
      options.reject_similarity = std::stof(value());
    } else if (arg == "--per-room") {
      per_type = std::atoi(value().c_str());
      per_room = true;
    } else if (arg == "--switch") {
      segmentation.switch_probability = std::stod(value());
    } else if (arg == "--bow-weight") {
      bow_weight = std::stod(value());
    } else if (arg == "--lead") {
      segmentation.view_lead_m = std::stod(value());
    } else if (arg == "--montage") {
      montage_prefix = value();
    } else if (arg == "--prototypes-out") {
      prototypes_out = value();
    } else {
      std::cerr << "usage: exo_room_label_eval --train DIR [--per-type N] --test DIR [--test DIR]"
                   " [--prototypes-out FILE]\n";
      return 2;
    }
  }
  if (train_dir.empty() || test_dirs.empty() || per_type < 1) {
    std::cerr << "--train, --test and --per-type >= 1 are required\n";
    return 2;
  }
  StatusOr<std::vector<Keyframe>> train = SelectSessionKeyframes(train_dir);
  if (!train.ok()) {
    std::cerr << train.status().ToString() << "\n";
    return 1;
  }
  auto labeler = PrototypeRoomLabeler::Create(options);
  if (!labeler.ok()) {
    std::cerr << labeler.status().ToString() << "\n";
    return 1;
  }
  std::map<std::string, std::vector<const Keyframe*>> by_type;  // Or by room: "type#index".
  for (const Keyframe& kf : *train) {
    if (kf.label.empty()) continue;
    by_type[per_room ? kf.label + "#" + std::to_string(kf.room) : kf.label].push_back(&kf);
  }
  std::optional<place::Vocabulary> vocabulary;
  std::vector<std::pair<std::string, place::BowVector>> bow_prototypes;
  if (bow_weight > 0.0) {
    StatusOr<place::Vocabulary> loaded = place::Vocabulary::Load(place::DefaultVocabularyPath());
    if (!loaded.ok()) {
      std::cerr << loaded.status().ToString() << "\n";
      return 1;
    }
    vocabulary.emplace(std::move(loaded).value());
  }
  std::set<std::pair<std::string, size_t>> used;
  std::vector<std::pair<cv::Mat, std::string>> prototype_tiles;
  for (const auto& [key, kfs] : by_type) {
    const std::string label = key.substr(0, key.find('#'));
    const int n = std::min<int>(per_type, static_cast<int>(kfs.size()));
    for (int j = 0; j < n; ++j) {
      // Evenly spread: the middle of each of n equal parts.
      const Keyframe* kf = kfs[(kfs.size() * (2 * static_cast<size_t>(j) + 1)) / (2 * n)];
      const cv::Mat image = cv::imread(kf->path, cv::IMREAD_COLOR);
      if (Status s = (*labeler)->AddExample(image, label); !s.ok()) {
        std::cerr << kf->path << ": " << s.ToString() << "\n";
        return 1;
      }
      used.insert({kf->dir, kf->frame});
      prototype_tiles.push_back({image, label + " " + std::to_string(kf->frame)});
      if (vocabulary) {
        StatusOr<place::BowVector> bow = ImageBow(*vocabulary, image, kf->intrinsics);
        if (!bow.ok()) {
          std::cerr << bow.status().ToString() << "\n";
          return 1;
        }
        bow_prototypes.push_back({label, std::move(bow).value()});
      }
      std::printf("prototype %-12s frame %zu t=%.2f\n", label.c_str(), kf->frame, kf->t_s);
    }
  }
  std::printf("train %s: %zu keyframes, %zu room %s, %zu prototypes\n", train_dir.c_str(),
              train->size(), by_type.size(), per_room ? "instances" : "types",
              (*labeler)->prototypes());
  if (!prototypes_out.empty()) std::ofstream(prototypes_out) << (*labeler)->ToJson();
  if (!montage_prefix.empty()) WriteMontage(montage_prefix + "prototypes.png", prototype_tiles);

  for (const std::string& dir : test_dirs) {
    StatusOr<std::vector<Keyframe>> test = SelectSessionKeyframes(dir);
    if (!test.ok()) {
      std::cerr << test.status().ToString() << "\n";
      return 1;
    }
    std::vector<RoomKeyframe> room_keyframes;
    std::vector<const Keyframe*> evaluated;
    std::map<std::string, std::pair<int, int>> per_label;  // correct, total
    std::map<std::pair<std::string, std::string>, int> confusion;
    int correct = 0, rejected = 0, outside = 0;
    std::vector<std::pair<cv::Mat, std::string>> error_tiles;
    double seconds = 0.0;
    for (const Keyframe& kf : *test) {
      if (used.count({kf.dir, kf.frame})) continue;
      const cv::Mat image = cv::imread(kf.path, cv::IMREAD_COLOR);
      const auto start = std::chrono::steady_clock::now();
      StatusOr<RoomLabelResult> result = (*labeler)->LabelImage(image);
      seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (!result.ok()) {
        std::cerr << kf.path << ": " << result.status().ToString() << "\n";
        return 1;
      }
      if (vocabulary) {
        // Logit of a class: log of its colour probability + bow_weight x the best BoW score of
        // its prototypes.
        StatusOr<place::BowVector> bow = ImageBow(*vocabulary, image, kf.intrinsics);
        if (!bow.ok()) {
          std::cerr << bow.status().ToString() << "\n";
          return 1;
        }
        std::map<std::string, double> best;
        for (const auto& [label, proto] : bow_prototypes) {
          best[label] = std::max(best[label], place::BowScore(*bow, proto));
        }
        std::vector<std::string> labels;
        std::vector<double> logits;
        for (const core::LabelScore& s : result->labels) {
          labels.push_back(s.label);
          logits.push_back(std::log(std::max(1e-9f, s.score)) + bow_weight * best[s.label]);
        }
        result->labels = SoftmaxScores(labels, logits);
      }
      RoomKeyframe rk;
      rk.ref = {1, static_cast<int32_t>(room_keyframes.size())};
      rk.timestamp_s = kf.t_s;
      rk.p_world = kf.p_world;
      if (!result->rejected) rk.labels = result->labels;
      room_keyframes.push_back(std::move(rk));
      evaluated.push_back(&kf);
      if (kf.label.empty()) {
        ++outside;
        continue;
      }
      const std::string top = TopLabel(result->labels);
      rejected += result->rejected;
      const bool ok = !result->rejected && top == kf.label;
      correct += ok;
      per_label[kf.label].first += ok;
      ++per_label[kf.label].second;
      if (!ok) {
        ++confusion[{kf.label, result->rejected ? "(rejected)" : top}];
        error_tiles.push_back({image, std::to_string(kf.frame) + " " + kf.label + ">" + top});
      }
    }
    const int labelled = static_cast<int>(evaluated.size()) - outside;
    if (!montage_prefix.empty()) {
      WriteMontage(montage_prefix + "errors" + std::to_string(&dir - test_dirs.data()) + ".png",
                   error_tiles);
    }
    StatusOr<RoomSegmentation> rooms = SegmentRooms(room_keyframes, segmentation);
    if (!rooms.ok()) {
      std::cerr << rooms.status().ToString() << "\n";
      return 1;
    }
    int smoothed_correct = 0;
    std::set<int> true_rooms;
    for (size_t k = 0; k < evaluated.size(); ++k) {
      if (evaluated[k]->label.empty()) continue;
      smoothed_correct += rooms->labels[k] == evaluated[k]->label;
      true_rooms.insert(evaluated[k]->room);
    }
    std::printf("test %s: %d keyframes in a room (%d in none, not scored), %.1f ms/keyframe\n",
                dir.c_str(), labelled, outside,
                1e3 * seconds / std::max<size_t>(1, evaluated.size()));
    std::printf("  raw top label correct: %d / %d = %.1f%% (%d rejected)\n", correct, labelled,
                100.0 * correct / std::max(1, labelled), rejected);
    std::printf("  after SegmentRooms:    %d / %d = %.1f%%\n", smoothed_correct, labelled,
                100.0 * smoothed_correct / std::max(1, labelled));
    for (const auto& [label, counts] : per_label) {
      std::printf("    %-12s %3d / %3d\n", label.c_str(), counts.first, counts.second);
    }
    for (const auto& [pair, count] : confusion) {
      std::printf("    confused %s -> %s: %d\n", pair.first.c_str(), pair.second.c_str(), count);
    }
    std::printf("  rooms: %zu found, %zu visited (ground truth)\n", rooms->rooms.size(),
                true_rooms.size());
    for (const core::RoomData& room : rooms->rooms) {
      std::printf("    room %d %-12s floor %d, %zu keyframes\n", room.room_id, room.label.c_str(),
                  room.floor, room.keyframes.size());
    }
  }
  return 0;
}

}  // namespace
}  // namespace exo::pipeline::rooms

int main(int argc, char** argv) { return exo::pipeline::rooms::Run(argc, argv); }
