#include <unistd.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "sim/rig.h"
#include "sim/scene.h"
#include "sim/sequence_writer.h"

namespace exo::cli {

int RunSimCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  sim::SimOptions options;
  int seed = 1;
  bool json = false, quiet = false, list = false, no_point_cloud = false;
  FlagSet flags("sim",
                "Simulates one walking session through a synthetic home with the leg-mounted rig\n"
                "and writes it in the exosense sequence layout with exact ground truth (poses,\n"
                "IMU, height fields, traversability, rooms, surface point cloud). Deterministic:\n"
                "the same flags give byte-identical output.");
  flags.AddString("scene", &options.scene, "built-in scene name or scene JSON file");
  flags.AddInt("seed", &seed, "seed of the sensor noise");
  flags.AddDouble("duration", &options.duration_s, "seconds to simulate; 0 = the whole route");
  flags.AddString("rig", &options.rig,
                  "rig: default, wide3, wide2, narrow3, narrow2, rgbd (RGB-D + IMU only)");
  flags.AddInt("session", &options.session, "which of the scene's routes to walk (0-based)");
  flags.AddString("out", &options.out_dir, "output folder (must not exist or be empty)", true);
  flags.AddDouble("speed", &options.gait.speed_m_s, "walking speed [m/s]");
  flags.AddDouble("exposure-variation", &options.exposure_variation,
                  "relative amplitude of slow exposure changes, 0..1");
  flags.AddBool("motion-blur", &options.motion_blur, "blur images over the exposure time");
  flags.AddBool("no-point-cloud", &no_point_cloud, "skip groundtruth/surfaces.ply");
  flags.AddInt("threads", &options.threads, "frames rendered in parallel");
  flags.AddBool("list", &list, "list built-in scenes and rigs, then exit");
  flags.AddBool("json", &json, "print the result as JSON");
  flags.AddBool("quiet", &quiet, "no progress on stderr");
  // --list needs no --out: check it before the required-flag check.
  for (const std::string& arg : args) list = list || arg == "--list";
  if (list) {
    out << "scenes:";
    for (const std::string& name : sim::BuiltinSceneNames()) out << " " << name;
    out << "\nrigs:";
    for (const std::string& name : sim::RigNames()) out << " " << name;
    out << "\n";
    return 0;
  }
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense sim: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (seed < 0) {
    err << "exosense sim: --seed must be >= 0\n";
    return 2;
  }
  options.seed = static_cast<uint64_t>(seed);
  options.point_cloud = !no_point_cloud;
  if (!quiet) {
    const bool tty = ::isatty(STDERR_FILENO) != 0;
    options.progress = [&err, tty, last = -1](double fraction, const std::string& what) mutable {
      const int percent = static_cast<int>(fraction * 100);
      if (percent / 5 == last / 5 && percent != 100) return;
      last = percent;
      err << (tty ? "\r" : "") << "sim: " << percent << "% " << what
          << (tty && percent != 100 ? "   " : "\n") << std::flush;
    };
  }
  StatusOr<sim::SimResult> result = sim::SimulateSequence(options);
  if (!result.ok()) {
    err << "exosense sim: " << result.status().message() << "\n";
    return 1;
  }
  if (json) {
    out << nlohmann::json{{"out", options.out_dir},
                          {"scene", options.scene},
                          {"rig", options.rig},
                          {"session", options.session},
                          {"seed", options.seed},
                          {"duration_s", result->duration_s},
                          {"path_length_m", result->path_length_m},
                          {"images", result->images},
                          {"imu_samples", result->imu_samples},
                          {"floors", result->floors}}
               .dump(2)
        << "\n";
  } else {
    out << "simulated " << result->duration_s << " s (" << result->path_length_m << " m walked, "
        << result->images << " images, " << result->imu_samples << " IMU samples) of '"
        << options.scene << "' with rig '" << options.rig << "' into " << options.out_dir << "\n";
  }
  return 0;
}

}  // namespace exo::cli
