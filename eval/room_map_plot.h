// The paper's Fig. 7 as a PNG: a multi-floor map with each room's terrain coloured by its room
// type, one top-view panel per floor side by side (x right, y up, equal scale in all panels),
// shaded by height within the floor, with a legend of the types and a scale bar. Rendering uses
// OpenCV (an implementation detail: no OpenCV type in this header).
#ifndef EXO_EVAL_ROOM_MAP_PLOT_H_
#define EXO_EVAL_ROOM_MAP_PLOT_H_

#include <string>
#include <vector>

#include "core/grid_map.h"
#include "core/status.h"

namespace exo::eval {

struct RoomMapEntry {
  const core::GridMap* grid = nullptr;  // The room's fused terrain; must outlive the call.
  std::string layer = "elevation";      // Height layer [m]; NaN cells are not drawn.
  std::string type;                     // Room type ("kitchen", ...): the colour.
  int floor = 0;                        // The panel.
};

struct RoomMapPlotOptions {
  int panel_px = 560;  // Side of each floor's square panel [px], [100, 4000]. Default: 560.
  std::string title;   // Empty = none.
};

// InvalidArgument for no room, a null grid or a missing layer, a panel size out of range, no
// known cell at all, or a file that cannot be opened (named); DataLoss when writing fails.
Status WriteRoomMapPlot(const std::string& path, const std::vector<RoomMapEntry>& rooms,
                        const RoomMapPlotOptions& options = {});

}  // namespace exo::eval

#endif  // EXO_EVAL_ROOM_MAP_PLOT_H_
