// Wire form of session uploads (api/exosense.proto "Sessions") and relocalisation answers: the
// device client writes these, the server reads them back into the core types the store takes.
// Reading checks what must hold before anything is allocated (grid sizes against their values,
// finite poses); the store validates the rest.
#ifndef EXO_API_SESSION_CONVERSIONS_H_
#define EXO_API_SESSION_CONVERSIONS_H_

#include <string>

#include "api/exosense.pb.h"
#include "core/grid_map.h"
#include "core/map_sink.h"
#include "core/status.h"

namespace exo::api {

// Largest grid a message may carry: 4,096 x 4,096 cells (a 40 m room at 1 cm).
inline constexpr int64_t kMaxGridCells = int64_t{1} << 24;
// Cell sides an uploaded grid may have: terrain is mapped at 2 cm (the paper); finer cells only
// multiply every later computation over the grid.
inline constexpr double kMinGridResolutionM = 0.01;
inline constexpr double kMaxGridResolutionM = 1.0;
// A room label: 0-64 of a-z, 0-9, '_' and '-' (e.g. "living_room"; empty = unlabelled). Labels
// are shown to clinicians: no markup, no spaces, nothing to escape.
Status ValidateLabel(const std::string& label, const std::string& what);

// A layer's values in wire order: row-major with i fastest (cell (i, j) at j * size_x + i).
void AppendLayerValues(const core::GridMap::Layer& layer,
                       google::protobuf::RepeatedField<float>* values);

v1::Grid ToProto(const core::GridMap& grid);
StatusOr<core::GridMap> FromProto(const v1::Grid& grid);

v1::SessionCreate ToProto(const std::string& map_name, const core::SessionInfo& info);
core::SessionInfo FromProto(const v1::SessionCreate& create);

v1::SessionChunk ToProto(const core::SessionChunk& chunk);  // Without its id (the URL has it).
StatusOr<core::SessionChunk> FromProto(const v1::SessionChunk& chunk, std::string chunk_id);

// Rooms and poses of this session only (edges and whole contents are not uploaded).
StatusOr<v1::CommitRequest> ToProto(const core::VersionRequest& request, int64_t session_id);
StatusOr<core::VersionRequest> FromProto(const v1::CommitRequest& request, int64_t session_id);

}  // namespace exo::api

#endif  // EXO_API_SESSION_CONVERSIONS_H_
