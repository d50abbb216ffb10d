// The estimator's visual factor: a world point seen by one camera from a body pose, with analytic
// Jacobians (the window solves spent most of their time in automatic differentiation of it).
//
// Parameter blocks: the pose [tx ty tz qx qy qz qw] of T_world_body (Eigen's coefficient order,
// on NewPoseManifold) and the point [x y z] in the world. Residual: the predicted unit bearing
// projected on the tangent plane of the measured one, times bearing_weight (pixels / sigma; valid
// for any field of view, unlike image-plane errors beyond 90 degrees); with a depth, a third
// residual (z_predicted - z_measured) * depth_weight. The Jacobians are those of exactly this
// expression in the ambient coordinates (the quaternion's rotation written as Eigen evaluates it),
// so they equal what ceres::AutoDiffCostFunction would compute.
#ifndef EXO_PIPELINE_ODOMETRY_INTERNAL_OBSERVATION_COST_H_
#define EXO_PIPELINE_ODOMETRY_INTERNAL_OBSERVATION_COST_H_

#include <Eigen/Core>

#include "core/se3.h"

namespace ceres {
class CostFunction;
}  // namespace ceres

namespace exo::pipeline::internal {

// The tangent-plane basis the residual uses for a measured unit bearing.
Eigen::Matrix<double, 3, 2> TangentBasis(const Eigen::Vector3d& bearing);

// depth_m: NaN without a depth measurement (two residuals), else three. The caller owns the
// result (a ceres::Problem takes ownership).
ceres::CostFunction* NewObservationCost(const Eigen::Vector3d& bearing, double depth_m,
                                        const core::SE3& T_camera_body, double bearing_weight,
                                        double depth_weight);

}  // namespace exo::pipeline::internal

#endif  // EXO_PIPELINE_ODOMETRY_INTERNAL_OBSERVATION_COST_H_
