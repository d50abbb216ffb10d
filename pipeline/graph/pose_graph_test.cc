// Unit tests of the pose graph on hand-made graphs: exact convergence of a single edge, a square
// route with simulated odometry drift closed by a correct loop and disturbed by a wrong one, fixed
// nodes and gauges, the odometry drift model, and bad inputs.
#include "pipeline/graph/pose_graph.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "pipeline/graph/loop_closer.h"
#include "pipeline/graph/odometry_edges.h"

namespace exo::pipeline::graph {
namespace {

using core::EdgeKind;
using core::GraphEdge;
using core::KeyframeRef;
using core::SE3;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

SE3 Pose(double x, double y, double z, double yaw_rad) {
  return SE3(Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ())),
             Eigen::Vector3d(x, y, z));
}

KeyframeRef Ref(int32_t seq, int64_t session = 1) { return {session, seq}; }

GraphEdge Edge(EdgeKind kind, KeyframeRef from, KeyframeRef to, const SE3& T_from_to,
               double sigma_t_m, double sigma_r_rad) {
  GraphEdge e;
  e.kind = kind;
  e.from = from;
  e.to = to;
  e.T_from_to = T_from_to;
  e.information.setZero();
  e.information.diagonal().head<3>().setConstant(1.0 / (sigma_t_m * sigma_t_m));
  e.information.diagonal().tail<3>().setConstant(1.0 / (sigma_r_rad * sigma_r_rad));
  return e;
}

double PositionDistance(const SE3& a, const SE3& b) {
  return (a.translation() - b.translation()).norm();
}

TEST(PoseGraphTest, TwoNodesConvergeToTheMeasurement) {
  const SE3 T_world_0 = Pose(1.0, 2.0, 0.5, 0.3);
  const SE3 measured = SE3::Exp((core::Vector6d() << 0.8, -0.3, 0.1, 0.05, -0.02, 0.4).finished());
  // Node 1 starts 0.5 m and ~11 degrees away from where the edge puts it.
  const std::vector<PoseGraphNode> nodes = {{Ref(0), T_world_0},
                                            {Ref(1), Pose(1.5, 2.5, 0.0, 0.9)}};
  const std::vector<GraphEdge> edges = {
      Edge(EdgeKind::kOdometry, Ref(0), Ref(1), measured, 0.01, 0.01)};
  auto result = OptimizePoseGraph(nodes, edges);
  EXO_ASSERT_OK(result);
  ASSERT_EQ(result->poses.size(), 2u);
  // Node 0 is the gauge: returned bit for bit.
  EXPECT_TRUE(result->poses[0].T_world_body.IsApprox(T_world_0, 0.0));
  EXPECT_EQ(result->poses[1].keyframe, Ref(1));
  // Ceres stops once a step is below its parameter tolerance, 1e-8 relative to |x| (~3 here);
  // Levenberg-Marquardt's damping shrinks the last steps geometrically, so the error left is of
  // the order of that step: 1e-7 m / rad (measured 2.6e-9 m).
  const SE3 expected = T_world_0 * measured;
  EXPECT_LT(PositionDistance(result->poses[1].T_world_body, expected), 1e-7);
  EXPECT_LT(core::RotationAngle(result->poses[1].T_world_body.rotation().conjugate() *
                                expected.rotation()),
            1e-7);
  EXPECT_LT(result->edges[0].chi2, 1e-9);  // (1e-7 / 0.01)^2 * 6 = 6e-10.
  EXPECT_TRUE(result->edges[0].accepted);
  EXPECT_GT(result->initial_cost, 1e3);  // 0.5 m at 1 cm sigma: 0.5 * 50^2 = 1250 at least.
  EXPECT_LT(result->final_cost, 1e-9);   // chi2 / 2.
  EXPECT_EQ(result->solves, 1);
  EXPECT_GT(result->iterations, 0);
  EXPECT_TRUE(result->converged);
}

