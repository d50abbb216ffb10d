// Pose-graph optimisation speed (issue 7 item 1), one thread: a walker circling a 30 m loop with
// keyframes every 0.3 m (100 per lap), odometry drifting by the default drift model's white noise
// plus a heading bias, and a loop edge from every 10th keyframe to the same place one lap earlier
// (~10% loop edges). Variant "outliers:1" turns 1 in 10 loop edges into wrong ones (2 m off), so
// the gate's re-solve is timed too. Variant "warm:1" starts from the solution of the same graph
// (what an incremental mapper re-solving after a few new keyframes starts from): the floor of a
// solve, one or two iterations.
// Run: build/bench/exo_graph_bench (see BENCHMARKS.md, "Pose graph (issue 7)").
#include <cmath>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include "pipeline/graph/odometry_edges.h"
#include "pipeline/graph/pose_graph.h"

namespace exo {
namespace {

using pipeline::graph::PoseGraphNode;

constexpr int kNodesPerLap = 100;
constexpr double kRadiusM = 30.0 / (2.0 * M_PI);

struct Graph {
  std::vector<core::SE3> truth;
  std::vector<PoseGraphNode> nodes;
  std::vector<core::GraphEdge> edges;
  std::vector<bool> wrong;  // Per edge.
  size_t wrong_loops = 0;
};

core::SE3 OnLoop(int i) {
  const double angle = 2.0 * M_PI * i / kNodesPerLap;
  return core::SE3(
      Eigen::Quaterniond(Eigen::AngleAxisd(angle + M_PI / 2, Eigen::Vector3d::UnitZ())),
      Eigen::Vector3d(kRadiusM * std::cos(angle), kRadiusM * std::sin(angle), 0.0));
}

Graph MakeGraph(int nodes, bool outliers) {
  Graph g;
  const pipeline::graph::OdometryEdgeOptions model;
  std::mt19937 rng(42);
  std::normal_distribution<double> normal;
  for (int i = 0; i < nodes; ++i) g.truth.push_back(OnLoop(i));
  g.nodes.push_back({{1, 0}, g.truth[0]});
  for (int i = 1; i < nodes; ++i) {
    const core::SE3 T_true = g.truth[i - 1].Inverse() * g.truth[i];
    const Eigen::Matrix<double, 6, 6> info = pipeline::graph::OdometryInformation(T_true, model);
    core::Vector6d noise;
    for (int k = 0; k < 6; ++k) noise(k) = normal(rng) / std::sqrt(info(k, k));
    noise(5) += 0.001;  // Heading bias per keyframe.
    g.nodes.push_back({{1, i}, g.nodes.back().T_world_body * T_true * core::SE3::Exp(noise)});
  }
  g.edges = pipeline::graph::MakeOdometryEdges(g.nodes, model).value();
  g.wrong.assign(g.edges.size(), false);
  int loops = 0;
  for (int i = kNodesPerLap; i < nodes; i += 10) {
    const int j = i - kNodesPerLap;
    core::GraphEdge e;
    e.kind = core::EdgeKind::kLoop;
    e.from = {1, i};
    e.to = {1, j};
    e.T_from_to = g.truth[i].Inverse() * g.truth[j];
    const bool wrong = outliers && ++loops % 10 == 0;
    if (wrong) {
      e.T_from_to =
          core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(2.0, 0, 0)) * e.T_from_to;
      ++g.wrong_loops;
    }
    e.information.setZero();
    e.information.diagonal() << 2500, 2500, 2500, 13000, 13000, 13000;  // 2 cm, 0.5 degrees.
    g.edges.push_back(e);
    g.wrong.push_back(wrong);
  }
  return g;
}

double Ate(const Graph& g, const std::vector<core::VersionContent::Pose>& poses) {
  double sum = 0.0;
  for (size_t i = 0; i < poses.size(); ++i) {
    sum += (poses[i].T_world_body.translation() - g.truth[i].translation()).squaredNorm();
  }
  return std::sqrt(sum / static_cast<double>(poses.size()));
}

void BM_PoseGraphOptimize(benchmark::State& state) {
  Graph g = MakeGraph(static_cast<int>(state.range(0)), state.range(1) != 0);
  const std::vector<PoseGraphNode> odometry_nodes = g.nodes;
  if (state.range(2) != 0) {
    auto solved = pipeline::graph::OptimizePoseGraph(g.nodes, g.edges);
    if (!solved.ok()) {
      state.SkipWithError(solved.status().ToString().c_str());
      return;
    }
    for (size_t i = 0; i < g.nodes.size(); ++i) {
      g.nodes[i].T_world_body = solved->poses[i].T_world_body;
    }
  }
  pipeline::graph::PoseGraphResult result;
  for (auto _ : state) {
    auto r = pipeline::graph::OptimizePoseGraph(g.nodes, g.edges);
    if (!r.ok()) {
      state.SkipWithError(r.status().ToString().c_str());
      return;
    }
    result = std::move(r).value();
    benchmark::DoNotOptimize(result);
  }
  std::vector<core::VersionContent::Pose> odometry;
  for (const PoseGraphNode& n : odometry_nodes) odometry.push_back({n.keyframe, n.T_world_body});
  state.counters["edges"] = static_cast<double>(g.edges.size());
  state.counters["wrong_loops"] = static_cast<double>(g.wrong_loops);
  state.counters["rejected"] = static_cast<double>(result.rejected_edges);
  size_t rejected_correct = 0;
  for (size_t k = 0; k < g.edges.size(); ++k) {
    if (!result.edges[k].accepted && !g.wrong[k]) ++rejected_correct;
  }
  state.counters["rejected_correct"] = static_cast<double>(rejected_correct);
  state.counters["solves"] = result.solves;
  state.counters["lm_iterations"] = result.iterations;
  state.counters["ate_odometry_m"] = Ate(g, odometry);
  state.counters["ate_graph_m"] = Ate(g, result.poses);
}
BENCHMARK(BM_PoseGraphOptimize)
    ->ArgNames({"nodes", "outliers", "warm"})
    ->Args({1000, 0, 0})
    ->Args({1000, 1, 0})
    ->Args({1000, 1, 1})
    ->Args({10000, 0, 0})
    ->Args({10000, 1, 0})
    ->Args({10000, 1, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace exo

BENCHMARK_MAIN();
