// `exosense merge`: fold a committed session (or another version) of a home into a base version as
// a new version, through the same merge job the server runs (server/merge_job.h). With --dataset,
// the recording is first mapped into the store as a new session by `exosense map`.
#include <iostream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "pipeline/place/vocabulary.h"
#include "server/merge_job.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

constexpr char kUsage[] =
    "usage: exosense merge --db FILE --map NAME (--session ID | --version ID | --dataset DIR) "
    "[flags]\n\n"
    "Folds a session (or another version) of a home into a base version: relocalises its\n"
    "keyframes against the base, agrees on one alignment over the whole session, optimises the\n"
    "joint pose graph, matches rooms, re-fuses their terrain, and writes one new version whose\n"
    "parents are both inputs. A session that cannot be aligned (another home, too few matches,\n"
    "an inconsistent consensus) fails with the reason and nothing is written.\n";

nlohmann::json JobJson(const storage::JobRecord& job) {
  nlohmann::json j{{"job_id", job.id},
                   {"map_id", job.map_id},
                   {"state", storage::JobStateName(job.state)},
                   {"parameters", nlohmann::json::parse(job.parameters_json, nullptr, false)}};
  if (job.result_version_id) j["version_id"] = *job.result_version_id;
  if (!job.error.empty()) j["error"] = job.error;
  if (!job.result_json.empty()) {
    j["result"] = nlohmann::json::parse(job.result_json, nullptr, false);
  }
  return j;
}

}  // namespace

int RunMergeCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string db, map_name, dataset, poses = "odometry", rooms = "auto", vocabulary = "default";
  int session = 0, version = 0, base = 0, threads = 2;
  bool json = false, quiet = false;
  FlagSet flags("merge", kUsage);
  flags.AddString("db", &db, "map store file", true);
  flags.AddString("map", &map_name, "map (home) name", true);
  flags.AddInt("session", &session, "committed session to merge (see `exosense db stats`)");
  flags.AddInt("version", &version, "or: a version whose keyframes the base lacks");
  flags.AddString("dataset", &dataset,
                  "or: a recording, mapped into the store first as a new session");
  flags.AddString("poses", &poses, "with --dataset: pose source (see `exosense map --help`)");
  flags.AddString("rooms", &rooms, "with --dataset: room labels (see `exosense map --help`)");
  flags.AddInt("base", &base, "base version (default: the latest without the session)");
  flags.AddString("vocabulary", &vocabulary, "vocabulary file, or 'default' (shipped)");
  flags.AddInt("threads", &threads, "relocalisation threads (default: 2)");
  flags.AddBool("json", &json, "print the job as JSON");
  flags.AddBool("quiet", &quiet, "no progress on stderr");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense merge: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if ((session > 0) + (version > 0) + !dataset.empty() != 1) {
    err << "exosense merge: give exactly one of --session, --version and --dataset\n";
    return 2;
  }
  if (session < 0 || version < 0 || base < 0 || threads < 1) {
    err << "exosense merge: ids must be positive and --threads at least 1\n";
    return 2;
  }
  StatusOr<pipeline::place::Vocabulary> vocab = pipeline::place::Vocabulary::Load(
      vocabulary == "default" ? pipeline::place::DefaultVocabularyPath() : vocabulary);
  if (!vocab.ok()) {
    err << "exosense merge: --vocabulary: " << vocab.status().message() << "\n";
    return 1;
  }
  if (!dataset.empty()) {
    // The recording becomes a session of the map first, exactly as `exosense map` stores it.
    std::ostringstream mapped;
    const int code = RunMapCommand({"--dataset", dataset, "--db", db, "--map", map_name, "--poses",
                                    poses, "--rooms", rooms, "--json", "--quiet"},
                                   mapped, err);
    if (code != 0) {
      err << "exosense merge: mapping " << dataset << " failed; nothing was merged\n";
      return code;
    }
    const nlohmann::json result = nlohmann::json::parse(mapped.str(), nullptr, false);
    if (!result.is_object() || !result.contains("session_id")) {
      err << "exosense merge: `exosense map` did not report its session\n";
      return 1;
    }
    session = result["session_id"].get<int>();
    if (!quiet) err << "exosense merge: " << dataset << " stored as session " << session << "\n";
  }
  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(db);
  if (!store.ok()) {
    err << "exosense merge: " << store.status().message() << "\n";
    return 1;
  }
  StatusOr<storage::MapSummary> map = (*store)->FindMap(map_name);
  if (!map.ok()) {
    err << "exosense merge: " << map.status().message() << "\n";
    return 1;
  }
  server::MergeSpec spec;
  spec.map_id = map->id;
  if (session > 0) spec.session_id = session;
  if (version > 0) spec.version_id = version;
  if (base > 0) spec.base_version_id = base;
  if (Status s = server::CheckMergeSpec(store->get(), spec); !s.ok()) {
    err << "exosense merge: " << s.message() << "\n";
    return 1;
  }
  StatusOr<int64_t> job_id = (*store)->CreateJob(map->id, "merge", server::MergeSpecJson(spec));
  if (!job_id.ok()) {
    err << "exosense merge: " << job_id.status().message() << "\n";
    return 1;
  }
  server::MergeJobOptions options;
  options.merge.threads = threads;
  std::string last_stage;
  int last_percent = -10;
  auto progress = [&](const std::string& stage, double fraction) {
    const int percent = static_cast<int>(100.0 * fraction);
    if (quiet || (stage == last_stage && percent < last_percent + 10)) return;
    last_stage = stage;
    last_percent = percent;
    err << "merge job " << *job_id << ": " << stage << " (" << percent << "%)\n";
  };
  StatusOr<storage::JobRecord> job = server::RunMergeJob(
      store->get(), *job_id, std::make_shared<const pipeline::place::Vocabulary>(*std::move(vocab)),
      options, progress);
  if (!job.ok()) {
    err << "exosense merge: job " << *job_id << ": " << job.status().message() << "\n";
    return 1;
  }
  const nlohmann::json j = JobJson(*job);
  if (json) {
    out << j.dump(2) << "\n";
  } else if (job->state == storage::JobState::kSucceeded) {
    const nlohmann::json& r = j["result"];
    out << "merge job " << job->id << ": version " << *job->result_version_id << " (parents "
        << r["parents"].dump() << "), " << r.value("keyframes_kept", 0) << " keyframes kept, "
        << r.value("keyframes_absorbed", 0) << " absorbed, " << r["consensus"].value("fixes", 0)
        << " fixes agree\n";
  }
  if (job->state != storage::JobState::kSucceeded) {
    err << "exosense merge: job " << job->id << " failed: " << job->error << "\n";
    return 1;
  }
  return 0;
}

}  // namespace exo::cli
