#include "pipeline/rooms/room_segmentation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>

namespace exo::pipeline::rooms {
namespace {

struct Segment {
  size_t begin = 0, end = 0;  // Keyframes [begin, end).
  int label = 0;              // State index.
  int floor = 0;
  size_t size() const { return end - begin; }
};

// Most probable state sequence. emission[k][s] are log probabilities.
std::vector<int> Viterbi(const std::vector<std::vector<double>>& emission, size_t states,
                         double switch_probability) {
  const size_t n = emission.size();
  const double log_stay = std::log(1.0 - switch_probability);
  const double log_switch =
      states > 1 ? std::log(switch_probability / static_cast<double>(states - 1)) : -1e9;
  std::vector<double> score = emission[0];
  std::vector<std::vector<int>> back(n, std::vector<int>(states, 0));
  for (size_t k = 1; k < n; ++k) {
    const size_t best_prev =
        static_cast<size_t>(std::max_element(score.begin(), score.end()) - score.begin());
    std::vector<double> next(states);
    for (size_t s = 0; s < states; ++s) {
      const double stay = score[s] + log_stay;
      const double change = score[best_prev] + log_switch;
      if (best_prev != s && change > stay) {
        next[s] = change + emission[k][s];
        back[k][s] = static_cast<int>(best_prev);
      } else {
        next[s] = stay + emission[k][s];
        back[k][s] = static_cast<int>(s);
      }
    }
    score = std::move(next);
  }
  std::vector<int> path(n);
  path[n - 1] = static_cast<int>(std::max_element(score.begin(), score.end()) - score.begin());
  for (size_t k = n - 1; k > 0; --k) path[k - 1] = back[k][static_cast<size_t>(path[k])];
  return path;
}

double HorizontalDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return (a.head<2>() - b.head<2>()).norm();
}

}  // namespace

Status RoomSegmentationOptions::Validate() const {
  auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(floor_height_m)) return InvalidArgumentError("floor_height_m must be > 0");
  if (floor0_z_m && !std::isfinite(*floor0_z_m)) {
    return InvalidArgumentError("floor0_z_m must be finite");
  }
  if (!positive(stairs_tolerance_m) || stairs_tolerance_m >= floor_height_m / 2) {
    return InvalidArgumentError("stairs_tolerance_m must be > 0 and < floor_height_m / 2");
  }
  if (stairs_label.empty()) return InvalidArgumentError("stairs_label must not be empty");
  if (!(switch_probability > 0.0 && switch_probability < 1.0) ||
      !(min_probability > 0.0 && min_probability < 1.0)) {
    return InvalidArgumentError("switch_probability and min_probability must be in (0, 1)");
  }
  if (min_segment_keyframes < 1) return InvalidArgumentError("min_segment_keyframes must be >= 1");
  if (!positive(max_step_m) || !positive(join_distance_m)) {
    return InvalidArgumentError("max_step_m and join_distance_m must be > 0");
  }
  if (!std::isfinite(view_lead_m) || view_lead_m < 0.0) {
    return InvalidArgumentError("view_lead_m must be finite and >= 0");
  }
  return Status::Ok();
}

RoomKeyframe MakeRoomKeyframe(const core::KeyframeData& keyframe, int64_t session_id) {
  RoomKeyframe out;
  out.ref = {session_id, keyframe.seq};
  out.timestamp_s = keyframe.timestamp_s;
  out.p_world = keyframe.T_world_body.translation();
  out.labels = keyframe.room_labels;
  return out;
}

namespace {

// The hidden states: every label seen, plus stairs.
struct States {
  std::map<std::string, int> index_of;
  std::vector<std::string> labels;
  int stairs = 0;
  int Add(const std::string& label) {
    auto [it, inserted] = index_of.emplace(label, static_cast<int>(labels.size()));
    if (inserted) labels.push_back(label);
    return it->second;
  }
};

// Checks the keyframes and collects their labels; returns the lowest height (the first floor's).
StatusOr<double> CollectStates(const std::vector<RoomKeyframe>& keyframes, States* states) {
  double z0 = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < keyframes.size(); ++k) {
    const RoomKeyframe& kf = keyframes[k];
    const std::string where = "keyframe " + std::to_string(kf.ref.seq);
    if (!kf.p_world.allFinite() || !std::isfinite(kf.timestamp_s)) {
      return InvalidArgumentError(where + ": position or time not finite");
    }
    if (k > 0 && kf.timestamp_s < keyframes[k - 1].timestamp_s) {
      return InvalidArgumentError(where + ": timestamps must not decrease");
    }
    for (const core::LabelScore& s : kf.labels) {
      if (s.label.empty() || !std::isfinite(s.score) || s.score < 0.0f) {
        return InvalidArgumentError(where + ": label scores need a class and a score >= 0");
      }
      states->Add(s.label);
    }
    z0 = std::min(z0, kf.p_world.z());
  }
  return z0;
}

