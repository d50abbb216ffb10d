// Relocalisation in a stored map (paper III-F): "where am I?" from one RGB-D frame. The query's ORB
// features are quantised with the vocabulary, the place database proposes the keyframes that look
// most alike, and each candidate is verified geometrically: descriptor matches within the
// vocabulary's direct index, 2D-3D pairs with the 3D from the keyframe's stored depth, PnP RANSAC,
// Levenberg-Marquardt refinement on the inliers, and the query's own depth checked against the
// fix. Acceptance gates (inliers, inlier ratio, depth agreement, agreement between candidates) are
// set so that a wrong fix is rarer than a missed one.
#ifndef EXO_PIPELINE_PLACE_RELOCALISER_H_
#define EXO_PIPELINE_PLACE_RELOCALISER_H_

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera_model.h"
#include "core/map_sink.h"
#include "core/se3.h"
#include "core/status.h"
#include "pipeline/place/features.h"
#include "pipeline/place/place_database.h"
#include "pipeline/place/vocabulary.h"

namespace exo::pipeline::place {

struct RelocaliserOptions {
  FeatureOptions features;
  size_t candidates = 5;  // Places verified per query, best bag-of-words scores first. Default 5.
  // Candidates scoring below this fraction of the best are not verified. Default: 0.3.
  double min_score_ratio = 0.3;
  // Features are matched within the vocabulary node this many levels above their word. Default 2
  // (ORB-SLAM's choice for a 10^6-word tree; for 10^4 words one level up would be too narrow).
  int direct_index_levels_up = 2;
  int max_descriptor_distance = 50;  // Hamming, of 256 bits. Default: 50 (ORB-SLAM's TH_LOW).
  double ratio_test = 0.8;           // Best / second-best distance. Default: 0.8.
  int min_matches = 15;              // 2D-3D pairs needed to try PnP. Default: 15.
  int ransac_iterations = 300;       // Default: 300.
  double ransac_threshold_px = 3.0;  // Reprojection error of an inlier. Default: 3 px.
  // Gates of an accepted fix.
  int min_inliers = 30;           // Default: 30.
  double min_inlier_ratio = 0.3;  // Inliers / matches. Default: 0.3.
  // The query's depth at the inliers must agree with the fix: |z_fix - z_measured| <= a + b z for
  // at least this fraction of the inliers that have depth (when at least 10 do). Defaults:
  // 0.05 m + 0.05 z (7-Scenes' colour and depth are offset by a few pixels), fraction 0.5.
  double depth_tolerance_m = 0.05;
  double depth_tolerance_per_m = 0.05;
  double min_depth_agreement = 0.5;
  // Two verified candidates that disagree by more than this (and have at least
  // `ambiguity_inlier_ratio` of the best's inliers) make the query ambiguous: not localised.
  double ambiguity_distance_m = 0.25;
  double ambiguity_angle_deg = 5.0;
  double ambiguity_inlier_ratio = 0.7;
  // After a fix is accepted, candidates whose camera is within this distance of it are not
  // verified (they can only confirm it). Default: 2 m.
  double skip_near_candidates_m = 2.0;
  // After a fix: the map points of up to this many keyframes within local_map_radius_m that look
  // the same way are projected into the query, matched and added to the fix's refinement (more
  // and better-spread points than one keyframe's). 0 = off. Defaults: 3, 2 m.
  size_t local_map_keyframes = 3;
  double local_map_radius_m = 2.0;
  // With a prior pose, only keyframes whose camera is within this distance are candidates.
  double prior_radius_m = 3.0;

  Status Validate() const;
};

// A keyframe of the map as the relocaliser keeps it.
struct MapKeyframe {
  core::KeyframeRef ref;
  core::SE3 T_world_camera;
  std::vector<Feature> features;
  std::vector<uint32_t> words;  // One per feature (vocabulary words).
  std::string room;             // Room label, for room-filtered queries; may be empty.
};

struct RelocalisationQuery {
  const cv::Mat* color = nullptr;  // 8-bit grey or BGR, the size of `intrinsics`.
  const cv::Mat* depth = nullptr;  // 16-bit registered depth or null/empty (then no depth gate).
  // Instead of `depth`: decodes it, on another core while the colour image's features are
  // detected (the server decodes a PNG meanwhile). Its error is the query's.
  std::function<StatusOr<cv::Mat>()> decode_depth;
  double depth_scale_m = 1e-3;
  core::CameraIntrinsics intrinsics;
  std::optional<core::SE3> prior_T_world_camera;  // Restricts candidates to prior_radius_m.
  std::string room;                               // Only keyframes of this room; empty = all.
};

struct RelocalisationResult {
  bool localised = false;
  std::string reason;  // Why not, when not localised.
  core::SE3 T_world_camera;
  core::KeyframeRef keyframe;  // The verified candidate the fix came from.
  int matches = 0;             // 2D-3D pairs of that candidate.
  int inliers = 0;
  double bow_score = 0.0;
  double reprojection_rms_px = 0.0;
  double depth_agreement = 0.0;  // Fraction of the inliers with depth that agree (-1: none had).
  // Covariance of the fix for a right perturbation T_world_camera * Exp([rho; phi]) (translation
  // then rotation, camera frame), from the inliers' reprojection Jacobian with 1 px noise.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  int query_features = 0;
  int candidates_verified = 0;
  double extract_ms = 0.0;  // ORB extraction and quantisation.
  double search_ms = 0.0;   // Database query.
  double verify_ms = 0.0;   // Matching, PnP, gates.
  double refine_ms = 0.0;   // Refinement of an accepted fix on the local map.
};

class Relocaliser {
 public:
  Relocaliser(std::shared_ptr<const Vocabulary> vocabulary, RelocaliserOptions options);