TEST(PoseGraphTest, EdgeResidualIsTheTangentErrorToFirstOrder) {
  // T_world_b = T_world_a * T_ab * Exp(xi): the residual must be xi (translation then rotation,
  // core/map_sink.h's convention) up to second-order terms, ~|xi|^2 = 1e-6 here.
  const SE3 T_world_a = Pose(0.2, -1.0, 0.3, 1.1);
  const SE3 T_ab = SE3::Exp((core::Vector6d() << 1.0, 0.5, -0.2, 0.1, 0.2, -0.7).finished());
  const core::Vector6d xi = (core::Vector6d() << 4e-4, -6e-4, 2e-4, 3e-4, -5e-4, 8e-4).finished();
  const core::Vector6d r = EdgeResidual(T_ab, T_world_a, T_world_a * T_ab * SE3::Exp(xi));
  EXPECT_LT((r - xi).norm(), 1e-6) << r.transpose();
  // The rotation part is exact (LogSO3 of the rotation error).
  EXPECT_LT((r.tail<3>() - xi.tail<3>()).norm(), 1e-12);
}

// A square route of 8 m sides walked once, keyframes every 0.5 m (64 edges, node 64 back at the
// start), with odometry drawn from the drift model it is given to the graph with plus a constant
// heading bias: the kind of drift visual-inertial odometry has from a gyro bias.
class SquareRouteTest : public ::testing::Test {
 protected:
  static constexpr int kEdges = 64;
  static constexpr double kSpacingM = 0.5;

  void SetUp() override {
    // Per edge: 0.005 + 0.02 * 0.5 = 0.015 m, 0.001 + 0.01 * 0.5 = 0.006 rad (0.34 degrees).
    model_ = {.translation_sigma_m = 0.005,
              .translation_sigma_per_m = 0.02,
              .rotation_sigma_rad = 0.001,
              .rotation_sigma_per_m = 0.01,
              .rotation_sigma_per_rad = 0.0};
    for (int i = 0; i <= kEdges; ++i) {
      const int side = (i / 16) % 4;
      const double s = (i % 16) * kSpacingM;
      const double x[4] = {s, 8.0, 8.0 - s, 0.0};
      const double y[4] = {0.0, s, 8.0, 8.0 - s};
      truth_.push_back(Pose(x[side], y[side], 0.0, side * M_PI / 2));
    }
    MakeOdometry(7, 1.0, kHeadingBiasRad);
  }

  // Heading bias per edge: 0.0008 rad, 0.051 rad (2.9 degrees) over the lap, about the 1-sigma
  // heading drift the model allows (0.006 rad * sqrt(64) = 0.048 rad).
  static constexpr double kHeadingBiasRad = 0.0008;

