// Merge job routes (issue 9): an admin asks for a session (or another version) to be folded into
// the map; the job runs in the background (internal/merge_worker.h) and is polled for its state.
#include <nlohmann/json.hpp>

#include "api/exosense.pb.h"
#include "server/internal/merge_worker.h"
#include "server/merge_job.h"
// Last (see http.h).
#include "server/internal/routes.h"

namespace exo::server::internal {
namespace {

api::v1::Job ToProto(const storage::JobRecord& job) {
  api::v1::Job out;
  out.set_id(job.id);
  out.set_map_id(job.map_id);
  out.set_kind(job.kind);
  out.set_state(storage::JobStateName(job.state));
  out.set_progress(job.progress);
  out.set_error(job.error);
  if (job.result_version_id) out.set_result_version_id(*job.result_version_id);
  out.set_created_at_s(job.created_at_s);
  out.set_updated_at_s(job.updated_at_s);
  out.set_parameters_json(job.parameters_json);
  out.set_result_json(job.result_json);
  const nlohmann::json r = nlohmann::json::parse(job.result_json, nullptr, false);
  if (job.state == storage::JobState::kSucceeded && r.is_object()) {
    api::v1::MergeSummary* m = out.mutable_merge();
    for (const nlohmann::json& p : r.value("parents", nlohmann::json::array())) {
      if (p.is_number_integer()) m->add_parent_ids(p.get<int64_t>());
    }
    m->set_incoming_keyframes(r.value("incoming_keyframes", 0));
    m->set_relocalised(r.value("relocalised", 0));
    m->set_consensus_fixes(r.value("consensus", nlohmann::json::object()).value("fixes", 0));
    m->set_keyframes_kept(r.value("keyframes_kept", 0));
    m->set_keyframes_absorbed(r.value("keyframes_absorbed", 0));
    m->set_rooms_matched(r.value("rooms_matched", 0));
    m->set_rooms_added(r.value("rooms_added", 0));
    m->set_terrain_changes(
        static_cast<int32_t>(r.value("terrain_changes", nlohmann::json::array()).size()));
    m->set_reused(r.value("reused", false));
  }
  return out;
}

Status CreateMerge(storage::MapStore* store, MergeWorker* worker, const httplib::Request& req,
                   httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, ParseId(req.matches[1], "map id"));
  api::v1::MergeRequest body;
  EXO_RETURN_IF_ERROR(ParseBody(req, &body));
  if ((body.session_id() > 0) == (body.version_id() > 0) || body.session_id() < 0 ||
      body.version_id() < 0 || body.base_version_id() < 0) {
    return InvalidArgumentError(
        "give exactly one of session_id and version_id (positive ids); base_version_id >= 0");
  }
  MergeSpec spec;
  spec.map_id = map_id;
  if (body.session_id() > 0) spec.session_id = body.session_id();
  if (body.version_id() > 0) spec.version_id = body.version_id();
  if (body.base_version_id() > 0) spec.base_version_id = body.base_version_id();
  EXO_RETURN_IF_ERROR(CheckMergeSpec(store, spec));
  EXO_ASSIGN_OR_RETURN(int64_t job_id, store->CreateJob(map_id, "merge", MergeSpecJson(spec)));
  EXO_RETURN_IF_ERROR(
      store->AppendAudit({.actor = AuditActor(Caller()),
                          .action = "api.merge.create",
                          .map_id = map_id,
                          .details_json = nlohmann::json{{"job_id", job_id}}.dump()}));
  worker->Enqueue(job_id);
  EXO_ASSIGN_OR_RETURN(storage::JobRecord job, store->GetJob(job_id));
  res.set_header("Location", "/v1/jobs/" + std::to_string(job_id));
  Reply(req, res, ToProto(job), 202);
  return Status::Ok();
}

Status GetJob(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t job_id, ParseId(req.matches[1], "job id"));
  EXO_ASSIGN_OR_RETURN(storage::JobRecord job, store->GetJob(job_id));
  Reply(req, res, ToProto(job));
  return Status::Ok();
}

Status ListJobs(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, ParseId(req.matches[1], "map id"));
  EXO_RETURN_IF_ERROR(store->GetMap(map_id).status());
  EXO_ASSIGN_OR_RETURN(std::vector<storage::JobRecord> jobs, store->ListJobs(map_id));
  api::v1::JobList out;
  for (const storage::JobRecord& j : jobs) *out.add_jobs() = ToProto(j);
  Reply(req, res, out);
  return Status::Ok();
}

}  // namespace

void AddMergeRoutes(Router& router, storage::MapStore* store, MergeWorker* worker) {
  auto bind = [store](StoreHandler fn) { return WithStore(store, fn); };
  router.Add("POST", R"(/v1/maps/([^/]+)/merges)", Action::kMerge, Object::kMap,
             [store, worker](const httplib::Request& req, httplib::Response& res) {
               return CreateMerge(store, worker, req, res);
             });
  router.Add("GET", R"(/v1/maps/([^/]+)/jobs)", Action::kMerge, Object::kMap, bind(&ListJobs));
  router.Add("GET", R"(/v1/jobs/([^/]+))", Action::kMerge, Object::kJob, bind(&GetJob));
}

}  // namespace exo::server::internal
