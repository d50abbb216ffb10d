#include "tests/store_reliability.h"

#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <optional>
#include <sstream>

namespace exo::testing {
namespace {

namespace fs = std::filesystem;
using storage::CheckLevel;
using storage::CheckReport;
using storage::KeyframeRecord;
using storage::MapStore;
using storage::SessionRecord;
using storage::SessionState;
using storage::VersionRecord;

constexpr double kPoseTolerance = 1e-12;  // Poses are stored as doubles: exact up to renormalising.

std::string IdList(const std::vector<int64_t>& ids) {
  std::string text;
  for (int64_t id : ids) text += (text.empty() ? "" : ",") + std::to_string(id);
  return text;
}

// Where the stores live: tmpfs (/dev/shm) when there is one, else the temporary directory. None
// of these tests checks durability against power loss -- SIGKILL leaves the page cache intact and
// the fault VFS decides the outcome of every sync itself -- but the store syncs on every commit
// (synchronous=FULL), and on a busy disk those fsyncs were ~80% of the run time.
fs::path TestRoot() {
  std::error_code error;
  if (fs::is_directory("/dev/shm", error) && ::access("/dev/shm", W_OK) == 0) return "/dev/shm";
  return fs::temp_directory_path();
}

}  // namespace

std::string Join(const std::vector<std::string>& lines) {
  std::string text;
  for (const std::string& line : lines) text += "\n  " + line;
  return text;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

void VersionChecker::CheckVersions(const std::vector<VersionRecord>& versions,
                                   const std::set<size_t>& deep,
                                   std::vector<std::string>* problems) {
  // The sessions each version holds, and the newest version that is not pending (the served one
  // when a later version was written).
  std::map<int64_t, std::set<int64_t>> sessions_of;
  std::optional<int64_t> served;
  for (size_t i = 0; i < versions.size(); ++i) {
    const VersionRecord& v = versions[i];
    const std::string name = "version " + std::to_string(v.id);
    const std::vector<int64_t> served_parent =
        served ? std::vector<int64_t>{*served} : std::vector<int64_t>{};
    std::set<int64_t> sessions;
    if (v.kind == "session" && v.session_id) {
      // CommitSession stacks on the served version (the map's first version on none): every later
      // session is pending on it until a merge (VersionRecord).
      if (v.parent_ids != served_parent) {
        problems->push_back(name + " has parents [" + IdList(v.parent_ids) + "], expected [" +
                            IdList(served_parent) + "] (the served version)");
        continue;
      }
      if (served) sessions = sessions_of[*served];
      sessions.insert(*v.session_id);
    } else if (v.kind == "merge" && v.parent_ids.size() == 2 && served &&
               v.parent_ids[0] == *served && sessions_of.count(v.parent_ids[1]) > 0) {
      // A merge job's result: the served version and a session version, both of whose sessions.
      for (int64_t parent : v.parent_ids) {
        sessions.insert(sessions_of[parent].begin(), sessions_of[parent].end());
      }
    } else {
      problems->push_back(name + " is neither a session version nor a merge of the served one " +
                          "(kind " + v.kind + ", parents [" + IdList(v.parent_ids) + "])");
      continue;
    }
    sessions_of[v.id] = sessions;
    if (!v.pending()) served = v.id;
    // No partial version: its count is that of all keyframes of its sessions.
    int32_t expected = 0;
    bool counted = true;
    for (int64_t session : sessions) {
      StatusOr<int32_t> own = CommittedSessionKeyframes(session);
      if (!own.ok()) {
        problems->push_back(name + ": " + own.status().ToString());
        counted = false;
        break;
      }
      expected += *own;
    }
    if (!counted) continue;
    if (v.keyframe_count != expected) {
      problems->push_back(name + " holds " + std::to_string(v.keyframe_count) +
                          " keyframes, expected " + std::to_string(expected) + " (sessions [" +
                          IdList({sessions.begin(), sessions.end()}) + "])");
    }
    if (deep.empty() || deep.count(i) > 0) CheckContent(v, sessions, problems);
  }
}

std::optional<int64_t> ServedVersion(const std::vector<VersionRecord>& versions) {
  std::optional<int64_t> served;
  for (const VersionRecord& v : versions) {
    if (!v.pending()) served = v.id;
  }
  return served;
}

void VersionChecker::Seed(const std::vector<SessionRecord>& sessions) {
  for (const SessionRecord& s : sessions) {
    if (s.state == SessionState::kCommitted) session_keyframes_[s.id] = s.keyframe_count;
  }
}

StatusOr<int32_t> VersionChecker::CommittedSessionKeyframes(int64_t session_id) {
  if (auto it = session_keyframes_.find(session_id); it != session_keyframes_.end()) {
    return it->second;
  }
  EXO_ASSIGN_OR_RETURN(SessionRecord session, store_->GetSession(session_id));
  if (session.state != SessionState::kCommitted || session.map_id != map_id_) {
    return FailedPreconditionError("session " + std::to_string(session_id) + " is " +
                                   storage::SessionStateName(session.state) + " in map " +
                                   std::to_string(session.map_id));
  }
  session_keyframes_[session_id] = session.keyframe_count;
  return session.keyframe_count;
}

void VersionChecker::CheckContent(const VersionRecord& v, const std::set<int64_t>& sessions,
                                  std::vector<std::string>* problems) {
  const std::string name = "version " + std::to_string(v.id);
  StatusOr<std::vector<KeyframeRecord>> keyframes = store_->ListKeyframes(map_id_, v.id);
  if (!keyframes.ok()) {
    problems->push_back(name + ": ListKeyframes: " + keyframes.status().ToString());
    return;
  }
  if (static_cast<int32_t>(keyframes->size()) != v.keyframe_count) {
    problems->push_back(name + " lists " + std::to_string(keyframes->size()) +
                        " keyframes but records keyframe_count " +
                        std::to_string(v.keyframe_count));
  }
  std::map<int64_t, std::vector<int32_t>> seqs;
  for (const KeyframeRecord& k : *keyframes) {
    seqs[k.session_id].push_back(k.seq);
    const core::SE3 expected = ExpectedPose(k.session_id, k.seq);
    if (!k.T_world_body.IsApprox(expected, kPoseTolerance) ||
        !k.T_world_body_odom.IsApprox(expected, kPoseTolerance)) {
      problems->push_back(name + ": keyframe (session " + std::to_string(k.session_id) + ", seq " +
                          std::to_string(k.seq) + ") has a wrong pose");
    }
  }
  std::set<int64_t> listed;
  for (const auto& [session_id, session_seqs] : seqs) listed.insert(session_id);
  if (listed != sessions) {
    problems->push_back(name + " holds keyframes of sessions [" +
                        IdList({listed.begin(), listed.end()}) + "], expected [" +
                        IdList({sessions.begin(), sessions.end()}) + "]");
  }
  for (const auto& [session_id, session_seqs] : seqs) {
    StatusOr<int32_t> count = CommittedSessionKeyframes(session_id);
    std::vector<int32_t> expected(count.ok() ? *count : 0);
    for (size_t i = 0; i < expected.size(); ++i) expected[i] = static_cast<int32_t>(i);
    if (session_seqs != expected) {
      problems->push_back(name + ": session " + std::to_string(session_id) + " contributes " +
                          std::to_string(session_seqs.size()) + " keyframes, expected seqs 0.." +
                          std::to_string(static_cast<int>(expected.size()) - 1));
    }
  }
}

// All versions of `map_id`, fully checked; problems as text (empty: sound).
std::vector<std::string> CheckAllVersions(MapStore* store, int64_t map_id) {
  std::vector<std::string> problems;
  StatusOr<std::vector<VersionRecord>> versions = store->ListVersions(map_id);
  if (!versions.ok()) return {"ListVersions: " + versions.status().ToString()};
  VersionChecker(store, map_id).CheckVersions(*versions, {}, &problems);
  return problems;
}

std::vector<std::string> CheckProblems(MapStore* store, CheckLevel level) {
  StatusOr<CheckReport> report = store->Check(level);
  if (!report.ok()) return {"Check failed: " + report.status().ToString()};
  return report->problems;
}

// Everything a version holds, as text, so "intact" compares ids, sessions, seqs and exact poses.
StatusOr<std::string> VersionFingerprint(MapStore* store, int64_t map_id, int64_t version_id) {
  EXO_ASSIGN_OR_RETURN(std::vector<KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, version_id));
  std::ostringstream out;
  out.precision(17);
  for (const KeyframeRecord& k : keyframes) {
    const Eigen::Vector3d& t = k.T_world_body.translation();
    const Eigen::Quaterniond& q = k.T_world_body.rotation();
    out << k.id << ':' << k.session_id << ':' << k.seq << ':' << t.x() << ',' << t.y() << ','
        << t.z() << ',' << q.x() << ',' << q.y() << ',' << q.z() << ',' << q.w() << ';';
  }
  return out.str();
}

// Writes one session of `chunks` chunks and commits it; returns (session id, version id).
StatusOr<std::pair<int64_t, int64_t>> WriteSession(MapStore* store, const std::string& map,
                                                   int chunks, const ChunkShape& shape) {
  EXO_ASSIGN_OR_RETURN(int64_t session, store->BeginSession(map, {}));
  for (int c = 0; c < chunks; ++c) {
    EXO_RETURN_IF_ERROR(store->AppendChunk(session, MakeChunk(session, c, shape)));
  }
  EXO_ASSIGN_OR_RETURN(int64_t version, store->CommitSession(session, {}));
  return std::make_pair(session, version);
}

void StoreReliabilityTest::SetUp() {
  std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
  std::replace(name.begin(), name.end(), '/', '_');
  dir_ = TestRoot() / ("exo_store_reliability_" + std::to_string(::getpid()) + "_" + name);
  fs::remove_all(dir_);
  fs::create_directories(dir_);
}

void StoreReliabilityTest::TearDown() { fs::remove_all(dir_); }

}  // namespace exo::testing
