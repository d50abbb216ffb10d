#include "pipeline/place/relocaliser.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include <tbb/task_group.h>
#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "pipeline/place/internal/relocaliser_gates.h"

namespace exo::pipeline::place {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Residuals (pixels) of the world points against the query pixels for T_world_camera.
bool Reproject(const core::CameraModel& camera, const core::SE3& T_world_camera,
               const std::vector<Eigen::Vector3d>& p_world, const std::vector<Eigen::Vector2d>& uv,
               Eigen::VectorXd* residuals) {
  const core::SE3 T_camera_world = T_world_camera.Inverse();
  residuals->resize(2 * static_cast<Eigen::Index>(p_world.size()));
  for (size_t i = 0; i < p_world.size(); ++i) {
    Eigen::Vector2d projected;
    if (!camera.Project(T_camera_world * p_world[i], &projected)) return false;
    residuals->segment<2>(2 * static_cast<Eigen::Index>(i)) = projected - uv[i];
  }
  return true;
}

// Covariance of a right perturbation of T_world_camera from the reprojection Jacobian of the
// inliers (numerical, central differences) with 1 px noise per coordinate.
Eigen::Matrix<double, 6, 6> FixCovariance(const core::CameraModel& camera,
                                          const core::SE3& T_world_camera,
                                          const std::vector<Eigen::Vector3d>& p_world,
                                          const std::vector<Eigen::Vector2d>& uv) {
  Eigen::MatrixXd J(2 * static_cast<Eigen::Index>(p_world.size()), 6);
  constexpr double kStep = 1e-6;
  for (int k = 0; k < 6; ++k) {
    core::Vector6d delta = core::Vector6d::Zero();
    delta[k] = kStep;
    Eigen::VectorXd plus, minus;
    if (!Reproject(camera, T_world_camera * core::SE3::Exp(delta), p_world, uv, &plus) ||
        !Reproject(camera, T_world_camera * core::SE3::Exp(-delta), p_world, uv, &minus)) {
      return Eigen::Matrix<double, 6, 6>::Identity() * 1e6;
    }
    J.col(k) = (plus - minus) / (2.0 * kStep);
  }
  const Eigen::Matrix<double, 6, 6> information = J.transpose() * J;
  Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(information);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) {
    return Eigen::Matrix<double, 6, 6>::Identity() * 1e6;
  }
  return ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
}

core::SE3 FromRvecTvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  Eigen::Matrix3d R_cw;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R_cw(r, c) = R(r, c);
  }
  return core::SE3(R_cw,
                   Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
}