  // Odometry = truth * Exp(noise): white noise of `noise_fraction` times the model's sigma
  // (seeded) plus a heading bias per edge.
  void MakeOdometry(unsigned seed, double noise_fraction, double heading_bias_rad) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> normal;
    odometry_ = {{Ref(0), truth_[0]}};
    for (int i = 1; i <= kEdges; ++i) {
      const SE3 T_true = truth_[i - 1].Inverse() * truth_[i];
      const Matrix6d info = OdometryInformation(T_true, model_);
      core::Vector6d noise;
      for (int k = 0; k < 6; ++k) noise(k) = noise_fraction * normal(rng) / std::sqrt(info(k, k));
      noise(5) += heading_bias_rad;
      const SE3 T_measured = T_true * SE3::Exp(noise);
      odometry_.push_back({Ref(i), odometry_.back().T_world_body * T_measured});
    }
    auto edges = MakeOdometryEdges(odometry_, model_);
    EXO_ASSERT_OK(edges);
    odometry_edges_ = *edges;
  }

  // ATE of odometry alone over ATE with the loop from the last node to the first.
  double LoopAteGain() {
    std::vector<GraphEdge> edges = odometry_edges_;
    edges.push_back(Loop(kEdges, 0));
    auto result = OptimizePoseGraph(odometry_, edges);
    EXPECT_TRUE(result.ok() && result->edges.back().accepted);
    return result.ok() ? Ate(odometry_) / Ate(result->poses) : 0.0;
  }

  // RMSE of the position error against the ground truth, without alignment: node 0 starts at
  // its true pose and is the gauge, so the graph and the truth share their frame.
  double Ate(const std::vector<core::VersionContent::Pose>& poses) const {
    double sum = 0.0;
    for (size_t i = 0; i < poses.size(); ++i) {
      sum += std::pow(PositionDistance(poses[i].T_world_body, truth_[i]), 2);
    }
    return std::sqrt(sum / static_cast<double>(poses.size()));
  }
  double Ate(const std::vector<PoseGraphNode>& nodes) const {
    std::vector<core::VersionContent::Pose> poses;
    for (const PoseGraphNode& n : nodes) poses.push_back({n.keyframe, n.T_world_body});
    return Ate(poses);
  }

  // A loop edge from node `from` to node `to` measuring their true relative pose (place
  // recognition plus PnP: 2 cm, 0.5 degrees), displaced by `offset_m` along x of `from`.
  GraphEdge Loop(int from, int to, double offset_m = 0.0) const {
    const SE3 T_true = truth_[from].Inverse() * truth_[to];
    return Edge(EdgeKind::kLoop, Ref(from), Ref(to),
                SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(offset_m, 0, 0)) * T_true, 0.02,
                0.5 * M_PI / 180);
  }

  static double MaxDistance(const std::vector<core::VersionContent::Pose>& a,
                            const std::vector<core::VersionContent::Pose>& b) {
    double d = 0.0;
    for (size_t i = 0; i < a.size(); ++i) {
      d = std::max(d, PositionDistance(a[i].T_world_body, b[i].T_world_body));
    }
    return d;
  }

  OdometryEdgeOptions model_;
  std::vector<SE3> truth_;
  std::vector<PoseGraphNode> odometry_;
  std::vector<GraphEdge> odometry_edges_;
};

TEST_F(SquareRouteTest, OdometryOnlyKeepsTheOdometry) {
  auto result = OptimizePoseGraph(odometry_, odometry_edges_);
  EXO_ASSERT_OK(result);
  // A chain has zero residual at the odometry poses, so Ceres takes no step; 1e-9 m: rounding of
  // the edges' T_from^-1 T_to only.
  for (size_t i = 0; i < odometry_.size(); ++i) {
    EXPECT_LT(PositionDistance(result->poses[i].T_world_body, odometry_[i].T_world_body), 1e-9);
  }
}

TEST_F(SquareRouteTest, CorrectLoopRemovesSystematicDrift) {
  // Drift mostly systematic, as visual-inertial odometry's over a loop (a gyro bias turning the
  // heading): a heading bias of 0.0016 rad per edge (5.9 degrees over the lap, 2 sigma of the
  // model) plus white noise at 0.1 of the model's sigma.
  MakeOdometry(7, 0.1, 2 * kHeadingBiasRad);
  std::vector<GraphEdge> edges = odometry_edges_;
  edges.push_back(Loop(kEdges, 0));  // Back at the start.
  auto result = OptimizePoseGraph(odometry_, edges);
  EXO_ASSERT_OK(result);
  const double ate_odometry = Ate(odometry_);
  const double ate_graph = Ate(result->poses);
  std::printf("systematic drift: ATE odometry %.4f m, with the loop %.4f m (%.1fx), chi2 %.2f\n",
              ate_odometry, ate_graph, ate_odometry / ate_graph, result->edges.back().chi2);
  EXPECT_TRUE(result->edges.back().accepted);
  EXPECT_EQ(result->rejected_edges, 0u);
  // Issue 7's loop-closure target is "ATE at least 3x lower than odometry alone". Measured over
  // seeds 1-20 at this drift: 11.3x to 33.5x (mean 23.7x; the bias alone: 27x). 10x: below the
  // worst seed.
  EXPECT_GT(ate_odometry / ate_graph, 10.0);
  // The odometry ends 0.61 m from the start; the loop pins node 64 to node 0 within its 2 cm
  // sigma plus the share the chain takes: 5 cm.
  EXPECT_LT(PositionDistance(result->poses[kEdges].T_world_body, result->poses[0].T_world_body),
            0.05);
}

