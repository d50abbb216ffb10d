#include "clients/device/device_client.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <thread>

#include "api/conversions.h"
#include "api/http_status.h"
#include "api/session_conversions.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo::client {
namespace {

namespace fs = std::filesystem;
constexpr char kProtobuf[] = "application/x-protobuf";

// What a failed attempt means for the next one.
enum class Retry { kNo, kIfNotSent, kYes };

}  // namespace

Status DeviceClientOptions::Validate() const {
  if (server.rfind("http://", 0) != 0 && server.rfind("https://", 0) != 0) {
    return InvalidArgumentError("server must be an http:// or https:// URL, got '" +
                                server.substr(0, 80) + "'");
  }
  if (token.empty())
    return InvalidArgumentError("a bearer token is needed (exosense token create)");
  if (!(connect_timeout_s > 0) || !(timeout_s > 0)) {
    return InvalidArgumentError("timeouts must be > 0 s");
  }
  if (max_attempts < 1 || max_attempts > 100) {
    return InvalidArgumentError("max_attempts must be in 1..100");
  }
  if (!(backoff_initial_s >= 0) || !(backoff_max_s >= backoff_initial_s)) {
    return InvalidArgumentError("backoff must satisfy 0 <= initial <= max");
  }
  return Status::Ok();
}

class DeviceClient::Impl {
 public:
  explicit Impl(DeviceClientOptions options)
      : options_(std::move(options)), client_(options_.server), random_(std::random_device{}()) {
    auto seconds = [](double s) {
      return std::make_pair(static_cast<time_t>(s),
                            static_cast<time_t>((s - static_cast<time_t>(s)) * 1e6));
    };
    const auto [cs, cus] = seconds(options_.connect_timeout_s);
    const auto [ts, tus] = seconds(options_.timeout_s);
    client_.set_connection_timeout(cs, cus);
    client_.set_read_timeout(ts, tus);
    client_.set_write_timeout(ts, tus);
    client_.set_bearer_token_auth(options_.token.c_str());
    client_.set_keep_alive(true);
    client_.set_tcp_nodelay(true);  // Headers and body go out as two writes: no Nagle wait.
  }

  // One request with retries (at most `max_attempts` in all when > 0, else the options'); `out`
  // parsed from a 2xx protobuf body.
  Status Call(const std::string& method, const std::string& path,
              const google::protobuf::Message* body, google::protobuf::Message* out, Retry retry,
              int max_attempts = 0) {
    const int attempts = max_attempts > 0 ? max_attempts : options_.max_attempts;
    const std::string payload = body == nullptr ? std::string() : api::ToBinary(*body);
    const httplib::Headers headers = {{"Accept", kProtobuf}};
    double backoff = options_.backoff_initial_s;
    Status last = Status::Ok();
    for (int attempt = 1;; ++attempt) {
      httplib::Result result = [&] {
        std::lock_guard<std::mutex> lock(mutex_);  // httplib::Client is one connection.
        if (method == "GET") return client_.Get(path.c_str(), headers);
        if (method == "PUT") return client_.Put(path.c_str(), headers, payload, kProtobuf);
        return client_.Post(path.c_str(), headers, payload, kProtobuf);
      }();
      bool again = false;
      if (!result) {
        const httplib::Error error = result.error();
        last = UnavailableError(method + " " + path + ": " + httplib::to_string(error));
        again = retry == Retry::kYes ||
                (retry == Retry::kIfNotSent && error == httplib::Error::Connection);
      } else if (result->status >= 200 && result->status < 300) {
        if (out == nullptr) return Status::Ok();
        return api::FromBinary(result->body, out);
      } else {
        api::v1::Error error;
        std::string message = api::FromBinary(result->body, &error).ok() && !error.message().empty()
                                  ? error.message()
                                  : "HTTP " + std::to_string(result->status);
        last = Status(api::StatusCodeForHttp(result->status), message);
        // The server's fault or overload: worth another try when the request may be repeated.
        const bool transient = result->status >= 500 || result->status == 429;
        again = transient && retry == Retry::kYes;
      }
      if (!again || attempt >= attempts) return last;
      ++retries_;
      std::uniform_real_distribution<double> jitter(0.5, 1.0);
      std::this_thread::sleep_for(std::chrono::duration<double>(backoff * jitter(random_)));
      backoff = std::min(options_.backoff_max_s, 2 * backoff);
    }
  }

