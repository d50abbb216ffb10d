// `exosense report --out DIR [--mode quick|full]`: every experiment of the paper, and the
// product's own figures, from one command (see report.h).
#include <unistd.h>

#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <ostream>
#include <set>
#include <sstream>
#include <thread>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/report.h"

namespace exo::cli {
namespace report {

namespace fs = std::filesystem;

Context::Context(std::string out_dir, bool full, std::string data_dir, std::ostream* progress)
    : out_dir_(std::move(out_dir)),
      data_dir_(std::move(data_dir)),
      full_(full),
      progress_(progress),
      start_(std::chrono::steady_clock::now()) {}

std::string Context::Work(const std::string& name) const {
  return (fs::path(out_dir_) / "work" / name).string();
}

std::string Context::Figure(const std::string& name) const {
  return (fs::path(out_dir_) / "figures" / name).string();
}

void Context::Progress(const std::string& line) const {
  if (progress_ == nullptr) return;
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const int minutes = static_cast<int>(s / 60);
  *progress_ << "report [" << std::setw(2) << std::setfill('0') << minutes << ":" << std::setw(2)
             << static_cast<int>(s - 60 * minutes) << std::setfill(' ') << "] " << line
             << std::endl;
}

StatusOr<std::string> Context::RunText(const std::string& what, CommandFn command,
                                       const std::vector<std::string>& args) const {
  Progress(what);
  std::ostringstream out, err;
  const int code = command(args, out, err);
  if (code != 0) {
    std::string message = err.str();
    while (!message.empty() && message.back() == '\n') message.pop_back();
    return InternalError(what + " failed (exit " + std::to_string(code) + "): " + message);
  }
  return out.str();
}

StatusOr<Json> Context::Run(const std::string& what, CommandFn command,
                            const std::vector<std::string>& args) const {
  EXO_ASSIGN_OR_RETURN(std::string text, RunText(what, command, args));
  Json j = Json::parse(text, nullptr, false);
  if (j.is_discarded()) return InternalError(what + ": the command's output is not JSON");
  return j;
}

StatusOr<Json> Context::RunOnce(const std::string& key, const std::string& what, CommandFn command,
                                const std::vector<std::string>& args) const {
  const std::string kept = Work(key + ".json");
  if (fs::exists(kept)) {
    Json j = Json::parse(std::ifstream(kept), nullptr, false);
    if (!j.is_discarded()) return j;
  }
  EXO_ASSIGN_OR_RETURN(Json j, Run(what, command, args));
  std::ofstream(kept) << j.dump();
  return j;
}

std::string Table(const std::vector<std::string>& header,
                  const std::vector<std::vector<std::string>>& rows) {
  std::string s = "|";
  for (const std::string& h : header) s += " " + h + " |";
  s += "\n|";
  for (size_t k = 0; k < header.size(); ++k) s += "---|";
  s += "\n";
  for (const auto& row : rows) {
    s += "|";
    for (const std::string& cell : row) s += " " + cell + " |";
    s += "\n";
  }
  return s + "\n";
}

std::string Number(const Json& value, int decimals, double scale) {
  if (!value.is_number()) return "n/a";
  return FormatFixed(scale * value.get<double>(), decimals);
}

StatusOr<SimRun> Simulate(const Context& c, const Walk& walk, const std::string& rig, int session,
                          bool point_cloud) {
  const std::string name = walk.scene + "-" + rig + "-" + FormatFixed(walk.seconds, 0) + "s-s" +
                           std::to_string(session) + (point_cloud ? "-pc" : "");
  SimRun run{c.Work(name), walk, rig, session, 0.0};
  std::vector<std::string> args = {"--out",      run.dir,
                                   "--scene",    walk.scene,
                                   "--duration", FormatFixed(walk.seconds, 1),
                                   "--rig",      rig,
                                   "--session",  std::to_string(session),
                                   "--json",     "--quiet"};
  if (!point_cloud) args.push_back("--no-point-cloud");
  EXO_ASSIGN_OR_RETURN(Json j,
                       c.RunOnce(name,
                                 "simulating " + walk.scene + " " + FormatFixed(walk.seconds, 0) +
                                     " s, rig " + rig + ", session " + std::to_string(session),
                                 &RunSimCommand, args));
  run.path_m = j.value("path_length_m", 0.0);
  return run;
}

StatusOr<HomeMap> EnsureHomeMap(const Context& c) {
  const Walk walk{"home-2floor", c.full() ? 120.0 : 60.0};
  const std::string rig = c.full() ? "default" : "rgbd";
  HomeMap home;
  EXO_ASSIGN_OR_RETURN(home.base, Simulate(c, walk, rig, 0, false));
  EXO_ASSIGN_OR_RETURN(home.second, Simulate(c, walk, rig, 1, false));
  home.db = c.Work("home.db");
  // Ground truth in both modes: the prior map's frame is then the simulator's, which Exp F's
  // wrong-fix count and the merge's ATE need; Exp A and B measure the odometry.
  EXO_ASSIGN_OR_RETURN(
      Json j, c.RunOnce("home.map", "mapping home-2floor session 0 (ground truth)", &RunMapCommand,
                        {"--dataset", home.base.dir, "--db", home.db, "--map", "home", "--poses",
                         "groundtruth", "--json", "--quiet"}));
  home.version_id = j["version_id"].get<int64_t>();
  home.keyframes = j["keyframes"].get<int>();
  return home;
}

StatusOr<StairsMap> EnsureStairsMap(const Context& c) {
  StairsMap stairs;
  stairs.poses = c.full() ? "the pipeline's own odometry" : "ground truth";
  EXO_ASSIGN_OR_RETURN(stairs.sim,
                       Simulate(c, {"lab-stairs", 30.0}, c.full() ? "default" : "rgbd", 0, true));
  stairs.db = c.Work("stairs.db");
  EXO_RETURN_IF_ERROR(
      c.RunOnce("stairs.map", "mapping lab-stairs (" + stairs.poses + ")", &RunMapCommand,
                {"--dataset", stairs.sim.dir, "--db", stairs.db, "--map", "lab", "--poses",
                 c.full() ? "odometry" : "groundtruth", "--json", "--quiet"})
          .status());
  return stairs;
}

}  // namespace report

namespace {

using report::Json;
using report::Section;

struct Experiment {
  const char* id;
  StatusOr<Section> (*run)(const report::Context&);
};

const std::vector<Experiment>& Experiments() {
  static const std::vector<Experiment> experiments = {
      {"A", &report::CameraStudy},    {"B", &report::Odometry},
      {"C", &report::MultiFloorMap},  {"D", &report::TerrainAccuracy},
      {"E", &report::Traversability}, {"F", &report::Localisation},
      {"merge", &report::Merge},      {"relocalisation", &report::RelocalisationService},
  };
  return experiments;
}

// An experiment reads its commands' JSON; output it did not expect fails the experiment, not
// the report.
StatusOr<Section> RunExperiment(const Experiment& e, const report::Context& context) {
  try {
    return e.run(context);
  } catch (const nlohmann::json::exception& x) {
    return InternalError(std::string("a command's output lacked what the experiment reads: ") +
                         x.what());
  }
}

std::string Now() {
  const std::time_t t = std::time(nullptr);
  char buffer[64];
  std::strftime(buffer, sizeof(buffer), "%Y-%m-%d %H:%M UTC", std::gmtime(&t));
  return buffer;
}

std::string Machine() {
  std::string model = "unknown CPU";
  std::ifstream cpuinfo("/proc/cpuinfo");
  for (std::string line; std::getline(cpuinfo, line);) {
    if (line.rfind("model name", 0) == 0) {
      model = line.substr(line.find(':') + 2);
      break;
    }
  }
  char host[256] = "";
  ::gethostname(host, sizeof(host) - 1);
  return std::to_string(std::thread::hardware_concurrency()) + " x " + model + " (" + host + ")";
}

}  // namespace

int RunReportCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string out_dir, mode = "quick", only, data_dir;
  if (const char* env = std::getenv("EXO_SHARED_DATA_DIR"); env != nullptr) data_dir = env;
  if (data_dir.empty()) data_dir = "../shared/data";
  bool keep_work = false, quiet = false;
  FlagSet flags(
      "report",
      "Runs the paper's experiments on the simulator (and on 7-Scenes where it applies) through\n"
      "the CLI's own commands and writes DIR/report.md with PNG figures in DIR/figures and every\n"
      "number in DIR/report.json, each table with the paper's figure beside ours:\n"
      "  A camera configurations (Table I)     B odometry RPE, CPU over time (Table II, Fig. 6)\n"
      "  C multi-floor map by room type (Fig. 7)  D terrain error before/after fusion (Table III)\n"
      "  E traversability P/R/F (Fig. 10)      F localisation in a prior map (Fig. 11)\n"
      "  merge of two sessions; relocalisation latency in process and over HTTP.\n"
      "quick: short walks, and the RGB-D rig with ground-truth poses where the experiment is not\n"
      "about odometry (about 5 minutes on 2 cores); full: the walks of BENCHMARKS.md with the\n"
      "full rig, the stairs mapped with the pipeline's own odometry (about 25 minutes).\n"
      "Exits 1 when an experiment failed (the report says which and why).");
  flags.AddString("out", &out_dir, "folder to write the report into (created)", true);
  flags.AddString("mode", &mode, "quick or full");
  flags.AddString("only", &only,
                  "comma-separated experiments to run (A,B,C,D,E,F,merge,"
                  "relocalisation); default: all");
  flags.AddString("data", &data_dir,
                  "shared data folder with 7scenes-redkitchen (default: $EXO_SHARED_DATA_DIR or "
                  "../shared/data)");
  flags.AddBool("keep-work", &keep_work, "keep DIR/work (simulations, stores, trajectories)");
  flags.AddBool("quiet", &quiet, "no progress on stderr");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense report: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (mode != "quick" && mode != "full") {
    err << "exosense report: --mode must be quick or full, not '" << mode << "'\n";
    return 2;
  }
  std::set<std::string> wanted;
  for (std::stringstream list(only); list.good();) {
    std::string id;
    std::getline(list, id, ',');
    if (id.empty()) continue;
    const bool known = std::any_of(Experiments().begin(), Experiments().end(),
                                   [&](const Experiment& e) { return id == e.id; });
    if (!known) {
      err << "exosense report: --only: unknown experiment '" << id
          << "' (A, B, C, D, E, F, merge, relocalisation)\n";
      return 2;
    }
    wanted.insert(id);
  }

  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(fs::path(out_dir) / "figures", ec);
  if (!ec) fs::remove_all(fs::path(out_dir) / "work", ec);  // A fresh run every time.
  if (!ec) fs::create_directories(fs::path(out_dir) / "work", ec);
  if (ec) {
    err << "exosense report: cannot create '" << out_dir << "': " << ec.message() << "\n";
    return 1;
  }
  const report::Context context(out_dir, mode == "full", data_dir, quiet ? nullptr : &err);

