// Relative pose error (RPE): the drift of an estimated trajectory over a fixed time or a fixed
// travelled distance, independent of where the estimate's world frame is.
//
// Definition (Sturm et al., "A Benchmark for the Evaluation of RGB-D SLAM Systems", IROS 2012,
// eq. 1-2). With ground-truth poses Q and estimated poses P (T_world_body), paired by timestamp,
// the error of a pair (i, j) is
//
//   E_ij = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j),
//
// the estimated motion from i to j seen from the true one. We report over all selected pairs
//   translation error  |trans(E_ij)| [m]: equals |t(P_i^-1 P_j) - t(Q_i^-1 Q_j)|, the difference
//                      of the two relative translations expressed in body frame i;
//   rotation error     angle(rot(E_ij)) [deg], in [0, 180];
// as RMSE (Sturm et al.'s headline number, and the one the Exosense paper's RPE tables report),
// mean, median (mean of the two middle values for an even count, like numpy.median) and max.
//
// Pair selection (which j for a start i):
// - Fixed time delta (TUM's `evaluate_rpe.py --fixed_delta --delta D --delta_unit s`): for every
//   associated pose i, j is the later associated pose whose estimate timestamp is nearest to
//   t_i + D. TUM's script drops a pair when that nearest pose is the last one of the file; we
//   instead drop it when |t_j - (t_i + D)| exceeds a tolerance (default: half the median spacing of
//   the associated poses), which also drops pairs across recording gaps.
// - Fixed travelled distance ("RPE at 1 m / 5 m", as in the Exosense paper's Exp. B): the path
//   length s_k is accumulated over the associated ground-truth positions (chords between them, as
//   KITTI's devkit `trajectoryDistances` and rpg_trajectory_evaluation's
//   `get_distance_from_start` do). For every associated pose i (or every `start_stride`-th one;
//   KITTI's devkit uses every 10th frame) j is the later pose whose s_j - s_i is nearest to d,
//   accepted only within `max_distance_difference` * d of it -- the rule of
//   rpg_trajectory_evaluation's `compute_comparison_indices_length` (Zhang & Scaramuzza, "A
//   Tutorial on Quantitative Trajectory Evaluation for Visual(-Inertial) Odometry", IROS 2018) with
//   its default 0.2 * d; OpenVINS's ov_eval uses the same nearest rule with a fixed 0.5 m. (KITTI's
//   devkit instead takes the first frame with s_j > s_i + d.) Distance mode also reports the
//   translation error as a percentage of the nominal distance d (rpg's `rel_trans_perc`, KITTI's
//   t_err / len) and the mean rotation error per metre (KITTI's r_err / len).
//
// How the tools compose the error: KITTI's devkit computes E_ij^-1, rpg and ov_eval rotate E_ij
// into the world frame; neither changes the two norms above. TUM's evaluate_rpe.py computes
// (P_i^-1 P_j)(Q_i^-1 Q_j)^-1 instead: the same rotation angle, but with (R_P, t_P) = P_i^-1 P_j
// and (R_Q, t_Q) = Q_i^-1 Q_j a translation |t_P - R_P R_Q^T t_Q| that also contains the rotation
// error; we follow the paper's formula. TUM's
// script associates with a tolerance of twice the median ground-truth period; we use ATE's.
//
// Scale: for an estimate with unknown scale (monocular), set `estimate_scale` (e.g. the Sim3 scale
// from ComputeAte) and the estimated relative translations are multiplied by it, as TUM's
// `--scale` and rpg's `scale` do. A rigid change of the estimate's world frame never changes RPE,
// so no alignment is needed otherwise.
#ifndef EXO_EVAL_RPE_H_
#define EXO_EVAL_RPE_H_

#include <cstddef>
#include <vector>

#include "core/status.h"
#include "core/trajectory.h"

namespace exo::eval {

struct RpeOptions {
  // Association of estimated with ground-truth poses, as for ATE. Default: 20 ms (TUM's tool).
  double max_time_difference_s = 0.02;
  // Multiplies the estimated relative translations. Default: 1 (metric estimate).
  double estimate_scale = 1.0;
  // Time mode: how far t_j may be from t_i + delta. 0 = automatic: half the median time between
  // consecutive associated poses. Default: 0.
  double time_tolerance_s = 0.0;
  // Distance mode: how far s_j - s_i may be from d, as a fraction of d. Default: 0.2 (rpg).
  double max_distance_difference = 0.2;
  // Every `start_stride`-th associated pose starts a pair (both modes). Default: 1 (every pose).
  int start_stride = 1;

  // InvalidArgument naming the field when a value is negative, non-finite or out of range.
  Status Validate() const;
};

enum class RpeMode { kTime, kDistance };

// One evaluated pair, indices into the associated poses (in estimate order).
struct RpePair {
  size_t i = 0, j = 0;
  double t_i_s = 0.0, t_j_s = 0.0;  // Estimate timestamps.
  double gt_distance_m = 0.0;       // Ground-truth path length from i to j.
  double translation_error_m = 0.0;
  double rotation_error_deg = 0.0;
};

struct RpeStats {
  double rmse = 0.0;
  double mean = 0.0;
  double median = 0.0;
  double max = 0.0;
};

struct RpeResult {
  RpeMode mode = RpeMode::kTime;
  double delta = 0.0;     // Seconds (kTime) or metres (kDistance).
  size_t associated = 0;  // Poses associated by timestamp.
  RpeStats translation_m;
  RpeStats rotation_deg;
  // Distance mode only (0 in time mode): 100 * translation error / d, as RMSE and mean; and the
  // mean rotation error divided by d.
  double translation_rmse_percent = 0.0;
  double translation_mean_percent = 0.0;
  double rotation_mean_deg_per_m = 0.0;
  std::vector<RpePair> pairs;  // In order of i.

  size_t pair_count() const { return pairs.size(); }
};

// RPE over pairs `delta_s` seconds apart. Fails with InvalidArgument when the options or delta are
// invalid, when fewer than 2 poses associate, or when no pair is found (delta longer than the
// associated time span, or the tolerance too tight); the message gives the numbers.
StatusOr<RpeResult> ComputeRpeAtTimeDelta(const core::Trajectory& groundtruth,
                                          const core::Trajectory& estimate, double delta_s,
                                          const RpeOptions& options = {});

// RPE over pairs `distance_m` metres apart along the ground-truth path. Fails as above, and when
// the distance is longer than the associated ground-truth path (the message gives its length).
StatusOr<RpeResult> ComputeRpeAtDistance(const core::Trajectory& groundtruth,
                                         const core::Trajectory& estimate, double distance_m,
                                         const RpeOptions& options = {});

// Path length of the trajectory [m]: the sum of distances between consecutive positions.
double PathLength(const core::Trajectory& trajectory);

}  // namespace exo::eval

#endif  // EXO_EVAL_RPE_H_