  // Validates the keyframe (finite pose, one word per feature, words in the vocabulary).
  Status AddKeyframe(MapKeyframe keyframe);
  // From stored payloads ("orb-v1" features, "bow-v1" words). Words of another vocabulary, or
  // none, are recomputed from the descriptors (then *requantised is set when given).
  Status AddStoredKeyframe(const core::KeyframeRef& ref, const core::SE3& T_world_camera,
                           const core::Blob& features, const core::Blob& bow, std::string room,
                           bool* requantised = nullptr);
  size_t size() const { return keyframes_.size(); }
  const MapKeyframe& keyframe(size_t i) const { return keyframes_[i].keyframe; }
  const Vocabulary& vocabulary() const { return *vocabulary_; }
  const RelocaliserOptions& options() const { return options_; }

  // Thread-safe (const). Errors only for malformed input; a frame that cannot be localised is an
  // OK result with localised = false and the reason.
  StatusOr<RelocalisationResult> Localise(const RelocalisationQuery& query) const;
  // The same from features already extracted (with their 3D points in the camera frame) and
  // their words: e.g. a keyframe of the map being built, for loop closure.
  StatusOr<RelocalisationResult> LocaliseFeatures(
      const std::vector<Feature>& features, const std::vector<uint32_t>& words,
      const core::CameraIntrinsics& intrinsics,
      const std::optional<core::SE3>& prior_T_world_camera = std::nullopt,
      const std::string& room = {}) const;

 private:
  struct Entry {
    MapKeyframe keyframe;
    // (direct-index node, feature index), sorted; only features with a 3D point.
    std::vector<std::pair<uint32_t, uint32_t>> by_node;
  };
  struct Query;
  struct Match;
  struct Verified;
  // Localise / LocaliseFeatures after their input checks, with the query's camera model: the
  // steps below in turn.
  StatusOr<RelocalisationResult> LocaliseWith(const core::CameraModel& camera,
                                              const std::vector<Feature>& features,
                                              const std::vector<uint32_t>& words,
                                              const std::optional<core::SE3>& prior_T_world_camera,
                                              const std::string& room) const;
  // The places that look most alike (bag of words), within the prior's radius and the room.
  std::vector<PlaceDatabase::Candidate> FindCandidates(
      const std::vector<uint32_t>& words, const std::optional<core::SE3>& prior_T_world_camera,
      const std::string& room) const;
  // The query's features grouped by direct-index node, with their bearings.
  Query PrepareQuery(const core::CameraModel& camera, const std::vector<Feature>& features,
                     const std::vector<uint32_t>& words) const;
  // Descriptor matches of the query with one keyframe: nearest within the node, ratio test, one
  // query feature per map feature.
  std::vector<Match> MatchDescriptors(const Query& query, const Entry& entry) const;
  // PnP RANSAC on the matches, refinement, the query's depth against the fix, the gates.
  Verified Verify(const core::CameraModel& camera, const Query& query,
                  const PlaceDatabase::Candidate& candidate,
                  const std::vector<Match>& matches) const;
  // Adds matches from the map points of the keyframes near the fix, projected with it, and
  // refines the fix on all of them (ORB-SLAM's search in the local map).
  void RefineWithLocalMap(const core::CameraModel& camera, const std::vector<Feature>& features,
                          const std::vector<Eigen::Vector3d>& bearings,
                          const std::vector<uint8_t>& bearing_ok, Verified* fix) const;

  std::shared_ptr<const Vocabulary> vocabulary_;
  RelocaliserOptions options_;
  std::vector<Entry> keyframes_;
  PlaceDatabase database_;
};

}  // namespace exo::pipeline::place

#endif  // EXO_PIPELINE_PLACE_RELOCALISER_H_
