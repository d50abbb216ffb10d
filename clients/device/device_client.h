// The client library the exoskeleton links to talk to the map server (issue 8): HTTP/protobuf
// with a bearer token, timeouts, and retries with exponential backoff and jitter for what is safe
// to repeat. Chunk uploads are idempotent by chunk id, so they are retried on any failure that is
// not the client's fault; a session is created only once (retried only when the connection was
// never made). `HttpMapSink` puts the pipeline's MapSink interface on top, so the same mapping
// code writes to a local store or streams to the server; chunks the server cannot take are kept
// in an offline queue on disk and sent, in order, once it answers again.
#ifndef EXO_CLIENTS_DEVICE_DEVICE_CLIENT_H_
#define EXO_CLIENTS_DEVICE_DEVICE_CLIENT_H_

#include <cstdint>
#include <memory>
#include <string>

#include "api/exosense.pb.h"
#include "core/map_sink.h"
#include "core/status.h"

namespace exo::client {

struct DeviceClientOptions {
  std::string server;  // "http://host:port" (TLS: put nginx in front, see deploy/nginx).
  std::string token;   // Bearer token (`exosense token create`).
  double connect_timeout_s = 5.0;
  double timeout_s = 30.0;  // Read and write timeout per attempt.
  int max_attempts = 6;     // Attempts per request, the first included.
  double backoff_initial_s = 0.25;
  double backoff_max_s = 8.0;

  Status Validate() const;
};

class DeviceClient {
 public:
  static StatusOr<std::unique_ptr<DeviceClient>> Create(DeviceClientOptions options);
  ~DeviceClient();
  DeviceClient(const DeviceClient&) = delete;
  DeviceClient& operator=(const DeviceClient&) = delete;

  StatusOr<api::v1::Health> Health();
  StatusOr<api::v1::MapList> ListMaps();
  StatusOr<api::v1::Session> CreateSession(const api::v1::SessionCreate& create);
  StatusOr<api::v1::Session> GetSession(int64_t session_id);
  StatusOr<api::v1::ChunkAck> PutChunk(int64_t session_id, const std::string& chunk_id,
                                       const api::v1::SessionChunk& chunk);
  // A retried commit whose first answer was lost finds the session committed and returns the
  // version that commit wrote.
  StatusOr<api::v1::CommitResult> Commit(int64_t session_id, const api::v1::CommitRequest& request);
  Status Abort(int64_t session_id);
  StatusOr<api::v1::RelocaliseResult> Relocalise(int64_t map_id,
                                                 const api::v1::RelocaliseRequest& request);

  int64_t retries() const;  // Attempts after the first, over all requests so far.

 private:
  class Impl;
  explicit DeviceClient(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// MapSink over a DeviceClient. With `queue_dir`, a chunk the server does not take after all
// retries (unreachable, 5xx) is written there and AppendChunk succeeds; queued chunks are sent
// before the next chunk and before commit, which fails with Unavailable while any remain. A new
// HttpMapSink on the same queue_dir resumes a queue left by a crash (ResumeSession).
class HttpMapSink final : public core::MapSink {
 public:
  HttpMapSink(DeviceClient* client, std::string queue_dir = {});

  StatusOr<int64_t> BeginSession(const std::string& map_name,
                                 const core::SessionInfo& info) override;
  Status AppendChunk(int64_t session_id, const core::SessionChunk& chunk) override;
  StatusOr<int64_t> CommitSession(int64_t session_id, const core::VersionRequest& request) override;
  Status AbortSession(int64_t session_id) override;

  // Sends queued chunks of `session_id` in order; Unavailable when the server still does not
  // take them (they stay queued). A chunk the server refuses for good (4xx) is renamed
  // *.rejected beside the queue and its error returned; the chunks after it go on next time.
  Status FlushQueue(int64_t session_id);
  size_t queued(int64_t session_id) const;  // Chunks waiting on disk.

 private:
  DeviceClient* client_;
  std::string queue_dir_;
};

}  // namespace exo::client

#endif  // EXO_CLIENTS_DEVICE_DEVICE_CLIENT_H_
