// `exosense report`: the paper's experiments (Exp A-F) and the product's own figures (merge,
// relocalisation latency, the server) run through the CLI's own commands, in process, and written
// up as one Markdown report with PNG figures. Internal to the CLI.
#ifndef EXO_CLIENTS_CLI_REPORT_H_
#define EXO_CLIENTS_CLI_REPORT_H_

#include <chrono>
#include <iosfwd>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/status.h"

namespace exo::cli::report {

using Json = nlohmann::json;
using CommandFn = int (*)(const std::vector<std::string>&, std::ostream&, std::ostream&);

// Where a report run writes, what it runs on, and how it shows progress.
class Context {
 public:
  Context(std::string out_dir, bool full, std::string data_dir, std::ostream* progress);

  bool full() const { return full_; }
  // The shared data folder (7-Scenes, EuRoC); may lack any of them.
  const std::string& data_dir() const { return data_dir_; }
  // OUT/work/NAME: simulations, stores and trajectories (removed at the end unless kept).
  std::string Work(const std::string& name) const;
  // OUT/figures/NAME, and the same path relative to the report for its Markdown links.
  std::string Figure(const std::string& name) const;
  static std::string FigureLink(const std::string& name) { return "figures/" + name; }

  // Runs one CLI command with `args`; its stdout must be one JSON document, which is returned.
  // A non-zero exit is an error carrying the command's own message. Shows `what` as progress.
  StatusOr<Json> Run(const std::string& what, CommandFn command,
                     const std::vector<std::string>& args) const;
  // As Run, once per report: the JSON is kept as work/KEY.json and a later call with the same key
  // returns it without running the command again (simulations and maps shared by experiments).
  StatusOr<Json> RunOnce(const std::string& key, const std::string& what, CommandFn command,
                         const std::vector<std::string>& args) const;
  // As Run, for a command whose output is text: returns its stdout.
  StatusOr<std::string> RunText(const std::string& what, CommandFn command,
                                const std::vector<std::string>& args) const;
  void Progress(const std::string& line) const;

 private:
  std::string out_dir_, data_dir_;
  bool full_;
  std::ostream* progress_;
  std::chrono::steady_clock::time_point start_;
};

// One experiment's part of the report: Markdown (tables with the paper's figures beside ours,
// figure links) and its numbers for report.json.
struct Section {
  std::string title;  // Heading.
  std::string markdown;
  Json numbers = Json::object();
};

// A Markdown table.
std::string Table(const std::vector<std::string>& header,
                  const std::vector<std::vector<std::string>>& rows);
// A number times `scale` (100 for metres as centimetres or fractions as percent) with `decimals`
// digits, or "n/a" for a missing JSON value.
std::string Number(const Json& value, int decimals, double scale = 1.0);

// A simulated walk, written once per report into the work folder and shared by the experiments
// that need it.
struct Walk {
  std::string scene;
  double seconds = 0;
};
struct SimRun {
  std::string dir;
  Walk walk;
  std::string rig;
  int session = 0;
  double path_m = 0;  // Body path length.
};
StatusOr<SimRun> Simulate(const Context& c, const Walk& walk, const std::string& rig, int session,
                          bool point_cloud);

// The home of Exp C, F and merge: session 0 of home-2floor mapped into work/home.db (map "home").
// Ground-truth poses (the map frame is the simulator's); quick: 60 s with the RGB-D rig, full: 120
// s with the default rig. `second` is session 1 of the same home (another route), unmapped.
struct HomeMap {
  SimRun base, second;
  std::string db;
  int64_t version_id = 0;
  int keyframes = 0;
};
StatusOr<HomeMap> EnsureHomeMap(const Context& c);

// The staircase of Exp D and E: lab-stairs 30 s mapped into work/stairs.db (map "lab"); quick with
// the RGB-D rig and ground-truth poses, full with the default rig and the pipeline's odometry.
struct StairsMap {
  SimRun sim;
  std::string db, poses;
};
StatusOr<StairsMap> EnsureStairsMap(const Context& c);

// The experiments, in report order. Each runs its own simulations (or reuses those of an earlier
// one through the context's work folder) and fails only when a command fails.
StatusOr<Section> CameraStudy(const Context& c);            // Exp A (Table I).
StatusOr<Section> Odometry(const Context& c);               // Exp B (Table II, Fig. 6).
StatusOr<Section> MultiFloorMap(const Context& c);          // Exp C (Fig. 7).
StatusOr<Section> TerrainAccuracy(const Context& c);        // Exp D (Table III, Fig. 8-9).
StatusOr<Section> Traversability(const Context& c);         // Exp E (Fig. 10).
StatusOr<Section> Localisation(const Context& c);           // Exp F (Fig. 11); needs Exp C's map.
StatusOr<Section> Merge(const Context& c);                  // Two sessions merged; needs Exp C.
StatusOr<Section> RelocalisationService(const Context& c);  // 7-Scenes, in process and HTTP.

}  // namespace exo::cli::report

#endif  // EXO_CLIENTS_CLI_REPORT_H_
