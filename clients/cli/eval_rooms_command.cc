// `exosense eval rooms`: the rooms of a stored map version against the room each keyframe's body
// was in (the simulator's groundtruth/rooms_per_frame.txt, or a clinician's annotation in the same
// format): the fraction of keyframes whose room has the right label and floor, per true label.

#include <algorithm>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <ostream>

#include "clients/cli/commands.h"
#include "clients/cli/eval_terrain_command.h"
#include "clients/cli/flags.h"
#include "clients/cli/store_access.h"
#include "pipeline/offline_mapper.h"

namespace exo::cli {

int RunEvalRooms(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string db, map_name, version_flag = "latest", dataset, labels_flag = "auto";
  std::string stairs_label = "stairs";
  bool json = false;
  FlagSet flags("eval rooms",
                "Compares a stored map version's rooms with the room each keyframe's body was in\n"
                "(the label sample nearest in time): a keyframe is correct when its room has the\n"
                "true room's label. Its floor is scored apart, except in the stairwell, which\n"
                "spans floors. Keyframes in no true room are not counted.");
  flags.AddString("db", &db, "map store file", true);
  flags.AddString("map", &map_name, "map name", true);
  flags.AddString("version", &version_flag, "version id, or latest");
  flags.AddString("dataset", &dataset, "the mapped recording (for --labels auto)");
  flags.AddString("labels", &labels_flag,
                  "true rooms over time: auto (DATASET/groundtruth/rooms_per_frame.txt) or a file "
                  "of lines 't room_index room_type floor'");
  flags.AddString("stairs-label", &stairs_label, "true label of stairwells (no floor scored)");
  flags.AddBool("json", &json, "print the result as JSON");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense eval rooms: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (labels_flag == "auto" && dataset.empty()) {
    err << "exosense eval rooms: --labels auto needs --dataset\n";
    return 2;
  }
  StatusOr<std::optional<int64_t>> version_id = ParseId("version", version_flag, "latest");
  if (!version_id.ok()) {
    err << "exosense eval rooms: " << version_id.status().message() << "\n";
    return 2;
  }
  const std::optional<int64_t> version = *version_id;
  const std::string labels_path = RoomLabelsPath(labels_flag, dataset);
  StatusOr<std::vector<pipeline::RoomLabelSample>> truth = pipeline::ReadRoomLabels(labels_path);
  if (!truth.ok()) {
    err << "exosense eval rooms: --labels: " << truth.status().message() << "\n";
    return 1;
  }
  if (truth->empty()) {
    err << "exosense eval rooms: " << labels_path << " has no samples\n";
    return 1;
  }
  StatusOr<StoreMap> opened = OpenMapForReading(db, map_name);
  if (!opened.ok()) {
    err << "exosense eval rooms: " << opened.status().message() << "\n";
    return 1;
  }
  storage::MapStore& store = *opened->store;
  StatusOr<std::vector<storage::KeyframeRecord>> keyframes =
      store.ListKeyframes(opened->map.id, version);
  StatusOr<std::vector<storage::RoomRecord>> rooms = store.ListRooms(opened->map.id, version);
  for (const Status& s : {keyframes.status(), rooms.status()}) {
    if (!s.ok()) {
      err << "exosense eval rooms: " << s.message() << "\n";
      return 1;
    }
  }
  std::map<int64_t, const storage::RoomRecord*> room_of;
  for (const storage::RoomRecord& room : *rooms) {
    for (int64_t id : room.keyframe_ids) room_of[id] = &room;
  }
  struct Count {
    size_t keyframes = 0, correct = 0;
  };
  Count all, floors;
  std::map<std::string, std::map<std::string, size_t>> confusion;  // Truth -> given -> count.
  for (const storage::KeyframeRecord& kf : *keyframes) {
    const pipeline::RoomLabelSample* it = pipeline::NearestRoomLabel(*truth, kf.timestamp_s);
    if (it->room < 0) continue;
    const auto room = room_of.find(kf.id);
    const std::string given = room == room_of.end() ? "(none)" : room->second->label;
    const bool ok = given == it->label;
    ++all.keyframes;
    all.correct += ok;
    if (it->label != stairs_label) {
      ++floors.keyframes;
      floors.correct += room != room_of.end() && room->second->floor == it->floor;
    }
    ++confusion[it->label][given];
  }
  if (all.keyframes == 0) {
    err << "exosense eval rooms: no keyframe of the version lies in a true room\n";
    return 1;
  }
  const auto fraction = [](const Count& c) {
    return c.keyframes == 0 ? 0.0 : static_cast<double>(c.correct) / c.keyframes;
  };
  // Per true label, from its row of the confusion table.
  std::map<std::string, Count> by_label;
  nlohmann::json per_label = nlohmann::json::object();
  for (const auto& [label, given] : confusion) {
    Count& count = by_label[label];
    for (const auto& [name, n] : given) count.keyframes += n;
    count.correct = given.count(label) ? given.at(label) : 0;
    per_label[label] = {
        {"keyframes", count.keyframes}, {"correct", fraction(count)}, {"given", given}};
  }
  const nlohmann::json result = {{"keyframes", all.keyframes},
                                 {"correct", fraction(all)},
                                 {"floor_correct", fraction(floors)},
                                 {"rooms", rooms->size()},
                                 {"per_label", per_label}};
  if (json) {
    out << result.dump(2) << "\n";
    return 0;
  }
  out << "rooms: " << all.correct << " of " << all.keyframes << " keyframes in the right room ("
      << FormatFixed(100.0 * fraction(all), 1) << "%), floor right for "
      << FormatFixed(100.0 * fraction(floors), 1) << "% (outside stairwells); " << rooms->size()
      << " rooms\n";
  for (const auto& [label, count] : by_label) {
    out << "  " << label << ": " << count.correct << " of " << count.keyframes << "\n";
  }
  return 0;
}

}  // namespace exo::cli
