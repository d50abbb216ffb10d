#include "core/map_sink.h"

namespace exo::core {

const char* EdgeKindName(EdgeKind kind) {
  switch (kind) {
    case EdgeKind::kOdometry:
      return "odometry";
    case EdgeKind::kLoop:
      return "loop";
    case EdgeKind::kInterSession:
      return "inter_session";
  }
  return "?";
}

StatusOr<EdgeKind> ParseEdgeKind(const std::string& name) {
  for (EdgeKind kind : {EdgeKind::kOdometry, EdgeKind::kLoop, EdgeKind::kInterSession}) {
    if (name == EdgeKindName(kind)) return kind;
  }
  return InvalidArgumentError("unknown graph edge kind '" + name + "'");
}

}  // namespace exo::core