// Whose image is each keyframe's evidence: the keyframe view_lead_m behind it on the path.
std::vector<size_t> EvidenceKeyframes(const std::vector<RoomKeyframe>& keyframes,
                                      double view_lead_m) {
  const size_t n = keyframes.size();
  std::vector<double> path_m(n, 0.0);
  for (size_t k = 1; k < n; ++k) {
    path_m[k] = path_m[k - 1] + (keyframes[k].p_world - keyframes[k - 1].p_world).norm();
  }
  std::vector<size_t> evidence(n, 0);
  for (size_t k = 0, j = 0; k < n; ++k) {
    while (j + 1 <= k && path_m[j + 1] <= path_m[k] - view_lead_m) ++j;
    evidence[k] = j;
  }
  return evidence;
}

// Log-probabilities of every state per keyframe: stairs between floors, else the evidence
// keyframe's normalised label scores (all states alike without any).
std::vector<std::vector<double>> Emissions(const std::vector<RoomKeyframe>& keyframes,
                                           const States& states,
                                           const std::vector<bool>& between_floors,
                                           const std::vector<size_t>& evidence,
                                           double min_probability) {
  const size_t S = states.labels.size();
  const double log_min = std::log(min_probability);
  std::vector<std::vector<double>> emission(keyframes.size(), std::vector<double>(S, 0.0));
  for (size_t k = 0; k < keyframes.size(); ++k) {
    std::vector<double>& e = emission[k];
    if (between_floors[k]) {
      std::fill(e.begin(), e.end(), log_min);
      e[static_cast<size_t>(states.stairs)] = 0.0;
      continue;
    }
    const std::vector<core::LabelScore>& labels = keyframes[evidence[k]].labels;
    if (labels.empty()) continue;
    double total = 0.0;
    for (const core::LabelScore& s : labels) total += s.score;
    std::vector<double> p(S, 0.0);
    for (const core::LabelScore& s : labels) {
      p[static_cast<size_t>(states.index_of.at(s.label))] +=
          total > 0.0 ? s.score / total : 1.0 / S;
    }
    for (size_t s = 0; s < S; ++s) e[s] = std::log(std::max(p[s], min_probability));
  }
  return emission;
}

// Runs of one label (and floor, except on stairs), cut at gaps in the path.
std::vector<Segment> Runs(const std::vector<RoomKeyframe>& keyframes, const std::vector<int>& path,
                          const std::vector<int>& floors, int stairs, double max_step_m) {
  std::vector<Segment> runs;
  for (size_t k = 0; k < keyframes.size(); ++k) {
    const bool cut = k == 0 || path[k] != path[k - 1] ||
                     (path[k] != stairs && floors[k] != floors[k - 1]) ||
                     (keyframes[k].p_world - keyframes[k - 1].p_world).norm() > max_step_m;
    if (cut) runs.push_back({k, k, path[k], floors[k]});
    runs.back().end = k + 1;
    runs.back().floor = std::min(runs.back().floor, floors[k]);
  }
  return runs;
}

// Short runs take a neighbour's label (the longer one on the same floor), except stairs the
// heights show; repeated until stable. Returns the final runs.
std::vector<Segment> AbsorbShortRuns(const std::vector<RoomKeyframe>& keyframes,
                                     const std::vector<int>& floors,
                                     const std::vector<bool>& between_floors, int stairs,
                                     const RoomSegmentationOptions& options,
                                     std::vector<int>* path) {
  std::vector<Segment> runs = Runs(keyframes, *path, floors, stairs, options.max_step_m);
  for (bool changed = true; changed && runs.size() > 1;) {
    changed = false;
    for (size_t r = 0; r < runs.size(); ++r) {
      const Segment& run = runs[r];
      if (run.size() >= static_cast<size_t>(options.min_segment_keyframes)) continue;
      bool geometric_stairs = run.label == stairs;
      for (size_t k = run.begin; k < run.end && geometric_stairs; ++k) {
        geometric_stairs = between_floors[k];
      }
      if (geometric_stairs) continue;  // Heights are evidence enough.
      const Segment* best = nullptr;
      for (const Segment* nb :
           {r > 0 ? &runs[r - 1] : nullptr, r + 1 < runs.size() ? &runs[r + 1] : nullptr}) {
        if (nb == nullptr || (nb->label != stairs && nb->floor != run.floor)) continue;
        if (best == nullptr || nb->size() > best->size()) best = nb;
      }
      if (best == nullptr || best->label == run.label) continue;
      for (size_t k = run.begin; k < run.end; ++k) (*path)[k] = best->label;
      changed = true;
    }
    if (changed) runs = Runs(keyframes, *path, floors, stairs, options.max_step_m);
  }
  return runs;
}