// Levenberg-Marquardt on the normalised image plane (identity intrinsics): the T_camera_world
// that minimises the squared distances between the projections of p_world[i] and normalised[i]
// over i in `subset`, from `T_camera_world`. The same cost as cv::solvePnPRefineLM, which it
// replaced: that one takes cv::projectPoints' Jacobians, intrinsics and distortion included, at
// every step and was a third of a relocalisation's time (perf, issue 8); this takes 2x6 Jacobians.
core::SE3 RefinePose(const std::vector<Eigen::Vector3d>& p_world,
                     const std::vector<Eigen::Vector2d>& normalised, const std::vector<int>& subset,
                     core::SE3 T_camera_world) {
  auto cost = [&](const core::SE3& T) {
    double sum = 0.0;
    for (int i : subset) {
      const Eigen::Vector3d p = T * p_world[static_cast<size_t>(i)];
      if (!(p.z() > 1e-9)) return std::numeric_limits<double>::infinity();
      sum += (p.head<2>() / p.z() - normalised[static_cast<size_t>(i)]).squaredNorm();
    }
    return sum;
  };
  double current = cost(T_camera_world);
  double lambda = 1e-3;
  for (int iteration = 0; iteration < 20 && std::isfinite(current); ++iteration) {
    // Left perturbation T <- Exp([rho; phi]) T: d(p_c)/d(xi) = [I, -[p_c]x].
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    core::Vector6d g = core::Vector6d::Zero();
    for (int i : subset) {
      const Eigen::Vector3d p = T_camera_world * p_world[static_cast<size_t>(i)];
      const double iz = 1.0 / p.z();
      const Eigen::Vector2d r = p.head<2>() * iz - normalised[static_cast<size_t>(i)];
      Eigen::Matrix<double, 2, 6> J;
      const double x = p.x() * iz, y = p.y() * iz;
      J << iz, 0.0, -x * iz, -x * y, 1.0 + x * x, -y,  //
          0.0, iz, -y * iz, -(1.0 + y * y), x * y, x;
      H.noalias() += J.transpose() * J;
      g.noalias() += J.transpose() * r;
    }
    bool stepped = false;
    core::Vector6d step = core::Vector6d::Zero();
    for (int attempt = 0; attempt < 8 && !stepped; ++attempt) {
      Eigen::Matrix<double, 6, 6> A = H;
      A.diagonal() *= 1.0 + lambda;
      step = -A.ldlt().solve(g);
      const core::SE3 candidate = core::SE3::Exp(step) * T_camera_world;
      const double next = cost(candidate);
      if (next < current) {
        const double gain = current - next;
        T_camera_world = candidate;
        current = next;
        lambda = std::max(lambda * 0.1, 1e-9);
        stepped = true;
        if (gain <= 1e-12 * next) return T_camera_world;  // Converged.
      } else {
        lambda *= 10.0;
      }
    }
    if (!stepped || step.norm() < 1e-12) break;
  }
  return T_camera_world;
}

// Refinement of a PnP pose (camera from world) on `inliers`, re-selection of the inliers with the
// refined pose, and a second refinement. Returns the inliers and sets the pose.
std::vector<int> RefineFix(const core::CameraModel& camera,
                           const std::vector<Eigen::Vector3d>& p_world,
                           const std::vector<Eigen::Vector2d>& normalised,
                           const std::vector<Eigen::Vector2d>& uv, double threshold_px,
                           std::vector<int> inliers, core::SE3 T_camera_world,
                           core::SE3* T_world_camera) {
  for (int round = 0; round < 2 && inliers.size() >= 6; ++round) {
    T_camera_world = RefinePose(p_world, normalised, inliers, T_camera_world);
    *T_world_camera = T_camera_world.Inverse();
    inliers.clear();
    for (size_t i = 0; i < p_world.size(); ++i) {
      Eigen::Vector2d projected;
      if (camera.Project(T_camera_world * p_world[i], &projected) &&
          (projected - uv[i]).norm() <= threshold_px) {
        inliers.push_back(static_cast<int>(i));
      }
    }
  }
  return inliers;
}

}  // namespace

Status RelocaliserOptions::Validate() const {
  EXO_RETURN_IF_ERROR(features.Validate());
  if (candidates < 1 || candidates > 100) {
    return InvalidArgumentError("relocaliser: candidates must be in 1..100");
  }
  if (!(min_score_ratio >= 0.0 && min_score_ratio <= 1.0)) {
    return InvalidArgumentError("relocaliser: min_score_ratio must be in [0, 1]");
  }
  if (direct_index_levels_up < 0 || direct_index_levels_up > 8) {
    return InvalidArgumentError("relocaliser: direct_index_levels_up must be in 0..8");
  }
  if (max_descriptor_distance < 0 || max_descriptor_distance > 256) {
    return InvalidArgumentError("relocaliser: max_descriptor_distance must be in 0..256");
  }
  if (!(ratio_test > 0.0 && ratio_test <= 1.0)) {
    return InvalidArgumentError("relocaliser: ratio_test must be in (0, 1]");
  }
  if (min_matches < 4 || min_inliers < 4 || ransac_iterations < 1) {
    return InvalidArgumentError(
        "relocaliser: min_matches and min_inliers must be >= 4, ransac_iterations >= 1");
  }
  if (!(ransac_threshold_px > 0.0 && ransac_threshold_px < 100.0)) {
    return InvalidArgumentError("relocaliser: ransac_threshold_px must be in (0, 100)");
  }
  for (double v : {min_inlier_ratio, min_depth_agreement, ambiguity_inlier_ratio}) {
    if (!(v >= 0.0 && v <= 1.0)) {
      return InvalidArgumentError("relocaliser: ratios and fractions must be in [0, 1]");
    }
  }
  for (double v :
       {depth_tolerance_m, depth_tolerance_per_m, ambiguity_distance_m, ambiguity_angle_deg,
        prior_radius_m, skip_near_candidates_m, local_map_radius_m}) {
    if (!(v > 0.0 && std::isfinite(v))) {
      return InvalidArgumentError("relocaliser: tolerances and radii must be finite and > 0");
    }
  }
  return Status::Ok();
}