TEST_F(SquareRouteTest, CorrectLoopReducesRandomWalkDriftLess) {
  // Drift as white noise at the model's full sigma, no bias. One loop closure fixes the ends of
  // a random walk, not its middle (a Brownian bridge: for a position random walk the RMSE falls
  // by only sqrt(3)). Measured over seeds 1-20: 1.49x to 4.65x, mean 2.55x; this seed: see the
  // printout. So issue 7's 3x target needs drift that is mostly systematic or several loops.
  MakeOdometry(7, 1.0, 0.0);
  const double gain = LoopAteGain();
  std::printf("random-walk drift: ATE gain %.2fx\n", gain);
  EXPECT_GT(gain, 1.3);  // Below the worst of 20 seeds (1.49x).
}

TEST_F(SquareRouteTest, WrongLoopIsRejectedAndDoesNotBendTheMap) {
  auto baseline = OptimizePoseGraph(odometry_, odometry_edges_);
  EXO_ASSERT_OK(baseline);
  // Nodes 24 and 40 (corners (8, 8) side and (0, 8) side, 16 edges apart): the loop claims them
  // 2 m from where they are. The odometry between them is good to ~0.1 m (16 edges of 1.5 cm
  // and 0.34 degrees), so the claim is ~20 sigma off.
  std::vector<GraphEdge> edges = odometry_edges_;
  edges.push_back(Loop(40, 24, 2.0));
  auto result = OptimizePoseGraph(odometry_, edges);
  EXO_ASSERT_OK(result);
  EXPECT_FALSE(result->edges.back().accepted);
  EXPECT_EQ(result->rejected_edges, 1u);
  // 2 m at 2 cm sigma: chi2 ~ 100^2 = 1e4, far past the 22.5 gate.
  EXPECT_GT(result->edges.back().chi2, 1e3);
  EXPECT_EQ(result->solves, 2);
  // Re-solved without the edge: the chain again, up to the solver's tolerance. "A few mm" from
  // the task; measured 3.3e-8 m. (The Cauchy loss alone, without the gate, leaves the map bent
  // by 8.6 cm here: the gate is what makes this exact.)
  EXPECT_LT(MaxDistance(result->poses, baseline->poses), 0.003);
}

TEST_F(SquareRouteTest, WrongLoopBesideACorrectOne) {
  std::vector<GraphEdge> correct = odometry_edges_;
  correct.push_back(Loop(kEdges, 0));
  auto baseline = OptimizePoseGraph(odometry_, correct);
  EXO_ASSERT_OK(baseline);
  std::vector<GraphEdge> edges = correct;
  edges.push_back(Loop(40, 24, 2.0));
  PoseGraphOptions no_gate;
  no_gate.outlier_chi2_gate = std::numeric_limits<double>::infinity();
  auto robust_only = OptimizePoseGraph(odometry_, edges, no_gate);
  auto result = OptimizePoseGraph(odometry_, edges);
  ASSERT_TRUE(result.ok() && robust_only.ok());
  EXPECT_TRUE(result->edges[kEdges].accepted);  // The correct loop.
  EXPECT_FALSE(result->edges[kEdges + 1].accepted);
  EXPECT_EQ(result->rejected_edges, 1u);
  const double with_gate_m = MaxDistance(result->poses, baseline->poses);
  const double robust_only_m = MaxDistance(robust_only->poses, baseline->poses);
  std::printf("wrong loop beside a correct one: max displacement %.2g m (Cauchy only: %.2g m)\n",
              with_gate_m, robust_only_m);
  // Gated: the graph of the correct loop alone, up to the solver's tolerance (re-solved from the
  // bent poses; measured 2.8e-6 m); 3 mm as above.
  EXPECT_LT(with_gate_m, 0.003);
  // Even without the gate, the Cauchy loss keeps the 2 m error to millimetres here (measured
  // 8.4 mm, 8.6 cm without the correct loop; plain least squares moves the map by 2.1 m, see
  // the next test). 5 cm: well below plain least squares, above the measured value.
  EXPECT_LT(robust_only_m, 0.05);
}

