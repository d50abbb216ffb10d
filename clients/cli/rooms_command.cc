// `exosense rooms prototypes`: the built-in room labeller's prototypes (pipeline/room_prototypes.h)
// from a labelled recording, as the file `exosense map --room-labeller` reads. Also the loader of
// that flag's value, shared with the map command.

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/room_prototypes.h"
#include "pipeline/rooms/onnx_room_labeler.h"
#include "pipeline/rooms/room_classes.h"

namespace exo::cli {

StatusOr<std::shared_ptr<const pipeline::rooms::RoomLabeler>> LoadRoomLabeler(
    const std::string& spec) {
  namespace rooms = pipeline::rooms;
  if (spec.rfind("onnx:", 0) == 0) {
    const std::string rest = spec.substr(5);
    const size_t comma = rest.find(',');
    if (comma == std::string::npos || comma == 0 || comma + 1 == rest.size()) {
      return InvalidArgumentError("expected onnx:MODEL.onnx,CLASSES.json, got '" + spec + "'");
    }
    EXO_ASSIGN_OR_RETURN(rooms::RoomClasses classes,
                         rooms::LoadRoomClasses(rest.substr(comma + 1)));
    rooms::OnnxRoomLabelerOptions options;
    options.model_path = rest.substr(0, comma);
    EXO_ASSIGN_OR_RETURN(std::unique_ptr<rooms::RoomLabeler> labeler,
                         rooms::CreateOnnxRoomLabeler(options, std::move(classes)));
    return std::shared_ptr<const rooms::RoomLabeler>(std::move(labeler));
  }
  std::ifstream in(spec, std::ios::binary);
  if (!in) return NotFoundError(spec + ": cannot open room prototypes");
  std::stringstream text;
  text << in.rdbuf();
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<rooms::PrototypeRoomLabeler> labeler,
                       rooms::PrototypeRoomLabeler::FromJson(text.str(), spec));
  return std::shared_ptr<const rooms::RoomLabeler>(std::move(labeler));
}

std::string RoomLabelsPath(const std::string& flag, const std::string& dataset) {
  if (flag != "auto") return flag;
  return (std::filesystem::path(dataset) / "groundtruth" / "rooms_per_frame.txt").string();
}

namespace {

int RunPrototypes(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string dataset, labels_flag = "auto", output;
  pipeline::RoomPrototypeOptions options;
  bool json = false;
  FlagSet flags(
      "rooms prototypes",
      "Learns the built-in room labeller's prototypes from a labelled recording: the\n"
      "keyframes the mapper would pick on its groundtruth, each labelled by the room\n"
      "sample nearest in time; --per-type of them per room type, evenly spread along the\n"
      "route. Writes the file that `exosense map --room-labeller` reads.");
  flags.AddString("dataset", &dataset, "recorded sequence with groundtruth.txt", true);
  flags.AddString("labels", &labels_flag,
                  "room labels over time: auto (the simulator's groundtruth/rooms_per_frame.txt) "
                  "or a file of lines 't room_index room_type floor'");
  flags.AddInt("per-type", &options.per_type, "prototypes per room type");
  flags.AddString("out", &output, "prototypes file to write (JSON)", true);
  flags.AddBool("json", &json, "print the result as JSON");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense rooms prototypes: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (Status s = options.Validate(); !s.ok()) {
    err << "exosense rooms prototypes: " << s.message() << "\n";
    return 2;
  }
  const std::string labels_path = RoomLabelsPath(labels_flag, dataset);
  StatusOr<std::vector<pipeline::RoomLabelSample>> samples = pipeline::ReadRoomLabels(labels_path);
  if (!samples.ok()) {
    err << "exosense rooms prototypes: --labels: " << samples.status().message() << "\n";
    return 2;
  }
  StatusOr<pipeline::Sequence> sequence = pipeline::OpenSequence(dataset);
  if (!sequence.ok()) {
    err << "exosense rooms prototypes: " << sequence.status().message() << "\n";
    return 1;
  }
  StatusOr<pipeline::RoomPrototypes> prototypes =
      pipeline::TrainRoomPrototypes(*sequence, *samples, options);
  if (!prototypes.ok()) {
    err << "exosense rooms prototypes: " << prototypes.status().message() << "\n";
    return 1;
  }
  std::ofstream file(output, std::ios::binary | std::ios::trunc);
  file << prototypes->labeller->ToJson();
  if (!file.flush()) {
    err << "exosense rooms prototypes: cannot write " << output << "\n";
    return 1;
  }
  const nlohmann::json result = {{"out", output},
                                 {"prototypes", prototypes->labeller->prototypes()},
                                 {"room_types", prototypes->labeller->labels()},
                                 {"labelled_keyframes", prototypes->keyframes},
                                 {"frames", prototypes->frames}};
  if (json) {
    out << result.dump(2) << "\n";
  } else {
    out << "room prototypes " << output << ": " << prototypes->labeller->prototypes()
        << " prototypes of " << prototypes->labeller->labels().size() << " room types from "
        << prototypes->keyframes << " labelled keyframes\n";
  }
  return 0;
}

}  // namespace

int RunRoomsCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  const std::string usage =
      "usage: exosense rooms prototypes [flags]   (--help after the subcommand for its flags)\n";
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    (args.empty() ? err : out) << usage;
    return args.empty() ? 2 : 0;
  }
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  if (args[0] == "prototypes") return RunPrototypes(rest, out, err);
  err << "exosense rooms: unknown subcommand '" << args[0] << "'\n" << usage;
  return 2;
}

}  // namespace exo::cli