Relocaliser::Relocaliser(std::shared_ptr<const Vocabulary> vocabulary, RelocaliserOptions options)
    : vocabulary_(std::move(vocabulary)), options_(std::move(options)) {}

Status Relocaliser::AddKeyframe(MapKeyframe keyframe) {
  if (!core::IsFinite(keyframe.T_world_camera)) {
    return InvalidArgumentError("relocaliser: keyframe pose is not finite");
  }
  if (keyframe.words.size() != keyframe.features.size()) {
    return InvalidArgumentError("relocaliser: " + std::to_string(keyframe.words.size()) +
                                " words for " + std::to_string(keyframe.features.size()) +
                                " features");
  }
  Entry entry;
  for (uint32_t i = 0; i < keyframe.words.size(); ++i) {
    if (keyframe.words[i] >= vocabulary_->word_count()) {
      return InvalidArgumentError("relocaliser: word " + std::to_string(keyframe.words[i]) +
                                  " is not in the vocabulary");
    }
    if (keyframe.features[i].has_point() && keyframe.features[i].p_cam.allFinite()) {
      entry.by_node.emplace_back(
          vocabulary_->AncestorNode(keyframe.words[i], options_.direct_index_levels_up), i);
    }
  }
  std::sort(entry.by_node.begin(), entry.by_node.end());
  database_.Add(MakeBowVector(*vocabulary_, keyframe.words));
  entry.keyframe = std::move(keyframe);
  keyframes_.push_back(std::move(entry));
  return Status::Ok();
}

Status Relocaliser::AddStoredKeyframe(const core::KeyframeRef& ref, const core::SE3& T_world_camera,
                                      const core::Blob& features, const core::Blob& bow,
                                      std::string room, bool* requantised) {
  MapKeyframe kf;
  kf.ref = ref;
  kf.T_world_camera = T_world_camera;
  kf.room = std::move(room);
  EXO_ASSIGN_OR_RETURN(kf.features, DecodeFeatures(features));
  if (!bow.empty()) {
    StatusOr<std::vector<uint32_t>> words = DecodeWords(bow, *vocabulary_);
    if (words.ok() && words->size() == kf.features.size()) {
      kf.words = std::move(*words);
    } else if (!words.ok() && words.status().code() != StatusCode::kFailedPrecondition) {
      return words.status();  // Damaged, not merely of another vocabulary.
    }
  }
  if (kf.words.size() != kf.features.size()) {
    kf.words = QuantiseFeatures(*vocabulary_, kf.features);
    if (requantised != nullptr) *requantised = true;
  }
  return AddKeyframe(std::move(kf));
}

struct Relocaliser::Query {
  const std::vector<Feature>* features = nullptr;
  std::vector<std::pair<uint32_t, uint32_t>> by_node;  // (direct-index node, feature), sorted.
  std::vector<Eigen::Vector3d> bearing;
  std::vector<uint8_t> bearing_ok;
  double focal_px = 0.0;
};

struct Relocaliser::Match {
  uint32_t query;  // Query feature.
  uint32_t map;    // Map keyframe feature.
  int distance;
};