TEST_F(SquareRouteTest, WithoutRobustLossAWrongLoopBendsTheMap) {
  // The reason for the robust loss and the gate: plain least squares follows the wrong loop.
  std::vector<GraphEdge> edges = odometry_edges_;
  edges.push_back(Loop(40, 24, 2.0));
  PoseGraphOptions plain;
  plain.robust_loss_scale = 0.0;
  plain.max_rejection_rounds = 0;
  auto result = OptimizePoseGraph(odometry_, edges, plain);
  EXO_ASSERT_OK(result);
  EXPECT_TRUE(result->edges.back().accepted);
  auto baseline = OptimizePoseGraph(odometry_, odometry_edges_);
  EXO_ASSERT_OK(baseline);
  // The loop's 2 cm sigma against ~0.1 m of odometry: the chain takes most of the 2 m (measured
  // 2.12 m at the worst node; > 1 m).
  EXPECT_GT(MaxDistance(result->poses, baseline->poses), 1.0);
}

TEST(PoseGraphTest, FixedNodesDoNotMove) {
  // A prior map (session 1, fixed) and a new session (2) tied to it by two inter-session edges
  // that disagree with the new session's odometry by 10 cm.
  std::vector<PoseGraphNode> nodes;
  for (int i = 0; i < 3; ++i) nodes.push_back({Ref(i, 1), Pose(i, 0, 0, 0), true});
  for (int i = 0; i < 3; ++i) nodes.push_back({Ref(i, 2), Pose(i + 0.1, 1.0, 0, 0.01)});
  auto edges = MakeOdometryEdges(nodes);
  EXO_ASSERT_OK(edges);
  ASSERT_EQ(edges->size(), 4u);  // Two per session, none between them.
  edges->push_back(
      Edge(EdgeKind::kInterSession, Ref(0, 1), Ref(0, 2), Pose(0, 1, 0, 0), 0.02, 0.01));
  edges->push_back(
      Edge(EdgeKind::kInterSession, Ref(2, 1), Ref(2, 2), Pose(0, 1, 0, 0), 0.02, 0.01));
  auto result = OptimizePoseGraph(nodes, *edges);
  EXO_ASSERT_OK(result);
  for (int i = 0; i < 3; ++i) {
    // Bit for bit: the prior map's poses are not re-estimated.
    EXPECT_TRUE(result->poses[i].T_world_body.IsApprox(nodes[i].T_world_body, 0.0));
  }
  // Session 2 follows the prior map: its first node moves most of the 10 cm towards (0, 1, 0)
  // (odometry sigma ~3 cm per 1 m edge against 2 cm inter-session edges): at least 5 cm.
  EXPECT_GT(PositionDistance(result->poses[3].T_world_body, nodes[3].T_world_body), 0.05);
  EXPECT_LT(PositionDistance(result->poses[3].T_world_body, Pose(0, 1, 0, 0)), 0.02);
  EXPECT_EQ(result->rejected_edges, 0u);
}

TEST(PoseGraphTest, WrongInterSessionEdgeIsRejected) {
  // A prior map (fixed) and a new session joined by three inter-session edges, one of them 1.5 m
  // off: it is rejected, the other two place the new session, which then matches them.
  std::vector<PoseGraphNode> nodes;
  for (int i = 0; i < 5; ++i) nodes.push_back({Ref(i, 1), Pose(0.3 * i, 0, 0, 0), true});
  for (int i = 0; i < 5; ++i) nodes.push_back({Ref(i, 2), Pose(0.3 * i + 0.05, 0.02, 0, 0)});
  auto edges = MakeOdometryEdges(nodes);
  EXO_ASSERT_OK(edges);
  for (int i : {0, 2, 4}) {
    const SE3 T = i == 2 ? Pose(1.5, 0, 0, 0) : SE3();
    edges->push_back(Edge(EdgeKind::kInterSession, Ref(i, 1), Ref(i, 2), T, 0.02, 0.01));
  }
  auto result = OptimizePoseGraph(nodes, *edges);
  EXO_ASSERT_OK(result);
  const size_t n = edges->size();
  EXPECT_TRUE(result->edges[n - 3].accepted);
  EXPECT_FALSE(result->edges[n - 2].accepted);
  EXPECT_TRUE(result->edges[n - 1].accepted);
  // Session 2 lands on session 1: the two good edges agree exactly (zero offset) and the
  // odometry is consistent with them, so the solution is exact up to the solver (1e-7 m).
  for (int i = 0; i < 5; ++i) {
    EXPECT_LT(PositionDistance(result->poses[5 + i].T_world_body, nodes[i].T_world_body), 1e-7);
  }
}

