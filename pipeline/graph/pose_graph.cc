#include "pipeline/graph/pose_graph.h"

#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <numeric>
#include <string>

#include <ceres/autodiff_cost_function.h>
#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/problem.h>
#include <ceres/rotation.h>
#include <ceres/solver.h>
#include <ceres/types.h>
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

namespace exo::pipeline::graph {
namespace {

using Matrix6d = Eigen::Matrix<double, 6, 6>;

template <typename T>
using Vector3 = Eigen::Matrix<T, 3, 1>;

// A node's parameters: translation [x y z] then quaternion [qx qy qz qw] (Eigen's coefficient
// order, which ceres::EigenQuaternionManifold expects), as two parameter blocks.
using PoseParameters = std::array<double, 7>;

// The header's residual r for double or Jet. Ceres' quaternion-to-angle-axis is exact and
// differentiable at zero rotation and takes the shorter of q and -q.
template <typename T>
void BetweenResidual(const Eigen::Quaterniond& q_ab_measured, const Eigen::Vector3d& p_ab_measured,
                     const T* p_a_data, const T* q_a_data, const T* p_b_data, const T* q_b_data,
                     T* r) {
  const Eigen::Map<const Vector3<T>> p_a(p_a_data);
  const Eigen::Map<const Eigen::Quaternion<T>> q_a(q_a_data);
  const Eigen::Map<const Vector3<T>> p_b(p_b_data);
  const Eigen::Map<const Eigen::Quaternion<T>> q_b(q_b_data);
  const Eigen::Quaternion<T> q_a_inverse = q_a.conjugate();
  // T_a^-1 T_b, then E = T_ab_measured^-1 (T_a^-1 T_b).
  const Eigen::Quaternion<T> q_ab = q_a_inverse * q_b;
  const Vector3<T> p_ab = q_a_inverse * Vector3<T>(p_b - p_a);
  const Eigen::Quaternion<T> q_measured_inverse = q_ab_measured.conjugate().cast<T>();
  const Eigen::Quaternion<T> q_error = q_measured_inverse * q_ab;
  const Vector3<T> p_error = q_measured_inverse * Vector3<T>(p_ab - p_ab_measured.cast<T>());
  const T wxyz[4] = {q_error.w(), q_error.x(), q_error.y(), q_error.z()};
  r[0] = p_error.x();
  r[1] = p_error.y();
  r[2] = p_error.z();
  ceres::QuaternionToAngleAxis(wxyz, r + 3);
}

class BetweenCost {
 public:
  // sqrt_information: S with S^T S = W.
  BetweenCost(const core::SE3& T_ab_measured, const Matrix6d& sqrt_information)
      : q_ab_(T_ab_measured.rotation()),
        p_ab_(T_ab_measured.translation()),
        sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* p_a, const T* q_a, const T* p_b, const T* q_b, T* residual) const {
    Eigen::Matrix<T, 6, 1> r;
    BetweenResidual(q_ab_, p_ab_, p_a, q_a, p_b, q_b, r.data());
    Eigen::Map<Eigen::Matrix<T, 6, 1>> whitened(residual);
    whitened = sqrt_information_.cast<T>() * r;
    return true;
  }