  std::ostringstream md;
  Json numbers = {{"mode", mode}, {"date", Now()}, {"machine", Machine()}, {"experiments", {}}};
  md << "# Exosense: the paper's experiments, reproduced\n\n"
     << "Mode **" << mode << "**, " << Now() << ", " << Machine() << ". Every figure below was "
     << "produced by `exosense report --out " << out_dir << " --mode " << mode
     << "` through the CLI's own commands; the paper's numbers come from real recordings "
     << "(thigh-mounted walks, an exoskeleton, laser scans), ours from the simulator's homes "
     << "with exact ground truth and from 7-Scenes, so they show the same quantities, not the "
     << "same data.\n\n";
  int failed = 0;
  for (const Experiment& e : Experiments()) {
    if (!wanted.empty() && !wanted.count(e.id)) continue;
    const auto start = std::chrono::steady_clock::now();
    StatusOr<Section> section = RunExperiment(e, context);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!section.ok()) {
      ++failed;
      context.Progress(std::string(e.id) + " failed: " + section.status().message());
      md << "## " << e.id << ": failed\n\n" << section.status().message() << "\n\n";
      numbers["experiments"][e.id] = {{"error", section.status().message()}};
      continue;
    }
    md << "## " << section->title << "\n\n"
       << section->markdown << "\n_Ran in " << FormatFixed(seconds, 0) << " s._\n\n";
    section->numbers["seconds"] = seconds;
    numbers["experiments"][e.id] = section->numbers;
  }
  const fs::path report_md = fs::path(out_dir) / "report.md";
  const fs::path report_json = fs::path(out_dir) / "report.json";
  for (const auto& [path, text] :
       {std::pair{report_md, md.str()}, std::pair{report_json, numbers.dump(2) + "\n"}}) {
    std::ofstream file(path, std::ios::trunc);
    file << text;
    file.close();
    if (!file) {
      err << "exosense report: cannot write '" << path.string() << "'\n";
      return 1;
    }
  }
  if (!keep_work) fs::remove_all(fs::path(out_dir) / "work", ec);
  out << "wrote " << report_md.string() << " and " << report_json.string() << " ("
      << (failed == 0 ? std::string("all experiments ran")
                      : std::to_string(failed) + " experiment(s) failed")
      << ")\n";
  return failed == 0 ? 0 : 1;
}

}  // namespace exo::cli