TEST(PoseGraphTest, QuaternionSignDoesNotMatter) {
  // q and -q are one rotation: an edge given either way yields the same solution.
  const SE3 measured = Pose(1, 0.5, 0, 2.5);
  const SE3 negated(Eigen::Quaterniond(-measured.rotation().coeffs()), measured.translation());
  const std::vector<PoseGraphNode> nodes = {{Ref(0), SE3()}, {Ref(1), Pose(1, 0, 0, -3.0)}};
  auto a =
      OptimizePoseGraph(nodes, {Edge(EdgeKind::kOdometry, Ref(0), Ref(1), measured, 0.01, 0.01)});
  auto b =
      OptimizePoseGraph(nodes, {Edge(EdgeKind::kOdometry, Ref(0), Ref(1), negated, 0.01, 0.01)});
  ASSERT_TRUE(a.ok() && b.ok());
  // Both converge to the measurement to solver precision (1e-7, as above); node 1 starts with
  // its heading 0.78 rad the other way round, across the +-pi wrap.
  for (const auto* r : {&*a, &*b}) {
    EXPECT_LT(PositionDistance(r->poses[1].T_world_body, measured), 1e-7);
    EXPECT_LT(
        core::RotationAngle(r->poses[1].T_world_body.rotation().conjugate() * measured.rotation()),
        1e-7);
  }
}

TEST(PoseGraphTest, EachFreeComponentHasItsFirstNodeAsGauge) {
  // Two disconnected pairs and an isolated node, none fixed: each pair keeps its first node, the
  // isolated node keeps its pose.
  const std::vector<PoseGraphNode> nodes = {{Ref(0), Pose(0, 0, 0, 0)},
                                            {Ref(1), Pose(1, 0, 0, 0)},
                                            {Ref(2), Pose(5, 5, 0, 1)},
                                            {Ref(3), Pose(6, 5, 0, 1)},
                                            {Ref(4), Pose(9, 9, 9, 0)}};
  const std::vector<GraphEdge> edges = {
      Edge(EdgeKind::kOdometry, Ref(1), Ref(0), Pose(-2, 0, 0, 0), 0.01, 0.01),
      Edge(EdgeKind::kOdometry, Ref(2), Ref(3), Pose(2, 0, 0, 0), 0.01, 0.01)};
  auto result = OptimizePoseGraph(nodes, edges);
  EXO_ASSERT_OK(result);
  for (int i : {0, 2, 4}) {
    EXPECT_TRUE(result->poses[i].T_world_body.IsApprox(nodes[i].T_world_body, 0.0)) << i;
  }
  // The measured 2 m, to solver precision as in TwoNodesConvergeToTheMeasurement (1e-7).
  EXPECT_LT(PositionDistance(result->poses[1].T_world_body, Pose(2, 0, 0, 0)), 1e-7);
  EXPECT_LT(PositionDistance(result->poses[3].T_world_body, Pose(5, 5, 0, 1) * Pose(2, 0, 0, 0)),
            1e-7);
}

TEST(PoseGraphTest, EmptyGraph) {
  auto result = OptimizePoseGraph({}, {});
  EXO_ASSERT_OK(result);
  EXPECT_TRUE(result->poses.empty());
  EXPECT_EQ(result->solves, 1);
}