 private:
  Eigen::Quaterniond q_ab_;
  Eigen::Vector3d p_ab_;
  Matrix6d sqrt_information_;
};

std::string RefName(const core::KeyframeRef& ref) {
  return std::to_string(ref.session_id) + "/" + std::to_string(ref.seq);
}

std::string EdgeName(size_t index, const core::GraphEdge& edge) {
  return "pose graph: edge " + std::to_string(index) + " (" + core::EdgeKindName(edge.kind) + " " +
         RefName(edge.from) + " -> " + RefName(edge.to) + ")";
}

bool IsRobustKind(core::EdgeKind kind) { return kind != core::EdgeKind::kOdometry; }

// S = L^T for W = L L^T, after checking W is finite, symmetric and positive definite.
StatusOr<Matrix6d> SqrtInformation(size_t index, const core::GraphEdge& edge) {
  const Matrix6d& W = edge.information;
  if (!W.allFinite())
    return InvalidArgumentError(EdgeName(index, edge) + ": information not finite");
  const double scale = W.cwiseAbs().maxCoeff();
  if ((W - W.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) {
    return InvalidArgumentError(EdgeName(index, edge) + ": information not symmetric");
  }
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eigen(W, Eigen::EigenvaluesOnly);
  const Eigen::LLT<Matrix6d> llt(W);
  if (eigen.info() != Eigen::Success || !(eigen.eigenvalues().minCoeff() > 0.0) ||
      llt.info() != Eigen::Success) {
    return InvalidArgumentError(EdgeName(index, edge) +
                                ": information not positive definite (smallest eigenvalue " +
                                std::to_string(eigen.eigenvalues().minCoeff()) + ")");
  }
  return Matrix6d(llt.matrixL().transpose());
}

// A validated edge: node indices and the whitening matrix.
struct IndexedEdge {
  size_t from = 0;
  size_t to = 0;
  Matrix6d sqrt_information;
};

StatusOr<std::vector<IndexedEdge>> ValidateGraph(const std::vector<PoseGraphNode>& nodes,
                                                 const std::vector<core::GraphEdge>& edges) {
  std::map<core::KeyframeRef, size_t> index_of;
  for (size_t i = 0; i < nodes.size(); ++i) {
    const std::string name =
        "pose graph: node " + std::to_string(i) + " (" + RefName(nodes[i].keyframe) + ")";
    if (!core::IsFinite(nodes[i].T_world_body))
      return InvalidArgumentError(name + ": pose not finite");
    if (!index_of.emplace(nodes[i].keyframe, i).second) {
      return InvalidArgumentError(name + ": keyframe already a node (node " +
                                  std::to_string(index_of[nodes[i].keyframe]) + ")");
    }
  }
  std::vector<IndexedEdge> indexed;
  indexed.reserve(edges.size());
  for (size_t k = 0; k < edges.size(); ++k) {
    const core::GraphEdge& edge = edges[k];
    const auto from = index_of.find(edge.from);
    const auto to = index_of.find(edge.to);
    if (from == index_of.end())
      return InvalidArgumentError(EdgeName(k, edge) + ": 'from' is no node");
    if (to == index_of.end()) return InvalidArgumentError(EdgeName(k, edge) + ": 'to' is no node");
    if (from->second == to->second) {
      return InvalidArgumentError(EdgeName(k, edge) + ": joins a node to itself");
    }
    if (!core::IsFinite(edge.T_from_to)) {
      return InvalidArgumentError(EdgeName(k, edge) + ": measurement not finite");
    }
    EXO_ASSIGN_OR_RETURN(Matrix6d sqrt_information, SqrtInformation(k, edge));
    indexed.push_back({from->second, to->second, sqrt_information});
  }
  return indexed;
}

// Union-find over node indices.
class Components {
 public:
  explicit Components(size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0); }
  size_t Find(size_t i) {
    while (parent_[i] != i) i = parent_[i] = parent_[parent_[i]];
    return i;
  }
  // The smaller index becomes the root, so a component's root is its first node.
  void Join(size_t a, size_t b) {
    a = Find(a);
    b = Find(b);
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }

 private:
  std::vector<size_t> parent_;
};

struct SolveStats {
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int iterations = 0;
  bool converged = true;
};

// One Ceres solve over the active edges, updating `params` in place.
StatusOr<SolveStats> Solve(const std::vector<PoseGraphNode>& nodes,
                           const std::vector<core::GraphEdge>& edges,
                           const std::vector<IndexedEdge>& indexed, const std::vector<bool>& active,
                           const PoseGraphOptions& options, std::vector<PoseParameters>* params) {
  // The problem borrows the manifold and loss, shared by all blocks.
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  ceres::EigenQuaternionManifold quaternion_manifold;
  std::unique_ptr<ceres::LossFunction> loss;
  if (options.robust_loss_scale > 0.0) {
    // Ceres' CauchyLoss(a) is rho(s) = a^2 log(1 + s / a^2).
    loss = std::make_unique<ceres::CauchyLoss>(options.robust_loss_scale);
  }

  Components components(nodes.size());
  std::vector<bool> in_problem(nodes.size(), false);
  for (size_t k = 0; k < edges.size(); ++k) {
    if (!active[k]) continue;
    const IndexedEdge& e = indexed[k];
    for (const size_t i : {e.from, e.to}) {
      if (in_problem[i]) continue;
      in_problem[i] = true;
      problem.AddParameterBlock((*params)[i].data(), 3);
      problem.AddParameterBlock((*params)[i].data() + 3, 4, &quaternion_manifold);
    }
    components.Join(e.from, e.to);
    auto* cost = new ceres::AutoDiffCostFunction<BetweenCost, 6, 3, 4, 3, 4>(
        new BetweenCost(edges[k].T_from_to, e.sqrt_information));
    problem.AddResidualBlock(cost, IsRobustKind(edges[k].kind) ? loss.get() : nullptr,
                             (*params)[e.from].data(), (*params)[e.from].data() + 3,
                             (*params)[e.to].data(), (*params)[e.to].data() + 3);
  }
  if (problem.NumResidualBlocks() == 0) return SolveStats{};

  std::vector<bool> anchored(nodes.size(), false);  // By component root.
  for (size_t i = 0; i < nodes.size(); ++i) {
    if (in_problem[i] && nodes[i].fixed) anchored[components.Find(i)] = true;
  }
  for (size_t i = 0; i < nodes.size(); ++i) {
    if (!in_problem[i]) continue;
    const bool gauge = components.Find(i) == i && !anchored[i];
    if (nodes[i].fixed || gauge) {
      problem.SetParameterBlockConstant((*params)[i].data());
      problem.SetParameterBlockConstant((*params)[i].data() + 3);
    }
  }

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)) {
    solver_options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  } else if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::EIGEN_SPARSE)) {
    solver_options.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
  } else {
    solver_options.linear_solver_type = ceres::DENSE_QR;
  }
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.num_threads = options.num_threads;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  if (!summary.IsSolutionUsable()) {
    return InternalError("pose graph: Ceres failed: " + summary.message);
  }
  SolveStats stats;
  stats.initial_cost = summary.initial_cost;
  stats.final_cost = summary.final_cost;
  stats.iterations = static_cast<int>(summary.iterations.size()) - 1;  // [0] is the start.
  stats.converged = summary.termination_type == ceres::CONVERGENCE;
  return stats;
}

