// Prototypes for the built-in room labeller (rooms::PrototypeRoomLabeler) from a labelled
// recording: the keyframes the mapper would pick, each labelled by the room sample nearest in
// time (the simulator's groundtruth/rooms_per_frame.txt, or a clinician's annotation of a first
// session in the same format), and a few of them per room type, evenly spread along the route,
// become the prototypes. `exosense rooms prototypes` writes them as a file that `exosense map
// --room-labeller` reads.
#ifndef EXO_PIPELINE_ROOM_PROTOTYPES_H_
#define EXO_PIPELINE_ROOM_PROTOTYPES_H_

#include <memory>
#include <vector>

#include "core/status.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/keyframe_selector.h"
#include "pipeline/offline_mapper.h"
#include "pipeline/rooms/prototype_room_labeler.h"

namespace exo::pipeline {

struct RoomPrototypeOptions {
  int per_type = 5;  // Prototypes per room type (fewer when it has fewer keyframes). Default: 5.
  // Keyframe selection on the sequence's groundtruth (heading turns when it names the up axis).
  KeyframeSelectorOptions keyframes;
  rooms::PrototypeLabelerOptions labeller;
  std::string rgbd_sensor;  // Default: empty = the first RGB-D stream.
  Status Validate() const;
};

struct RoomPrototypes {
  std::unique_ptr<rooms::PrototypeRoomLabeler> labeller;
  std::vector<size_t> frames;  // Stream indices of the prototype frames, in the order learnt.
  size_t keyframes = 0;        // Labelled keyframes they were chosen from.
};

// Fails when the sequence has no RGB-D stream or groundtruth, no keyframe falls in a labelled
// room, or an image cannot be read (the error names the file).
StatusOr<RoomPrototypes> TrainRoomPrototypes(const Sequence& sequence,
                                             const std::vector<RoomLabelSample>& samples,
                                             const RoomPrototypeOptions& options);

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_ROOM_PROTOTYPES_H_