TEST(PoseGraphTest, BadInputsAreErrors) {
  const std::vector<PoseGraphNode> nodes = {{Ref(0), Pose(0, 0, 0, 0)}, {Ref(1), Pose(1, 0, 0, 0)}};
  const GraphEdge good = Edge(EdgeKind::kOdometry, Ref(0), Ref(1), Pose(1, 0, 0, 0), 0.01, 0.01);
  auto expect_error = [&](const std::vector<PoseGraphNode>& n, const GraphEdge& e,
                          const std::string& message_part) {
    auto result = OptimizePoseGraph(n, {good, e});
    ASSERT_FALSE(result.ok()) << message_part;
    EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(result.status().message().find(message_part), std::string::npos)
        << result.status().ToString();
  };
  GraphEdge e = good;
  e.to = Ref(7);
  expect_error(nodes, e, "edge 1 (odometry 1/0 -> 1/7): 'to' is no node");
  e = good;
  e.from = Ref(0, 2);
  expect_error(nodes, e, "'from' is no node");
  e = good;
  e.to = e.from;
  expect_error(nodes, e, "joins a node to itself");
  e = good;
  e.information(2, 2) = kNaN;
  expect_error(nodes, e, "information not finite");
  e = good;
  e.information(0, 1) = 5.0;  // Only one triangle.
  expect_error(nodes, e, "information not symmetric");
  e = good;
  e.information.bottomRightCorner<3, 3>().setZero();  // Translation only: rotation free.
  expect_error(nodes, e, "not positive definite");
  e = good;
  e.information(4, 4) = -1.0;
  expect_error(nodes, e, "not positive definite");
  e = good;
  e.T_from_to = SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(kNaN, 0, 0));
  expect_error(nodes, e, "measurement not finite");

  std::vector<PoseGraphNode> bad_nodes = nodes;
  bad_nodes[1].T_world_body = SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, kNaN, 0));
  expect_error(bad_nodes, good, "node 1 (1/1): pose not finite");
  bad_nodes = nodes;
  bad_nodes.push_back({Ref(0), Pose(3, 0, 0, 0)});
  expect_error(bad_nodes, good, "node 2 (1/0): keyframe already a node (node 0)");

  PoseGraphOptions options;
  options.robust_loss_scale = -1.0;
  EXPECT_FALSE(OptimizePoseGraph(nodes, {good}, options).ok());
  options = {};
  options.outlier_chi2_gate = kNaN;
  EXPECT_FALSE(OptimizePoseGraph(nodes, {good}, options).ok());
  options = {};
  options.max_iterations = 0;
  EXPECT_FALSE(OptimizePoseGraph(nodes, {good}, options).ok());
}

TEST(OdometryEdgesTest, DriftModel) {
  // A 1 m step turning by 0.5 rad, defaults: sigma_t = 0.005 + 0.03 * 1 = 0.035 m, sigma_r =
  // 0.1 deg + 1 deg + 0.02 * 0.5 rad = 0.0291986 rad.
  const Matrix6d info = OdometryInformation(Pose(1, 0, 0, 0.5));
  const double sigma_r = 1.1 * M_PI / 180 + 0.01;
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(info(k, k), 1.0 / (0.035 * 0.035), 1e-9);
  for (int k = 3; k < 6; ++k) EXPECT_NEAR(info(k, k), 1.0 / (sigma_r * sigma_r), 1e-9);
  EXPECT_EQ((info - Matrix6d(info.diagonal().asDiagonal())).norm(), 0.0);
  // A zero step keeps a finite information (the per-edge terms).
  EXPECT_NEAR(OdometryInformation(SE3())(0, 0), 1.0 / (0.005 * 0.005), 1e-6);
}

TEST(OdometryEdgesTest, ChainsEachSessionInInputOrder) {
  const std::vector<PoseGraphNode> nodes = {{Ref(0, 1), Pose(0, 0, 0, 0)},
                                            {Ref(0, 2), Pose(5, 0, 0, 0)},
                                            {Ref(1, 1), Pose(1, 0, 0, 0.2)},
                                            {Ref(1, 2), Pose(5, 1, 0, 0)}};
  auto edges = MakeOdometryEdges(nodes);
  EXO_ASSERT_OK(edges);
  ASSERT_EQ(edges->size(), 2u);
  EXPECT_EQ((*edges)[0].from, Ref(0, 1));
  EXPECT_EQ((*edges)[0].to, Ref(1, 1));
  EXPECT_EQ((*edges)[1].from, Ref(0, 2));
  EXPECT_EQ((*edges)[1].to, Ref(1, 2));
  EXPECT_EQ((*edges)[0].kind, EdgeKind::kOdometry);
  EXPECT_TRUE((*edges)[0].T_from_to.IsApprox(Pose(1, 0, 0, 0.2), 1e-12));

  std::vector<PoseGraphNode> bad = nodes;
  bad[2].T_world_body = SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(kNaN, 0, 0));
  EXPECT_FALSE(MakeOdometryEdges(bad).ok());
  OdometryEdgeOptions options;
  options.translation_sigma_m = 0.0;
  EXPECT_FALSE(MakeOdometryEdges(nodes, options).ok());
}