core::SE3 ToSE3(const PoseParameters& p) {
  return core::SE3(Eigen::Quaterniond(p[6], p[3], p[4], p[5]), Eigen::Vector3d(p[0], p[1], p[2]));
}

core::Vector6d Residual(const core::SE3& T_ab, const PoseParameters& a, const PoseParameters& b) {
  core::Vector6d r;
  BetweenResidual(T_ab.rotation(), T_ab.translation(), a.data(), a.data() + 3, b.data(),
                  b.data() + 3, r.data());
  return r;
}

}  // namespace

Status PoseGraphOptions::Validate() const {
  if (!std::isfinite(robust_loss_scale) || robust_loss_scale < 0.0) {
    return InvalidArgumentError("pose graph: robust_loss_scale must be finite and >= 0");
  }
  if (std::isnan(outlier_chi2_gate) || outlier_chi2_gate <= 0.0) {
    return InvalidArgumentError("pose graph: outlier_chi2_gate must be > 0");
  }
  if (max_rejection_rounds < 0) {
    return InvalidArgumentError("pose graph: max_rejection_rounds must be >= 0");
  }
  if (max_iterations < 1) return InvalidArgumentError("pose graph: max_iterations must be >= 1");
  if (!(function_tolerance > 0.0)) {
    return InvalidArgumentError("pose graph: function_tolerance must be > 0");
  }
  if (num_threads < 1) return InvalidArgumentError("pose graph: num_threads must be >= 1");
  return Status::Ok();
}

core::Vector6d EdgeResidual(const core::SE3& T_from_to_measured, const core::SE3& T_world_from,
                            const core::SE3& T_world_to) {
  auto params = [](const core::SE3& T) {
    const Eigen::Vector3d& p = T.translation();
    const Eigen::Quaterniond& q = T.rotation();
    return PoseParameters{p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()};
  };
  return Residual(T_from_to_measured, params(T_world_from), params(T_world_to));
}

StatusOr<PoseGraphResult> OptimizePoseGraph(const std::vector<PoseGraphNode>& nodes,
                                            const std::vector<core::GraphEdge>& edges,
                                            const PoseGraphOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_ASSIGN_OR_RETURN(const std::vector<IndexedEdge> indexed, ValidateGraph(nodes, edges));

  std::vector<PoseParameters> params(nodes.size());
  for (size_t i = 0; i < nodes.size(); ++i) {
    const Eigen::Vector3d& p = nodes[i].T_world_body.translation();
    const Eigen::Quaterniond& q = nodes[i].T_world_body.rotation();
    params[i] = {p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()};
  }

  const std::vector<PoseParameters> initial = params;

  PoseGraphResult result;
  result.edges.resize(edges.size());
  std::vector<bool> active(edges.size(), true);
  auto chi2 = [&](size_t k) {
    const IndexedEdge& e = indexed[k];
    return (e.sqrt_information * Residual(edges[k].T_from_to, params[e.from], params[e.to]))
        .squaredNorm();
  };

  EXO_ASSIGN_OR_RETURN(SolveStats stats, Solve(nodes, edges, indexed, active, options, &params));
  result.initial_cost = stats.initial_cost;
  result.solves = 1;
  result.iterations = stats.iterations;
  for (int round = 0; round < options.max_rejection_rounds; ++round) {
    bool rejected = false;
    for (size_t k = 0; k < edges.size(); ++k) {
      if (active[k] && IsRobustKind(edges[k].kind) && chi2(k) > options.outlier_chi2_gate) {
        active[k] = false;
        rejected = true;
      }
    }
    if (!rejected) break;
    EXO_ASSIGN_OR_RETURN(stats, Solve(nodes, edges, indexed, active, options, &params));
    ++result.solves;
    result.iterations += stats.iterations;
  }
  result.final_cost = stats.final_cost;
  result.converged = stats.converged;

  for (size_t k = 0; k < edges.size(); ++k) {
    result.edges[k] = {active[k], chi2(k)};
    if (!active[k]) ++result.rejected_edges;
  }
  result.poses.reserve(nodes.size());
  for (size_t i = 0; i < nodes.size(); ++i) {
    // A node that did not move (fixed, gauge, or in no edge) keeps its input pose bit for bit,
    // without the renormalisation of ToSE3.
    result.poses.push_back(
        {nodes[i].keyframe, params[i] == initial[i] ? nodes[i].T_world_body : ToSE3(params[i])});
  }
  result.solve_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace exo::pipeline::graph