// Which runs are one room: same label (and floor, except stairs) and within join_distance_m
// somewhere (union-find). Returns each run's root run.
std::vector<size_t> JoinRuns(const std::vector<RoomKeyframe>& keyframes,
                             const std::vector<Segment>& runs, int stairs, double join_distance_m) {
  std::vector<size_t> parent(runs.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](size_t a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  for (size_t a = 0; a < runs.size(); ++a) {
    for (size_t b = a + 1; b < runs.size(); ++b) {
      if (runs[a].label != runs[b].label) continue;
      if (runs[a].label != stairs && runs[a].floor != runs[b].floor) continue;
      if (find(a) == find(b)) continue;
      bool near = false;
      for (size_t i = runs[a].begin; i < runs[a].end && !near; ++i) {
        for (size_t j = runs[b].begin; j < runs[b].end && !near; ++j) {
          near = HorizontalDistance(keyframes[i].p_world, keyframes[j].p_world) <= join_distance_m;
        }
      }
      if (near) parent[find(b)] = find(a);
    }
  }
  for (size_t r = 0; r < runs.size(); ++r) parent[r] = find(r);
  return parent;
}

}  // namespace

StatusOr<RoomSegmentation> SegmentRooms(const std::vector<RoomKeyframe>& keyframes,
                                        const RoomSegmentationOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  RoomSegmentation out;
  const size_t n = keyframes.size();
  if (n == 0) return out;
  States states;
  states.stairs = states.Add(options.stairs_label);
  EXO_ASSIGN_OR_RETURN(double z0, CollectStates(keyframes, &states));
  if (options.floor0_z_m) z0 = *options.floor0_z_m;

  // Floors and stairs from heights.
  out.floors.resize(n);
  std::vector<bool> between_floors(n, false);
  for (size_t k = 0; k < n; ++k) {
    const double level = (keyframes[k].p_world.z() - z0) / options.floor_height_m;
    const int nearest = static_cast<int>(std::lround(level));
    between_floors[k] =
        std::abs(level - nearest) * options.floor_height_m > options.stairs_tolerance_m;
    out.floors[k] = keyframes[k].floor.value_or(nearest);
  }

  // The most likely labels (HMM, Viterbi), short runs absorbed, runs joined into rooms.
  std::vector<int> path =
      Viterbi(Emissions(keyframes, states, between_floors,
                        EvidenceKeyframes(keyframes, options.view_lead_m), options.min_probability),
              states.labels.size(), options.switch_probability);
  const std::vector<Segment> runs =
      AbsorbShortRuns(keyframes, out.floors, between_floors, states.stairs, options, &path);
  const std::vector<size_t> root =
      JoinRuns(keyframes, runs, states.stairs, options.join_distance_m);

  std::map<size_t, int> room_of_root;  // Roots in order of first segment = first keyframe.
  out.room_of_keyframe.assign(n, -1);
  out.labels.resize(n);
  for (size_t r = 0; r < runs.size(); ++r) {
    auto [it, inserted] = room_of_root.emplace(root[r], static_cast<int>(out.rooms.size()));
    if (inserted) {
      core::RoomData room;
      room.room_id = it->second;
      room.label = states.labels[static_cast<size_t>(runs[r].label)];
      room.floor = runs[r].floor;
      out.rooms.push_back(std::move(room));
    }
    core::RoomData& room = out.rooms[static_cast<size_t>(it->second)];
    room.floor = std::min(room.floor, runs[r].floor);
    for (size_t k = runs[r].begin; k < runs[r].end; ++k) {
      out.room_of_keyframe[k] = it->second;
      out.labels[k] = room.label;
    }
  }
  for (size_t k = 0; k < n; ++k) {
    out.rooms[static_cast<size_t>(out.room_of_keyframe[k])].keyframes.push_back(keyframes[k].ref);
  }
  return out;
}

}  // namespace exo::pipeline::rooms