// A verified candidate.
struct Relocaliser::Verified {
  size_t entry = 0;
  double score = 0.0;
  core::SE3 T_world_camera;
  int matches = 0;
  int inliers = 0;
  double rms_px = 0.0;
  double depth_agreement = -1.0;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  std::string failure;  // Empty when it passed every gate.
};

void Relocaliser::RefineWithLocalMap(const core::CameraModel& camera,
                                     const std::vector<Feature>& features,
                                     const std::vector<Eigen::Vector3d>& bearings,
                                     const std::vector<uint8_t>& bearing_ok, Verified* fix) const {
  if (options_.local_map_keyframes == 0) return;
  // The keyframes nearest the fix that look the same way.
  const Eigen::Vector3d position = fix->T_world_camera.translation();
  const Eigen::Vector3d axis = fix->T_world_camera.rotation() * Eigen::Vector3d::UnitZ();
  std::vector<std::pair<double, size_t>> near;
  for (size_t e = 0; e < keyframes_.size(); ++e) {
    const core::SE3& T = keyframes_[e].keyframe.T_world_camera;
    const double d = (T.translation() - position).norm();
    if (d < options_.local_map_radius_m &&
        (T.rotation() * Eigen::Vector3d::UnitZ()).dot(axis) > 0.5) {
      near.emplace_back(d, e);
    }
  }
  const size_t keep = std::min(near.size(), options_.local_map_keyframes);
  std::partial_sort(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(keep), near.end());
  near.resize(keep);

  // Query features in 16 px cells; each projected map point matches the nearest descriptor among
  // the query features within the inlier threshold of it.
  constexpr int kCell = 16;
  const int cols = camera.width() / kCell + 1;
  const int rows = camera.height() / kCell + 1;
  std::vector<std::vector<uint32_t>> grid(static_cast<size_t>(cols * rows));
  for (uint32_t i = 0; i < features.size(); ++i) {
    if (!bearing_ok[i]) continue;
    const int cx = std::clamp(static_cast<int>(features[i].uv.x()) / kCell, 0, cols - 1);
    const int cy = std::clamp(static_cast<int>(features[i].uv.y()) / kCell, 0, rows - 1);
    grid[static_cast<size_t>(cy * cols + cx)].push_back(i);
  }
  const double radius = options_.ransac_threshold_px;
  std::vector<int> best_distance(features.size(), options_.max_descriptor_distance + 1);
  std::vector<Eigen::Vector3d> best_point(features.size());
  const core::SE3 T_camera_world = fix->T_world_camera.Inverse();
  for (const auto& [distance, e] : near) {
    const MapKeyframe& kf = keyframes_[e].keyframe;
    for (const Feature& f : kf.features) {
      if (!f.has_point()) continue;
      const Eigen::Vector3d p_world = kf.T_world_camera * f.p_cam.cast<double>();
      const Eigen::Vector3d p_cam = T_camera_world * p_world;
      Eigen::Vector2d uv;
      if (p_cam.z() < 0.1 || !camera.Project(p_cam, &uv) || !camera.IsInImage(uv)) continue;
      const int cx = static_cast<int>(uv.x()) / kCell;
      const int cy = static_cast<int>(uv.y()) / kCell;
      for (int y = std::max(cy - 1, 0); y <= std::min(cy + 1, rows - 1); ++y) {
        for (int x = std::max(cx - 1, 0); x <= std::min(cx + 1, cols - 1); ++x) {
          for (uint32_t q : grid[static_cast<size_t>(y * cols + x)]) {
            if ((features[q].uv.cast<double>() - uv).norm() > radius) continue;
            const int d = HammingDistance(features[q].descriptor, f.descriptor);
            if (d < best_distance[q]) {
              best_distance[q] = d;
              best_point[q] = p_world;
            }
          }
        }
      }
    }
  }
  std::vector<Eigen::Vector3d> p_world;
  std::vector<Eigen::Vector2d> normalised, uv;
  std::vector<int> all;
  for (size_t q = 0; q < features.size(); ++q) {
    if (best_distance[q] > options_.max_descriptor_distance) continue;
    const Eigen::Vector3d& b = bearings[q];
    all.push_back(static_cast<int>(p_world.size()));
    p_world.push_back(best_point[q]);
    normalised.push_back(b.head<2>() / b.z());
    uv.push_back(features[q].uv.cast<double>());
  }
  if (static_cast<int>(p_world.size()) <= fix->inliers) return;  // Nothing gained.
  core::SE3 refined = fix->T_world_camera;
  const std::vector<int> inliers = RefineFix(
      camera, p_world, normalised, uv, options_.ransac_threshold_px, all, T_camera_world, &refined);
  if (static_cast<int>(inliers.size()) <= fix->inliers) return;
  // Accept the refinement only when it stays near the verified fix (it starts there).
  const core::SE3 d = fix->T_world_camera.Inverse() * refined;
  if (d.translation().norm() > options_.ambiguity_distance_m ||
      core::RotationAngle(d.rotation()) * 180.0 / M_PI > options_.ambiguity_angle_deg) {
    return;
  }
  std::vector<Eigen::Vector3d> in_world;
  std::vector<Eigen::Vector2d> in_uv;
  for (int i : inliers) {
    in_world.push_back(p_world[static_cast<size_t>(i)]);
    in_uv.push_back(uv[static_cast<size_t>(i)]);
  }
  Eigen::VectorXd residuals;
  if (!Reproject(camera, refined, in_world, in_uv, &residuals)) return;
  fix->T_world_camera = refined;
  fix->matches = static_cast<int>(p_world.size());
  fix->inliers = static_cast<int>(inliers.size());
  fix->rms_px = std::sqrt(residuals.squaredNorm() / static_cast<double>(in_world.size()));
  fix->covariance = FixCovariance(camera, refined, in_world, in_uv);
}