  int64_t retries() const { return retries_; }

 private:
  const DeviceClientOptions options_;
  std::mutex mutex_;
  httplib::Client client_;
  std::mt19937 random_;
  std::atomic<int64_t> retries_{0};
};

StatusOr<std::unique_ptr<DeviceClient>> DeviceClient::Create(DeviceClientOptions options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  return std::unique_ptr<DeviceClient>(
      new DeviceClient(std::make_unique<Impl>(std::move(options))));
}

DeviceClient::DeviceClient(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DeviceClient::~DeviceClient() = default;
int64_t DeviceClient::retries() const { return impl_->retries(); }

StatusOr<api::v1::Health> DeviceClient::Health() {
  api::v1::Health out;
  EXO_RETURN_IF_ERROR(impl_->Call("GET", "/healthz", nullptr, &out, Retry::kYes));
  return out;
}

StatusOr<api::v1::MapList> DeviceClient::ListMaps() {
  api::v1::MapList out;
  EXO_RETURN_IF_ERROR(impl_->Call("GET", "/v1/maps", nullptr, &out, Retry::kYes));
  return out;
}

StatusOr<api::v1::Session> DeviceClient::CreateSession(const api::v1::SessionCreate& create) {
  api::v1::Session out;
  EXO_RETURN_IF_ERROR(impl_->Call("POST", "/v1/sessions", &create, &out, Retry::kIfNotSent));
  return out;
}

StatusOr<api::v1::Session> DeviceClient::GetSession(int64_t session_id) {
  api::v1::Session out;
  EXO_RETURN_IF_ERROR(
      impl_->Call("GET", "/v1/sessions/" + std::to_string(session_id), nullptr, &out, Retry::kYes));
  return out;
}

StatusOr<api::v1::ChunkAck> DeviceClient::PutChunk(int64_t session_id, const std::string& chunk_id,
                                                   const api::v1::SessionChunk& chunk) {
  if (chunk_id.find('/') != std::string::npos || chunk_id.find('%') != std::string::npos) {
    return InvalidArgumentError("chunk id '" + chunk_id.substr(0, 64) +
                                "' must not contain '/' or '%' (it is a URL path segment)");
  }
  api::v1::ChunkAck out;
  const std::string path = "/v1/sessions/" + std::to_string(session_id) + "/chunks/" + chunk_id;
  EXO_RETURN_IF_ERROR(impl_->Call("PUT", path, &chunk, &out, Retry::kYes));
  return out;
}

StatusOr<api::v1::CommitResult> DeviceClient::Commit(int64_t session_id,
                                                     const api::v1::CommitRequest& request) {
  api::v1::CommitResult out;
  const Status status =
      impl_->Call("POST", "/v1/sessions/" + std::to_string(session_id) + "/commit", &request, &out,
                  Retry::kYes);
  if (status.ok()) return out;
  if (status.code() == StatusCode::kFailedPrecondition) {
    // Maybe an earlier attempt committed and its answer was lost.
    StatusOr<api::v1::Session> session = GetSession(session_id);
    if (session.ok() && session->state() == "committed" && session->version_id() != 0) {
      out.set_session_id(session_id);
      out.set_version_id(session->version_id());
      return out;
    }
  }
  return status;
}

Status DeviceClient::Abort(int64_t session_id) {
  return impl_->Call("POST", "/v1/sessions/" + std::to_string(session_id) + "/abort", nullptr,
                     nullptr, Retry::kYes);
}

StatusOr<api::v1::RelocaliseResult> DeviceClient::Relocalise(
    int64_t map_id, const api::v1::RelocaliseRequest& request) {
  api::v1::RelocaliseResult out;
  // A query is cheap to repeat but goes stale: one retry at most is worth it.
  EXO_RETURN_IF_ERROR(impl_->Call("POST", "/v1/maps/" + std::to_string(map_id) + "/relocalise",
                                  &request, &out, Retry::kIfNotSent, /*max_attempts=*/2));
  return out;
}

// --- HttpMapSink ---------------------------------------------------------------------------------

namespace {

fs::path QueueDir(const std::string& root, int64_t session_id) {
  return fs::path(root) / ("session-" + std::to_string(session_id));
}

std::vector<fs::path> QueuedFiles(const std::string& root, int64_t session_id) {
  std::vector<fs::path> files;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(QueueDir(root, session_id), ec)) {
    if (entry.path().extension() == ".chunk") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

// Transient: the server may take it later. Anything else is the chunk's own fault.
bool IsTransient(const Status& status) {
  return status.code() == StatusCode::kUnavailable || status.code() == StatusCode::kInternal ||
         status.code() == StatusCode::kDeadlineExceeded ||
         status.code() == StatusCode::kResourceExhausted;
}

}  // namespace

HttpMapSink::HttpMapSink(DeviceClient* client, std::string queue_dir)
    : client_(client), queue_dir_(std::move(queue_dir)) {}

StatusOr<int64_t> HttpMapSink::BeginSession(const std::string& map_name,
                                            const core::SessionInfo& info) {
  EXO_ASSIGN_OR_RETURN(api::v1::Session session,
                       client_->CreateSession(api::ToProto(map_name, info)));
  return session.id();
}

size_t HttpMapSink::queued(int64_t session_id) const {
  return queue_dir_.empty() ? 0 : QueuedFiles(queue_dir_, session_id).size();
}

Status HttpMapSink::FlushQueue(int64_t session_id) {
  if (queue_dir_.empty()) return Status::Ok();
  for (const fs::path& file : QueuedFiles(queue_dir_, session_id)) {
    std::ifstream in(file, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), {});
    api::v1::QueuedChunk queued;
    if (Status s = api::FromBinary(bytes, &queued); !s.ok()) {
      return DataLossError("offline queue file " + file.string() + " is damaged: " + s.message());
    }
    const Status sent = client_->PutChunk(session_id, queued.chunk_id(), queued.chunk()).status();
    if (!sent.ok() && !IsTransient(sent)) {
      // Refused for good (e.g. the id was stored with other content): kept aside, not resent,
      // so that it does not block the chunks behind it.
      std::error_code ec;
      fs::rename(file, fs::path(file).replace_extension(".rejected"), ec);
      return sent.WithContext("queued chunk '" + queued.chunk_id() + "' refused, kept as " +
                              fs::path(file).replace_extension(".rejected").string());
    }
    EXO_RETURN_IF_ERROR(sent);
    fs::remove(file);
  }
  return Status::Ok();
}

Status HttpMapSink::AppendChunk(int64_t session_id, const core::SessionChunk& chunk) {
  api::v1::SessionChunk body = api::ToProto(chunk);
  // Order is kept: nothing new goes out while older chunks wait.
  Status status = FlushQueue(session_id);
  if (status.ok()) status = client_->PutChunk(session_id, chunk.chunk_id, body).status();
  if (status.ok() || queue_dir_.empty() || !IsTransient(status)) return status;
  const fs::path dir = QueueDir(queue_dir_, session_id);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return status.WithContext("cannot create offline queue " + dir.string());
  const std::vector<fs::path> files = QueuedFiles(queue_dir_, session_id);
  int next = 0;
  if (!files.empty()) next = std::stoi(files.back().stem().string()) + 1;
  char name[32];
  std::snprintf(name, sizeof(name), "%09d.chunk", next);
  api::v1::QueuedChunk queued;
  queued.set_session_id(session_id);
  queued.set_chunk_id(chunk.chunk_id);
  *queued.mutable_chunk() = std::move(body);
  const fs::path tmp = dir / (std::string(name) + ".tmp");
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << api::ToBinary(queued);
    out.flush();
    if (!out) return status.WithContext("cannot write offline queue file " + tmp.string());
  }
  fs::rename(tmp, dir / name, ec);  // A crash leaves a whole file or none.
  if (ec) return status.WithContext("cannot write offline queue file " + tmp.string());
  return Status::Ok();
}

StatusOr<int64_t> HttpMapSink::CommitSession(int64_t session_id,
                                             const core::VersionRequest& request) {
  EXO_RETURN_IF_ERROR(FlushQueue(session_id));
  EXO_ASSIGN_OR_RETURN(api::v1::CommitRequest body, api::ToProto(request, session_id));
  EXO_ASSIGN_OR_RETURN(api::v1::CommitResult result, client_->Commit(session_id, body));
  return result.version_id();
}

Status HttpMapSink::AbortSession(int64_t session_id) { return client_->Abort(session_id); }

}  // namespace exo::client
