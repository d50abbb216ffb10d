// Session upload routes: a device creates a session in its home, stores chunks (idempotent by
// chunk id, so an upload resumes after a dropped connection or a server restart: GET the session
// for the chunk ids already stored), then commits it as a new map version or aborts it.
#include <nlohmann/json.hpp>

#include "api/exosense.pb.h"
#include "api/session_conversions.h"
// Last (see http.h).
#include "server/internal/routes.h"

namespace exo::server::internal {
namespace {

api::v1::Session ToProto(const storage::SessionRecord& s, const std::vector<std::string>& chunks) {
  api::v1::Session out;
  out.set_id(s.id);
  out.set_map_id(s.map_id);
  out.set_state(storage::SessionStateName(s.state));
  out.set_device(s.info.device);
  out.set_created_at_s(s.created_at_s);
  out.set_keyframe_count(s.keyframe_count);
  out.set_submap_count(s.submap_count);
  out.set_imu_sample_count(s.imu_sample_count);
  for (const std::string& c : chunks) out.add_chunk_ids(c);
  return out;
}

Status Audit(storage::MapStore* store, const std::string& action, int64_t map_id,
             nlohmann::json details) {
  return store->AppendAudit({.actor = AuditActor(Caller()),
                             .action = action,
                             .map_id = map_id,
                             .details_json = details.dump()});
}

StatusOr<int64_t> SessionId(const httplib::Request& req) {
  return ParseId(req.matches[1], "session id");
}

Status ReplySession(storage::MapStore* store, int64_t session_id, const httplib::Request& req,
                    httplib::Response& res, int http_status) {
  EXO_ASSIGN_OR_RETURN(storage::SessionRecord session, store->GetSession(session_id));
  EXO_ASSIGN_OR_RETURN(std::vector<std::string> chunks, store->ListChunkIds(session_id));
  api::v1::Session out = ToProto(session, chunks);
  if (session.state == storage::SessionState::kCommitted) {
    // So that a client whose commit answer was lost learns the version it wrote.
    EXO_ASSIGN_OR_RETURN(std::vector<storage::VersionRecord> versions,
                         store->ListVersions(session.map_id));
    for (const storage::VersionRecord& v : versions) {
      if (v.session_id == session_id) out.set_version_id(v.id);
    }
  }
  Reply(req, res, out, http_status);
  return Status::Ok();
}

Status CreateSession(storage::MapStore* store, const httplib::Request& req,
                     httplib::Response& res) {
  api::v1::SessionCreate create;
  EXO_RETURN_IF_ERROR(ParseBody(req, &create));
  if (!MaySeeMap(Caller(), create.map_name())) {
    return PermissionDeniedError("this token may not upload to home '" +
                                 create.map_name().substr(0, 64) + "'");
  }
  EXO_ASSIGN_OR_RETURN(int64_t session_id,
                       store->BeginSession(create.map_name(), api::FromProto(create)));
  EXO_ASSIGN_OR_RETURN(storage::SessionRecord session, store->GetSession(session_id));
  EXO_RETURN_IF_ERROR(Audit(store, "api.session.create", session.map_id,
                            {{"session_id", session_id}, {"device", create.device()}}));
  res.set_header("Location", "/v1/sessions/" + std::to_string(session_id));
  return ReplySession(store, session_id, req, res, 201);
}

Status GetSession(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t session_id, SessionId(req));
  return ReplySession(store, session_id, req, res, 200);
}

Status PutChunk(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t session_id, SessionId(req));
  api::v1::SessionChunk body;
  EXO_RETURN_IF_ERROR(ParseBody(req, &body));
  EXO_ASSIGN_OR_RETURN(core::SessionChunk chunk, api::FromProto(body, req.matches[2]));
  EXO_RETURN_IF_ERROR(store->AppendChunk(session_id, chunk));
  EXO_ASSIGN_OR_RETURN(storage::SessionRecord session, store->GetSession(session_id));
  api::v1::ChunkAck ack;
  ack.set_session_id(session_id);
  ack.set_chunk_id(chunk.chunk_id);
  ack.set_keyframe_count(session.keyframe_count);
  Reply(req, res, ack);
  return Status::Ok();
}

Status Commit(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t session_id, SessionId(req));
  api::v1::CommitRequest body;
  EXO_RETURN_IF_ERROR(ParseBody(req, &body));
  EXO_ASSIGN_OR_RETURN(core::VersionRequest request, api::FromProto(body, session_id));
  EXO_ASSIGN_OR_RETURN(int64_t version_id, store->CommitSession(session_id, request));
  EXO_ASSIGN_OR_RETURN(storage::SessionRecord session, store->GetSession(session_id));
  EXO_RETURN_IF_ERROR(Audit(store, "api.session.commit", session.map_id,
                            {{"session_id", session_id}, {"version_id", version_id}}));
  api::v1::CommitResult result;
  result.set_session_id(session_id);
  result.set_version_id(version_id);
  Reply(req, res, result);
  return Status::Ok();
}

Status Abort(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t session_id, SessionId(req));
  EXO_RETURN_IF_ERROR(store->AbortSession(session_id));
  EXO_ASSIGN_OR_RETURN(storage::SessionRecord session, store->GetSession(session_id));
  EXO_RETURN_IF_ERROR(
      Audit(store, "api.session.abort", session.map_id, {{"session_id", session_id}}));
  return ReplySession(store, session_id, req, res, 200);
}

}  // namespace

void AddSessionRoutes(Router& router, storage::MapStore* store) {
  auto bind = [store](StoreHandler fn) { return WithStore(store, fn); };
  router.Add("POST", "/v1/sessions", Action::kUpload, Object::kNone, bind(&CreateSession));
  router.Add("GET", R"(/v1/sessions/([^/]+))", Action::kUpload, Object::kSession,
             bind(&GetSession));
  router.Add("PUT", R"(/v1/sessions/([^/]+)/chunks/([^/]+))", Action::kUpload, Object::kSession,
             bind(&PutChunk));
  router.Add("POST", R"(/v1/sessions/([^/]+)/commit)", Action::kUpload, Object::kSession,
             bind(&Commit));
  router.Add("POST", R"(/v1/sessions/([^/]+)/abort)", Action::kUpload, Object::kSession,
             bind(&Abort));
}

}  // namespace exo::server::internal
