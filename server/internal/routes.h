// The server's route groups, each registered with the Router that checks who may call them.
// Internal to server/.
#ifndef EXO_SERVER_INTERNAL_ROUTES_H_
#define EXO_SERVER_INTERNAL_ROUTES_H_

#include "server/internal/http.h"

namespace exo::server {
class RelocaliserCache;
class RequestMetrics;
}  // namespace exo::server

namespace exo::server::internal {

class MergeWorker;
class ResponseCache;

// map_routes.cc: GET /v1/maps, /v1/maps/{id}, rooms, terrain, keyframe images.
// Rendered terrain answers are kept in `cache`; rendering takes a slot of `render_limit`.
void AddMapRoutes(Router& router, storage::MapStore* store, ResponseCache* cache,
                  WorkLimit* render_limit);
// version_routes.cc: GET /v1/maps/{id}/versions, .../versions/{v}/keyframes|trajectory|graph,
// .../versions/{a}/diff/{b}.
void AddVersionRoutes(Router& router, storage::MapStore* store);
// session_routes.cc: POST /v1/sessions, GET /v1/sessions/{id}, PUT .../chunks/{c}, commit, abort.
void AddSessionRoutes(Router& router, storage::MapStore* store);
// relocalise_routes.cc: POST /v1/maps/{id}/relocalise.
// Each query takes a slot of `limit` while it decodes and localises.
void AddRelocaliseRoutes(Router& router, RelocaliserCache* cache, RequestMetrics* metrics,
                         WorkLimit* limit);

// merge_routes.cc: POST /v1/maps/{id}/merges (202, the job), GET /v1/maps/{id}/jobs,
// GET /v1/jobs/{id}. Jobs run on `worker`.
void AddMergeRoutes(Router& router, storage::MapStore* store, MergeWorker* worker);

// viewer_routes.cc: GET/PUT /v1/maps/{id}/profile, PUT .../rooms/{r}/label (a new version),
// GET .../accessibility (answers kept in `cache`, computed in a slot of `render_limit`), and the
// web viewer's files at /ui/.
void AddViewerRoutes(Router& router, storage::MapStore* store, ResponseCache* cache,
                     WorkLimit* render_limit);

}  // namespace exo::server::internal

#endif  // EXO_SERVER_INTERNAL_ROUTES_H_
