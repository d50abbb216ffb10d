#include "clients/cli/commands.h"

#include <ostream>
#include <string_view>

namespace exo::cli {
namespace {

void PrintUsage(std::ostream& out) {
  out << "usage: exosense <command> [flags]\n\ncommands:\n";
  for (const Command& command : Commands()) {
    std::string name = command.name;
    out << "  " << name << std::string(name.size() < 10 ? 10 - name.size() : 1, ' ')
        << command.summary << "\n";
  }
  out << "\n`exosense <command> --help` describes a command's flags.\n";
}

}  // namespace

const std::vector<Command>& Commands() {
  static const std::vector<Command> commands = {
      {"map", "map a recorded dataset into a map store", &RunMapCommand},
      {"run", "the onboard loop, live: a recording at sensor rate into a store or the server",
       &RunRunCommand},
      {"odometry", "estimate a sequence's trajectory with the visual-inertial odometry",
       &RunOdometryCommand},
      {"merge", "fold a session (or another version) of a home into its map as a new version",
       &RunMergeCommand},
      {"serve", "serve a map store over HTTP", &RunServeCommand},
      {"db", "check, back up, garbage-collect or measure a map store", &RunDbCommand},
      {"token", "create, list or revoke the server's bearer tokens", &RunTokenCommand},
      {"push", "upload a session of a local store to the map server (resumable)", &RunPushCommand},
      {"sim", "simulate a session in a synthetic home, with ground truth", &RunSimCommand},
      {"eval", "accuracy against ground truth: odometry (ATE, RPE), terrain, traversability",
       &RunEvalCommand},
      {"terrain", "a stored room's terrain as PNG (elevation, traversability) or PLY mesh",
       &RunTerrainCommand},
      {"relocalize", "relocalise a dataset's RGB-D frames against a stored map",
       &RunRelocalizeCommand},
      {"localize", "localisation mode: a sequence's fused trajectory in a stored map",
       &RunLocalizeCommand},
      {"rooms", "learn the built-in room labeller's prototypes from a labelled recording",
       &RunRoomsCommand},
      {"report", "the paper's experiments (Exp A-F) and the product's figures as one report",
       &RunReportCommand},
      {"vocab", "train or describe the place-recognition vocabulary", &RunVocabCommand},
  };
  return commands;
}

int RunCli(int argc, char** argv, std::ostream& out, std::ostream& err) {
  if (argc < 2) {
    PrintUsage(err);
    return 2;
  }
  const std::string_view name = argv[1];
  if (name == "--help" || name == "-h" || name == "help") {
    PrintUsage(out);
    return 0;
  }
  for (const Command& command : Commands()) {
    if (name == command.name) {
      return command.run(std::vector<std::string>(argv + 2, argv + argc), out, err);
    }
  }
  err << "exosense: unknown command '" << name << "'\n\n";
  PrintUsage(err);
  return 2;
}

}  // namespace exo::cli
