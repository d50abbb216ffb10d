// The exosense CLI's subcommands. Each takes its arguments (after the command name) and the
// streams to write to, and returns the process exit code: 0 success, 1 failure, 2 usage error.
#ifndef EXO_CLIENTS_CLI_COMMANDS_H_
#define EXO_CLIENTS_CLI_COMMANDS_H_

#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "core/status.h"

namespace exo::pipeline::rooms {
class RoomLabeler;
}

namespace exo::cli {

struct Command {
  const char* name;
  const char* summary;
  int (*run)(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);
};

// `exosense map`: map a recorded dataset into a map store.
int RunMapCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);
// `exosense run`: the onboard loop, live, over a recording replayed at its timestamps.
int RunRunCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);
// `exosense merge`: fold a session (or another version) of a home into a base version.
int RunMergeCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);
// `exosense serve`: serve a map store over HTTP until SIGINT/SIGTERM.
int RunServeCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense db`: check, back up, garbage-collect and measure a map store.
int RunDbCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense push`: a local session to the map server, through the device client (resumable).
int RunPushCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense token create|list|revoke`: the server's bearer tokens.
int RunTokenCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense odometry`: estimate a recorded sequence's trajectory with the VIO.
int RunOdometryCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense sim`: simulate a session in a synthetic home with exact ground truth.
int RunSimCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense eval`: accuracy against ground truth (ATE and RPE of an odometry estimate, plot; a
// stored map's terrain and traversability against a simulated dataset).
int RunEvalCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense terrain`: a stored room's terrain as PNG (elevation, traversability) and PLY mesh.
int RunTerrainCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense relocalize`: relocalise each RGB-D frame of a dataset against a stored map version.
int RunRelocalizeCommand(const std::vector<std::string>& args, std::ostream& out,
                         std::ostream& err);

// `exosense localize`: localisation mode over a sequence against a stored map version.
int RunLocalizeCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense report`: the paper's experiments and the product's own figures as one report.
int RunReportCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense vocab`: train the place-recognition vocabulary from image folders; describe one.
int RunVocabCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// `exosense rooms prototypes`: the built-in room labeller's prototypes from a labelled recording.
int RunRoomsCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// The room labeller a `--room-labeller` flag names: a prototypes file written by `exosense rooms
// prototypes`, or onnx:MODEL.onnx,CLASSES.json (an image encoder and its class embeddings).
// Errors name the file.
StatusOr<std::shared_ptr<const pipeline::rooms::RoomLabeler>> LoadRoomLabeler(
    const std::string& spec);

// The room-labels file a --rooms / --labels flag names: "auto" is the simulator's
// DATASET/groundtruth/rooms_per_frame.txt, anything else the file itself.
std::string RoomLabelsPath(const std::string& flag, const std::string& dataset);

// All subcommands, in the order `exosense --help` lists them.
const std::vector<Command>& Commands();

// Entry point of the binary: dispatches argv[1] to its command.
int RunCli(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace exo::cli

#endif  // EXO_CLIENTS_CLI_COMMANDS_H_
