// Rooms from labelled keyframes (paper III-C; DESIGN.md "Rooms are label segments split further by
// floor and spatial connectivity"):
//  1. floors: a keyframe's floor is given, or comes from its height: level round((z - z0) / h)
//     with h = floor_height_m and z0 the lowest keyframe (or floor0_z_m). A keyframe further than
//     stairs_tolerance_m from its level is between floors: on the stairs, whatever its image says;
//  2. labels smoothed over time (each keyframe's evidence optionally taken from the image of the
//     keyframe view_lead_m behind it on the path, since a forward camera looks ahead): Viterbi on
//     an HMM whose states are the room classes, emissions the keyframes' label distributions
//     (floored at min_probability) and a per-keyframe switch probability, so a blip of a few
//     keyframes does not make a room; runs shorter than min_segment_keyframes left after that join
//     a neighbour on the same floor;
//  3. segments: runs of one label on one floor (a stairs run spans floors), also cut where
//     consecutive keyframes are more than max_step_m apart (a gap in the data);
//  4. rooms: segments of one label on one floor whose keyframes come within join_distance_m of
//     each other (horizontally) are one room: a revisit joins the earlier visit, while two kitchens
//     on two floors, or two far-apart corridors, stay two rooms. Stairs segments join across
//     floors (one stairwell).
#ifndef EXO_PIPELINE_ROOMS_ROOM_SEGMENTATION_H_
#define EXO_PIPELINE_ROOMS_ROOM_SEGMENTATION_H_

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/map_sink.h"
#include "core/status.h"

namespace exo::pipeline::rooms {

struct RoomKeyframe {
  core::KeyframeRef ref;
  double timestamp_s = 0.0;                           // Keyframes are passed in increasing time.
  Eigen::Vector3d p_world = Eigen::Vector3d::Zero();  // Body position [m], world z up.
  std::optional<int> floor;  // When known (e.g. from a floor plan); else from the height.
  // Distribution over room classes (any labeller, clinician overrides applied); empty = no
  // evidence (e.g. a rejected or unlabelled keyframe).
  std::vector<core::LabelScore> labels;
};

struct RoomSegmentationOptions {
  double floor_height_m = 2.8;       // Floor-to-floor height. Default: 2.8 m (home-2floor).
  std::optional<double> floor0_z_m;  // Body height on floor 0. Default: the lowest keyframe's.
  // Further than this from its floor's level, a keyframe is on the stairs. Default: 0.6 m.
  double stairs_tolerance_m = 0.6;
  std::string stairs_label = "stairs";
  // HMM: probability that the room changes between two keyframes. Default: 0.05 (a keyframe
  // every 0.3 m; with confident labels a run must be ~4 keyframes to beat staying).
  double switch_probability = 0.05;
  double min_probability = 0.02;  // Floor of the emissions. Default: 0.02.
  int min_segment_keyframes = 3;  // Shorter runs join a neighbour. Default: 3.
  double max_step_m = 2.5;        // Gap between consecutive keyframes that cuts a segment.
  double join_distance_m = 1.0;   // Segments this close (horizontally) are one room.
  // How far ahead of the body a keyframe's image looks, along the walked path [m]: a forward
  // camera shows the next room before the body is in it (at doors, a view of the next room is
  // the rule). A keyframe's label evidence is then the image of the keyframe this far behind it
  // on the path (the first keyframes use the first image). Default: 0 = its own image.
  double view_lead_m = 0.0;
  // Heights and distances finite and > 0 (tolerance < floor_height_m / 2; view lead >= 0),
  // probabilities in (0, 1), stairs label non-empty, min_segment_keyframes >= 1.
  Status Validate() const;
};

struct RoomSegmentation {
  // Rooms ordered by their first keyframe; room_id = index; keyframes in input order.
  std::vector<core::RoomData> rooms;
  std::vector<int> room_of_keyframe;  // Index into rooms, per input keyframe.
  std::vector<std::string> labels;    // Smoothed label per input keyframe.
  std::vector<int> floors;            // Floor per input keyframe (stairs: its nearest level).
};

// A keyframe as SegmentRooms sees it: ref {session_id, seq}, time, the body position of
// T_world_body and room_labels. Floor unknown (from the height).
RoomKeyframe MakeRoomKeyframe(const core::KeyframeData& keyframe, int64_t session_id);

// Fails on decreasing timestamps, non-finite positions or labels without a class; an empty input
// gives no rooms. Every keyframe ends up in exactly one room.
StatusOr<RoomSegmentation> SegmentRooms(const std::vector<RoomKeyframe>& keyframes,
                                        const RoomSegmentationOptions& options);

}  // namespace exo::pipeline::rooms

#endif  // EXO_PIPELINE_ROOMS_ROOM_SEGMENTATION_H_