TEST(LoopFixWithinDrift, AllowsTheOdometrysDriftAndDropsAliasing) {
  // Defaults: 3 sigmas of 3% of the path plus 5 mm per sqrt(edge), at least 0.1 m; rotation 3
  // sigmas of 1 degree/m plus 0.1 degree per sqrt(edge), at least 3 degrees.
  const LoopClosureOptions options;
  const core::SE3 odom(Eigen::Quaterniond::Identity(), {4.0, 1.0, 0.5});
  const auto shifted = [&](double dx, double yaw_deg) {
    return core::SE3(
        Eigen::Quaterniond(Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ())),
        odom.translation() + Eigen::Vector3d(dx, 0, 0));
  };
  // 20 m and 16 edges: 3 x (0.6 + 0.02) = 1.86 m; rotation 3 x (20 + 0.4) degrees.
  EXPECT_TRUE(LoopFixWithinDrift(odom, shifted(1.8, 0), 20.0, 16, options));
  EXPECT_FALSE(LoopFixWithinDrift(odom, shifted(1.9, 0), 20.0, 16, options));
  // home-2floor's aliased fixes: 5 m off after a short walk.
  EXPECT_FALSE(LoopFixWithinDrift(odom, shifted(5.0, 0), 6.0, 20, options));
  // The floors: a 5 cm / 2 degree correction after 0.5 m is still allowed.
  EXPECT_TRUE(LoopFixWithinDrift(odom, shifted(0.05, 2.0), 0.5, 1, options));
  EXPECT_FALSE(LoopFixWithinDrift(odom, shifted(0.05, 4.0), 0.5, 1, options));
  // Looser with more sigmas: 30 x (0.18 + 0.022) = 6.07 m.
  LoopClosureOptions loose;
  loose.max_drift_sigmas = 30.0;
  EXPECT_TRUE(LoopFixWithinDrift(odom, shifted(5.0, 0), 6.0, 20, loose));
  loose.max_drift_sigmas = 0.0;
  EXPECT_FALSE(loose.Validate().ok());
}

TEST(ConfirmLoops, ALoopNeedsANearbyOneImplyingTheSameCorrection) {
  const LoopClosureOptions options;  // Within 5 keyframes, 0.1 m, 3 degrees.
  const auto correction = [](double dx, double yaw_deg) {
    return core::SE3(
        Eigen::Quaterniond(Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ())),
        Eigen::Vector3d(dx, 0, 0));
  };
  // A run of three agreeing loops (keyframes 16-18), a lone one (40), and one near the run
  // that implies another correction (20: 0.5 m off).
  const std::vector<int> at = {16, 17, 18, 40, 20};
  const std::vector<core::SE3> c = {correction(0.05, 1), correction(0.08, 1.5),
                                    correction(0.03, 0.5), correction(0.05, 1),
                                    correction(0.55, 1)};
  EXPECT_EQ(ConfirmLoops(at, c, options), std::vector<bool>({true, true, true, false, false}));
  // Rotation counts too: 4 degrees apart is not the same correction.
  EXPECT_EQ(ConfirmLoops({1, 2}, {correction(0, 0), correction(0, 4)}, options),
            std::vector<bool>({false, false}));
  LoopClosureOptions off;
  off.confirm_within_keyframes = 0;
  EXPECT_EQ(ConfirmLoops({40}, {correction(0, 0)}, off), std::vector<bool>({true}));
  off.confirm_m = -1;
  EXPECT_FALSE(off.Validate().ok());
}

}  // namespace
}  // namespace exo::pipeline::graph