StatusOr<RelocalisationResult> Relocaliser::Localise(const RelocalisationQuery& query) const {
  if (query.color == nullptr) return InvalidArgumentError("relocalise: no colour image");
  EXO_RETURN_IF_ERROR(query.intrinsics.Validate());
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<core::CameraModel> camera,
                       core::CreateCameraModel(query.intrinsics));
  const auto t0 = Clock::now();
  cv::Mat decoded;
  Status decoding;
  tbb::task_group side;
  if (query.decode_depth) {
    side.run([&] {
      StatusOr<cv::Mat> depth = query.decode_depth();
      if (depth.ok()) {
        decoded = std::move(*depth);
      } else {
        decoding = depth.status();
      }
    });
  }
  StatusOr<std::vector<Feature>> detected =
      DetectFeatures(*query.color, *camera, options_.features);
  side.wait();
  EXO_RETURN_IF_ERROR(decoding);
  EXO_ASSIGN_OR_RETURN(std::vector<Feature> features, std::move(detected));
  const cv::Mat* depth = query.decode_depth ? &decoded : query.depth;
  if (depth != nullptr) {
    EXO_RETURN_IF_ERROR(
        AddFeaturePoints(*depth, query.depth_scale_m, *camera, options_.features, &features));
  }
  const std::vector<uint32_t> words = QuantiseFeatures(*vocabulary_, features);
  const double extract_ms = MsSince(t0);
  EXO_ASSIGN_OR_RETURN(
      RelocalisationResult result,
      LocaliseWith(*camera, features, words, query.prior_T_world_camera, query.room));
  result.extract_ms = extract_ms;
  return result;
}

StatusOr<RelocalisationResult> Relocaliser::LocaliseFeatures(
    const std::vector<Feature>& features, const std::vector<uint32_t>& words,
    const core::CameraIntrinsics& intrinsics, const std::optional<core::SE3>& prior_T_world_camera,
    const std::string& room) const {
  EXO_RETURN_IF_ERROR(intrinsics.Validate());
  if (words.size() != features.size()) {
    return InvalidArgumentError("relocalise: one word per feature needed");
  }
  for (uint32_t w : words) {
    if (w >= vocabulary_->word_count()) {
      return InvalidArgumentError("relocalise: word " + std::to_string(w) +
                                  " is not in the vocabulary");
    }
  }
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<core::CameraModel> camera,
                       core::CreateCameraModel(intrinsics));
  return LocaliseWith(*camera, features, words, prior_T_world_camera, room);
}

StatusOr<RelocalisationResult> Relocaliser::LocaliseWith(
    const core::CameraModel& camera, const std::vector<Feature>& features,
    const std::vector<uint32_t>& words, const std::optional<core::SE3>& prior_T_world_camera,
    const std::string& room) const {
  if (prior_T_world_camera && !core::IsFinite(*prior_T_world_camera)) {
    return InvalidArgumentError("relocalise: prior pose is not finite");
  }
  RelocalisationResult result;
  result.depth_agreement = -1.0;
  result.query_features = static_cast<int>(features.size());
  if (features.size() < static_cast<size_t>(options_.min_matches)) {
    result.reason = "too few features in the query (" + std::to_string(features.size()) +
                    "): dark, covered or featureless image";
    return result;
  }
  if (keyframes_.empty()) {
    result.reason = "the map has no keyframes with features";
    return result;
  }

  auto t0 = Clock::now();
  const std::vector<PlaceDatabase::Candidate> candidates =
      FindCandidates(words, prior_T_world_camera, room);
  result.search_ms = MsSince(t0);
  if (candidates.empty()) {
    result.reason = "no similar place in the map";
    return result;
  }

  t0 = Clock::now();
  const Query query = PrepareQuery(camera, features, words);
  const size_t pnp_matches =
      static_cast<size_t>(std::max(options_.min_matches, options_.min_inliers));
  std::vector<Verified> verified;
  size_t best_matches = 0;
  for (const PlaceDatabase::Candidate& candidate : candidates) {
    if (candidate.score < options_.min_score_ratio * candidates.front().score) break;
    const Entry& entry = keyframes_[candidate.entry];
    // Once a fix is accepted, only candidates elsewhere can change the answer (by making it
    // ambiguous); candidates near the fix are not verified.
    const bool near_accepted =
        std::any_of(verified.begin(), verified.end(), [&](const Verified& v) {
          return v.failure.empty() &&
                 (v.T_world_camera.translation() - entry.keyframe.T_world_camera.translation())
                         .norm() < options_.skip_near_candidates_m;
        });
    if (near_accepted) continue;
    const std::vector<Match> matches = MatchDescriptors(query, entry);
    best_matches = std::max(best_matches, matches.size());
    // Fewer pairs than the inliers a fix needs cannot pass: no PnP.
    if (matches.size() >= pnp_matches)
      verified.push_back(Verify(camera, query, candidate, matches));
  }
  result.candidates_verified = static_cast<int>(verified.size());
  result.verify_ms = MsSince(t0);

  const Verified* best = nullptr;
  for (const Verified& v : verified) {
    if (v.failure.empty() && (best == nullptr || v.inliers > best->inliers)) best = &v;
  }
  if (best == nullptr) {  // Why not: the candidate that came closest.
    if (verified.empty()) {
      result.reason = "too few descriptor matches with any candidate (best " +
                      std::to_string(best_matches) + " < " + std::to_string(pnp_matches) + ")";
    } else {
      const Verified* most = &verified.front();
      for (const Verified& v : verified) {
        if (v.inliers > most->inliers) most = &v;
      }
      result.reason = most->failure;
      result.matches = most->matches;
      result.inliers = most->inliers;
    }
    return result;
  }
  std::vector<internal::AcceptedFix> others;
  for (const Verified& v : verified) {
    if (&v != best && v.failure.empty()) others.push_back({v.T_world_camera, v.inliers});
  }
  result.reason =
      internal::AmbiguityReason(options_, {best->T_world_camera, best->inliers}, others);
  if (!result.reason.empty()) return result;

  Verified fix = *best;
  const auto t_refine = Clock::now();
  RefineWithLocalMap(camera, features, query.bearing, query.bearing_ok, &fix);
  result.refine_ms = MsSince(t_refine);
  result.localised = true;
  result.T_world_camera = fix.T_world_camera;
  result.keyframe = keyframes_[best->entry].keyframe.ref;
  result.matches = fix.matches;
  result.inliers = fix.inliers;
  result.bow_score = fix.score;
  result.reprojection_rms_px = fix.rms_px;
  result.depth_agreement = fix.depth_agreement;
  result.covariance = fix.covariance;
  return result;
}

std::vector<PlaceDatabase::Candidate> Relocaliser::FindCandidates(
    const std::vector<uint32_t>& words, const std::optional<core::SE3>& prior_T_world_camera,
    const std::string& room) const {
  std::function<bool(size_t)> accept;
  if (prior_T_world_camera || !room.empty()) {
    accept = [&](size_t e) {
      const MapKeyframe& kf = keyframes_[e].keyframe;
      if (!room.empty() && kf.room != room) return false;
      return !prior_T_world_camera ||
             (kf.T_world_camera.translation() - prior_T_world_camera->translation()).norm() <=
                 options_.prior_radius_m;
    };
  }
  return database_.Query(MakeBowVector(*vocabulary_, words), options_.candidates, accept);
}

Relocaliser::Query Relocaliser::PrepareQuery(const core::CameraModel& camera,
                                             const std::vector<Feature>& features,
                                             const std::vector<uint32_t>& words) const {
  Query query;
  query.features = &features;
  query.by_node.resize(features.size());
  for (uint32_t i = 0; i < features.size(); ++i) {
    query.by_node[i] = {vocabulary_->AncestorNode(words[i], options_.direct_index_levels_up), i};
  }
  std::sort(query.by_node.begin(), query.by_node.end());
  query.bearing.resize(features.size());
  query.bearing_ok.assign(features.size(), 0);
  for (size_t i = 0; i < features.size(); ++i) {
    query.bearing_ok[i] = camera.Unproject(features[i].uv.cast<double>(), &query.bearing[i]) &&
                          query.bearing[i].z() > 1e-6;
  }
  query.focal_px = 0.5 * (camera.intrinsics().fx + camera.intrinsics().fy);
  return query;
}

std::vector<Relocaliser::Match> Relocaliser::MatchDescriptors(const Query& query,
                                                              const Entry& entry) const {
  const std::vector<Feature>& features = *query.features;
  const std::vector<Feature>& map_features = entry.keyframe.features;
  // Nearest and second-nearest map feature of each query feature within its node.
  std::vector<Match> matches;
  size_t m = 0;
  for (size_t q = 0; q < query.by_node.size();) {
    const uint32_t node = query.by_node[q].first;
    size_t q_end = q;
    while (q_end < query.by_node.size() && query.by_node[q_end].first == node) ++q_end;
    while (m < entry.by_node.size() && entry.by_node[m].first < node) ++m;
    size_t m_end = m;
    while (m_end < entry.by_node.size() && entry.by_node[m_end].first == node) ++m_end;
    for (size_t a = q; a < q_end && m < m_end; ++a) {
      const uint32_t qi = query.by_node[a].second;
      if (!query.bearing_ok[qi]) continue;
      int best = 257, second = 257;
      uint32_t best_map = 0;
      for (size_t b = m; b < m_end; ++b) {
        const uint32_t mi = entry.by_node[b].second;
        const int d = HammingDistance(features[qi].descriptor, map_features[mi].descriptor);
        if (d < best) {
          second = best;
          best = d;
          best_map = mi;
        } else if (d < second) {
          second = d;
        }
      }
      if (best <= options_.max_descriptor_distance &&
          (second > 256 || best < options_.ratio_test * second)) {
        matches.push_back({qi, best_map, best});
      }
    }
    q = q_end;
  }
  // One query feature per map feature: the closest.
  std::sort(matches.begin(), matches.end(), [](const Match& a, const Match& b) {
    return a.map < b.map || (a.map == b.map && a.distance < b.distance);
  });
  matches.erase(std::unique(matches.begin(), matches.end(),
                            [](const Match& a, const Match& b) { return a.map == b.map; }),
                matches.end());
  return matches;
}

Relocaliser::Verified Relocaliser::Verify(const core::CameraModel& camera, const Query& query,
                                          const PlaceDatabase::Candidate& candidate,
                                          const std::vector<Match>& matches) const {
  const std::vector<Feature>& features = *query.features;
  const MapKeyframe& kf = keyframes_[candidate.entry].keyframe;
  Verified v;
  v.entry = candidate.entry;
  v.score = candidate.score;
  v.matches = static_cast<int>(matches.size());
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  std::vector<Eigen::Vector3d> p_world;
  std::vector<Eigen::Vector2d> normalised, uv;
  for (const Match& match : matches) {
    const Eigen::Vector3d p = kf.T_world_camera * kf.features[match.map].p_cam.cast<double>();
    const Eigen::Vector3d& b = query.bearing[match.query];
    object.emplace_back(p.x(), p.y(), p.z());
    image.emplace_back(b.x() / b.z(), b.y() / b.z());
    p_world.push_back(p);
    normalised.push_back(b.head<2>() / b.z());
    uv.push_back(features[match.query].uv.cast<double>());
  }
  cv::Mat rvec, tvec;
  std::vector<int> inliers;
  const cv::Mat identity = cv::Mat::eye(3, 3, CV_64F);
  bool solved = false;
  try {
    solved = cv::solvePnPRansac(object, image, identity, cv::noArray(), rvec, tvec, false,
                                options_.ransac_iterations,
                                static_cast<float>(options_.ransac_threshold_px / query.focal_px),
                                0.999, inliers, cv::SOLVEPNP_AP3P);
  } catch (const cv::Exception&) {
    solved = false;  // Degenerate point sets (e.g. all collinear) throw inside OpenCV.
  }
  if (!solved || inliers.size() < 6) {
    v.failure = "PnP found no consistent pose";
    return v;
  }
  inliers = RefineFix(camera, p_world, normalised, uv, options_.ransac_threshold_px, inliers,
                      FromRvecTvec(rvec, tvec), &v.T_world_camera);
  internal::FixEvidence evidence;
  evidence.matches = v.matches;
  evidence.inliers = static_cast<int>(inliers.size());
  std::vector<Eigen::Vector3d> in_world;
  std::vector<Eigen::Vector2d> in_uv;
  const core::SE3 T_camera_world = v.T_world_camera.Inverse();
  for (int i : inliers) {
    in_world.push_back(p_world[static_cast<size_t>(i)]);
    in_uv.push_back(uv[static_cast<size_t>(i)]);
    const Feature& qf = features[matches[static_cast<size_t>(i)].query];
    if (qf.has_point()) {
      ++evidence.with_depth;
      const double z_fix = (T_camera_world * p_world[static_cast<size_t>(i)]).z();
      const double z = qf.p_cam.z();
      if (std::abs(z_fix - z) <= options_.depth_tolerance_m + options_.depth_tolerance_per_m * z) {
        ++evidence.agreeing;
      }
    }
  }
  v.inliers = evidence.inliers;
  Eigen::VectorXd residuals;
  if (!in_world.empty() && Reproject(camera, v.T_world_camera, in_world, in_uv, &residuals)) {
    v.rms_px = std::sqrt(residuals.squaredNorm() / static_cast<double>(in_world.size()));
  }
  v.depth_agreement =
      evidence.with_depth > 0 ? static_cast<double>(evidence.agreeing) / evidence.with_depth : -1.0;
  v.failure = internal::GateFailure(options_, evidence);
  if (v.failure.empty()) v.covariance = FixCovariance(camera, v.T_world_camera, in_world, in_uv);
  return v;
}

}  // namespace exo::pipeline::place
