#include "server/map_server.h"

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <thread>
#include <vector>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "pipeline/keyframe_encoder.h"
#include "pipeline/terrain/traversability.h"
#include "server/metrics.h"
#include "server/terrain_view.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo::server {
namespace {

// When the worker thread's current request reached routing (reset once it is logged): requests
// the library rejects before routing (e.g. too large) are counted without a latency.
thread_local std::optional<std::chrono::steady_clock::time_point> request_started;

constexpr char kProtobufType[] = "application/x-protobuf";
constexpr char kJsonType[] = "application/json";
constexpr char kSoftwareVersion[] = "0.1.0";

bool WantsProtobuf(const httplib::Request& req) {
  const std::string accept = req.get_header_value("Accept");
  return accept.find("application/x-protobuf") != std::string::npos ||
         accept.find("application/protobuf") != std::string::npos;
}

void Reply(const httplib::Request& req, httplib::Response& res,
           const google::protobuf::Message& message, int http_status = 200) {
  res.status = http_status;
  if (WantsProtobuf(req)) {
    res.set_content(api::ToBinary(message), kProtobufType);
  } else {
    res.set_content(api::ToJson(message), kJsonType);
  }
}

// An Error body with an explicit HTTP status (for rejections that bypass Status mapping).
void ReplyHttpError(const httplib::Request& req, httplib::Response& res, int http_status,
                    std::string_view code, std::string message) {
  api::v1::Error error;
  error.set_http_status(http_status);
  error.set_code(std::string(code));
  error.set_message(std::move(message));
  Reply(req, res, error, http_status);
}

void ReplyError(const httplib::Request& req, httplib::Response& res, const Status& status) {
  ReplyHttpError(req, res, HttpStatusFor(status.code()), StatusCodeName(status.code()),
                 status.message());
}

// Guards against weaknesses of cpp-httplib 0.11.4 that later releases fixed, applied before the
// library reads a body or builds a response:
//  - multi-range `Range` requests make it build one copy of the body per range (OOM with
//    overlapping ranges; fixed upstream in 0.14.3): we serve whole representations only;
//  - its chunked-body decoder accepts malformed chunk sizes (fixed upstream in 0.43.4), and a
//    chunked body bypasses the Content-Length check against the payload limit: every client of
//    ours sends Content-Length, so chunked request bodies are refused.
bool RejectUnsafeRequest(const httplib::Request& req, httplib::Response& res) {
  if (req.has_header("Range")) {
    // No body: the library would still cut whatever body we sent into one copy per range.
    res.status = 416;
    res.set_header("Content-Range", "bytes */0");
    return true;
  }
  if (req.has_header("Transfer-Encoding")) {
    ReplyHttpError(req, res, 411, "INVALID_ARGUMENT",
                   "chunked request bodies are not accepted; send Content-Length");
    return true;
  }
  return false;
}

// Parses a decimal id from a route capture or query value (1..2^63-1).
StatusOr<int64_t> ParseId(const std::string& text, std::string_view what) {
  int64_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size() || value <= 0) {
    return InvalidArgumentError(std::string(what) + " must be a positive integer, got '" +
                                text.substr(0, 40) + "'");
  }
  return value;
}

// A room id from a route capture: rooms are numbered from 0 within a version; one past int32 is
// no room at all.
StatusOr<int32_t> ParseRoomId(const std::string& text) {
  int32_t value = -1;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec == std::errc::result_out_of_range) return NotFoundError("no room " + text.substr(0, 40));
  if (ec != std::errc() || end != text.data() + text.size() || value < 0) {
    return InvalidArgumentError("room id must be an integer >= 0, got '" + text.substr(0, 40) +
                                "'");
  }
  return value;
}

StatusOr<std::optional<int64_t>> ParseVersionParam(const httplib::Request& req) {
  if (!req.has_param("version")) return std::optional<int64_t>();
  const std::string value = req.get_param_value("version");
  if (value == "latest") return std::optional<int64_t>();
  EXO_ASSIGN_OR_RETURN(int64_t id, ParseId(value, "query parameter 'version'"));
  return std::optional<int64_t>(id);
}

// A finite decimal query parameter within [min, max]; `fallback` when absent.
StatusOr<double> ParseDoubleParam(const httplib::Request& req, const std::string& name,
                                  double fallback, double min, double max) {
  if (!req.has_param(name)) return fallback;
  const std::string text = req.get_param_value(name);
  double value = 0.0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size() || !std::isfinite(value) ||
      value < min || value > max) {
    return InvalidArgumentError("query parameter '" + name + "' must be a number in [" +
                                std::to_string(min) + ", " + std::to_string(max) + "], got '" +
                                text.substr(0, 40) + "'");
  }
  return value;
}

// One of `allowed` (the first is the default when absent).
StatusOr<std::string> ParseChoiceParam(const httplib::Request& req, const std::string& name,
                                       const std::vector<std::string>& allowed) {
  if (!req.has_param(name)) return allowed.front();
  const std::string value = req.get_param_value(name);
  if (std::find(allowed.begin(), allowed.end(), value) != allowed.end()) return value;
  std::string names;
  for (const std::string& a : allowed) names += (names.empty() ? "'" : ", '") + a + "'";
  return InvalidArgumentError("query parameter '" + name + "' must be one of " + names + ", got '" +
                              value.substr(0, 40) + "'");
}

api::v1::GridInfo ToProto(const storage::GridInfo& g) {
  api::v1::GridInfo out;
  out.set_resolution_m(g.resolution_m);
  out.set_size_x(g.size_x);
  out.set_size_y(g.size_y);
  out.set_origin_x_m(g.origin_m.x());
  out.set_origin_y_m(g.origin_m.y());
  for (const std::string& layer : g.layers) out.add_layers(layer);
  return out;
}

api::v1::MapSummary ToProto(const storage::MapSummary& m) {
  api::v1::MapSummary out;
  out.set_id(m.id);
  out.set_name(m.name);
  out.set_created_at_s(m.created_at_s);
  out.set_latest_version_id(m.latest_version_id.value_or(0));
  out.set_version_count(m.version_count);
  out.set_session_count(m.session_count);
  out.set_keyframe_count(m.keyframe_count);
  return out;
}

api::v1::Version ToProto(const storage::VersionRecord& v) {
  api::v1::Version out;
  out.set_id(v.id);
  out.set_map_id(v.map_id);
  out.set_session_id(v.session_id.value_or(0));
  out.set_kind(v.kind);
  out.set_description(v.description);
  out.set_parameters_json(v.parameters_json);
  out.set_created_at_s(v.created_at_s);
  for (int64_t p : v.parent_ids) out.add_parent_ids(p);
  out.set_keyframe_count(v.keyframe_count);
  return out;
}

api::v1::Keyframe ToProto(int64_t map_id, const storage::KeyframeRecord& k) {
  api::v1::Keyframe out;
  out.set_id(k.id);
  out.set_session_id(k.session_id);
  out.set_seq(k.seq);
  out.set_timestamp_s(k.timestamp_s);
  *out.mutable_t_world_body() = api::ToProto(k.T_world_body);
  *out.mutable_t_world_body_odom() = api::ToProto(k.T_world_body_odom);
  *out.mutable_t_body_camera() = api::ToProto(k.T_body_camera);
  *out.mutable_intrinsics() = api::ToProto(k.intrinsics);
  out.set_depth_scale_m(k.depth_scale_m);
  out.set_has_depth(k.has_depth);
  out.set_image_url("/v1/maps/" + std::to_string(map_id) + "/keyframes/" + std::to_string(k.id) +
                    "/image");
  return out;
}

}  // namespace

int HttpStatusFor(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return 200;
    case StatusCode::kInvalidArgument:
      return 400;
    case StatusCode::kOutOfRange:
      return 400;
    case StatusCode::kUnauthenticated:
      return 401;
    case StatusCode::kPermissionDenied:
      return 403;
    case StatusCode::kNotFound:
      return 404;
    case StatusCode::kAlreadyExists:
      return 409;
    case StatusCode::kAborted:
      return 409;
    case StatusCode::kFailedPrecondition:
      return 412;
    case StatusCode::kResourceExhausted:
      return 429;
    case StatusCode::kUnimplemented:
      return 501;
    case StatusCode::kUnavailable:
      return 503;
    case StatusCode::kDeadlineExceeded:
      return 504;
    case StatusCode::kDataLoss:
      return 500;
    case StatusCode::kInternal:
      return 500;
  }
  return 500;
}

Status ServerOptions::Validate() const {
  if (port < 0 || port > 65535) {
    return InvalidArgumentError("port must be in 0..65535, got " + std::to_string(port));
  }
  if (threads < 1 || threads > 256) {
    return InvalidArgumentError("threads must be in 1..256, got " + std::to_string(threads));
  }
  if (max_body_bytes == 0) return InvalidArgumentError("max_body_bytes must be > 0");
  if (read_timeout_s < 1 || write_timeout_s < 1) {
    return InvalidArgumentError("timeouts must be >= 1 s");
  }
  if (host.empty()) return InvalidArgumentError("host must not be empty");
  return Status::Ok();
}

class MapServer::Impl {
 public:
  Impl(storage::MapStore* store, ServerOptions options)
      : store_(store), options_(std::move(options)), started_(std::chrono::steady_clock::now()) {}

  ~Impl() { Stop(); }

  Status Start() {
    EXO_RETURN_IF_ERROR(options_.Validate());
    Configure();
    if (options_.port == 0) {
      port_ = server_.bind_to_any_port(options_.host);
      if (port_ < 0) {
        return UnavailableError("cannot bind to any port on " + options_.host);
      }
    } else {
      if (!server_.bind_to_port(options_.host, options_.port)) {
        return UnavailableError("cannot bind to " + options_.host + ":" +
                                std::to_string(options_.port) + " (in use or not permitted)");
      }
      port_ = options_.port;
    }
    thread_ = std::thread([this] { server_.listen_after_bind(); });
    return Status::Ok();
  }

  int port() const { return port_; }

  void Wait() {
    if (thread_.joinable()) thread_.join();
  }

  void Stop() {
    server_.stop();
    Wait();
  }

 private:
  void Configure() {
    const int threads = options_.threads;
    server_.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
    server_.set_payload_max_length(options_.max_body_bytes);
    server_.set_read_timeout(options_.read_timeout_s, 0);
    server_.set_write_timeout(options_.write_timeout_s, 0);
    server_.set_keep_alive_max_count(static_cast<size_t>(options_.keep_alive_max_requests));
    server_.set_keep_alive_timeout(5);
    server_.set_pre_routing_handler([](const httplib::Request& req, httplib::Response& res) {
      request_started = std::chrono::steady_clock::now();
      return RejectUnsafeRequest(req, res) ? httplib::Server::HandlerResponse::Handled
                                           : httplib::Server::HandlerResponse::Unhandled;
    });
    server_.Get("/metrics", [this](const httplib::Request&, httplib::Response& res) {
      res.set_content(metrics_.Render(), "text/plain; version=0.0.4");
    });

    server_.Get("/healthz", [this](const httplib::Request& req, httplib::Response& res) {
      api::v1::Health health;
      health.set_status("ok");
      health.set_version(kSoftwareVersion);
      health.set_schema_version(storage::CurrentSchemaVersion());
      health.set_uptime_s(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count());
      Reply(req, res, health);
    });
    server_.Get("/v1/maps", [this](const httplib::Request& req, httplib::Response& res) {
      Handle(req, res, [&]() -> Status {
        EXO_ASSIGN_OR_RETURN(std::vector<storage::MapSummary> maps, store_->ListMaps());
        api::v1::MapList list;
        for (const auto& m : maps) *list.add_maps() = ToProto(m);
        Reply(req, res, list);
        return Status::Ok();
      });
    });
    server_.Get(R"(/v1/maps/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      Handle(req, res, [&] { return GetMap(req, res); });
    });
    server_.Get(R"(/v1/maps/([^/]+)/rooms)",
                [this](const httplib::Request& req, httplib::Response& res) {
                  Handle(req, res, [&] { return GetRooms(req, res); });
                });
    server_.Get(R"(/v1/maps/([^/]+)/rooms/([^/]+)/terrain)",
                [this](const httplib::Request& req, httplib::Response& res) {
                  Handle(req, res, [&] { return GetRoomTerrain(req, res); });
                });
    server_.Get(R"(/v1/maps/([^/]+)/keyframes/([^/]+)/image)",
                [this](const httplib::Request& req, httplib::Response& res) {
                  Handle(req, res, [&] { return GetKeyframeImage(req, res); });
                });

    // Unmatched routes and httplib's own rejections (too large, bad request) get an Error body.
    server_.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
      const int code = res.status;
      // 416 stays without a body (see RejectUnsafeRequest).
      if (!res.body.empty() || code == 416) return;
      if (code == 404) {
        ReplyHttpError(req, res, code, "NOT_FOUND", "no route for " + req.method + " " + req.path);
      } else if (code == 413) {
        ReplyHttpError(req, res, code, "RESOURCE_EXHAUSTED", "request body too large");
      } else {
        ReplyHttpError(req, res, code, code >= 500 ? "INTERNAL" : "INVALID_ARGUMENT",
                       "request rejected (HTTP " + std::to_string(code) + ")");
      }
    });
    server_.set_exception_handler(
        [](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
          std::string what = "unexpected error";
          try {
            if (ep) std::rethrow_exception(ep);
          } catch (const std::exception& e) {
            what = e.what();
          } catch (...) {
          }
          ReplyError(req, res, InternalError(what));
        });
    server_.set_logger([this](const httplib::Request& req, const httplib::Response& res) {
      const double seconds =
          request_started
              ? std::chrono::duration<double>(std::chrono::steady_clock::now() - *request_started)
                    .count()
              : -1.0;
      request_started.reset();
      metrics_.Record(req.method, MetricsRoute(req.path), res.status, seconds);
      if (options_.access_log) {
        std::fprintf(stderr, "%s %s %d %zu\n", req.method.c_str(), req.path.c_str(), res.status,
                     res.body.size());
      }
    });
  }

  template <typename Fn>
  void Handle(const httplib::Request& req, httplib::Response& res, Fn&& fn) {
    const Status status = fn();
    if (!status.ok()) ReplyError(req, res, status);
  }

  Status GetMap(const httplib::Request& req, httplib::Response& res) {
    EXO_ASSIGN_OR_RETURN(int64_t map_id, ParseId(req.matches[1], "map id"));
    EXO_ASSIGN_OR_RETURN(std::optional<int64_t> version_id, ParseVersionParam(req));
    EXO_ASSIGN_OR_RETURN(storage::MapSummary summary, store_->GetMap(map_id));
    api::v1::MapDetail detail;
    *detail.mutable_summary() = ToProto(summary);
    EXO_ASSIGN_OR_RETURN(std::vector<storage::VersionRecord> versions,
                         store_->ListVersions(map_id));
    for (const auto& v : versions) *detail.add_versions() = ToProto(v);
    if (versions.empty()) {
      if (version_id) {
        return NotFoundError("map " + std::to_string(map_id) + " has no version " +
                             std::to_string(*version_id));
      }
      Reply(req, res, detail);
      return Status::Ok();
    }
    EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store_->GetVersion(map_id, version_id));
    *detail.mutable_version() = ToProto(version);
    EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                         store_->ListKeyframes(map_id, version.id));
    for (const auto& k : keyframes) {
      *detail.add_keyframes() = ToProto(map_id, k);
      api::v1::StampedPose* pose = detail.add_trajectory();
      pose->set_timestamp_s(k.timestamp_s);
      *pose->mutable_t_world_body() = api::ToProto(k.T_world_body);
    }
    Reply(req, res, detail);
    return Status::Ok();
  }

  Status GetRooms(const httplib::Request& req, httplib::Response& res) {
    EXO_ASSIGN_OR_RETURN(int64_t map_id, ParseId(req.matches[1], "map id"));
    EXO_ASSIGN_OR_RETURN(std::optional<int64_t> version_id, ParseVersionParam(req));
    EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store_->GetVersion(map_id, version_id));
    EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms,
                         store_->ListRooms(map_id, version.id));
    api::v1::RoomList list;
    list.set_version_id(version.id);
    for (const storage::RoomRecord& r : rooms) {
      api::v1::Room* room = list.add_rooms();
      room->set_room_id(r.room_id);
      room->set_label(r.label);
      room->set_floor(r.floor);
      for (int64_t id : r.keyframe_ids) room->add_keyframe_ids(id);
      if (r.terrain) {
        *room->mutable_terrain() = ToProto(*r.terrain);
        room->set_terrain_url("/v1/maps/" + std::to_string(map_id) + "/rooms/" +
                              std::to_string(r.room_id) +
                              "/terrain?version=" + std::to_string(version.id));
      }
    }
    Reply(req, res, list);
    return Status::Ok();
  }

  // ?layer=elevation|traversability, &stride=S&step=H&score=probability|margin for
  // traversability, &format=png|ply|grid (grid: TerrainGrid as protobuf or JSON).
  Status GetRoomTerrain(const httplib::Request& req, httplib::Response& res) {
    namespace terrain = pipeline::terrain;
    EXO_ASSIGN_OR_RETURN(int64_t map_id, ParseId(req.matches[1], "map id"));
    EXO_ASSIGN_OR_RETURN(int32_t room_id, ParseRoomId(req.matches[2]));
    EXO_ASSIGN_OR_RETURN(std::optional<int64_t> version_id, ParseVersionParam(req));
    EXO_ASSIGN_OR_RETURN(std::string layer,
                         ParseChoiceParam(req, "layer", {"elevation", "traversability"}));
    EXO_ASSIGN_OR_RETURN(std::string format,
                         ParseChoiceParam(req, "format", {"png", "ply", "grid"}));
    EXO_ASSIGN_OR_RETURN(std::string score,
                         ParseChoiceParam(req, "score", {"probability", "margin"}));
    terrain::StepTraversabilityOptions step;
    // A person's stride and step, and bounded work per request: the traversability cost grows
    // with the square of the stride in cells.
    EXO_ASSIGN_OR_RETURN(step.stride_m, ParseDoubleParam(req, "stride", step.stride_m, 0.0, 1.0));
    EXO_ASSIGN_OR_RETURN(step.step_height_m,
                         ParseDoubleParam(req, "step", step.step_height_m, 0.01, 0.5));
    EXO_ASSIGN_OR_RETURN(step.score, terrain::ParseStepScore(score));
    EXO_ASSIGN_OR_RETURN(RoomTerrain room, LoadRoomTerrain(store_, map_id, version_id, room_id));
    const bool traversability = layer == "traversability";
    if (format == "ply") {
      if (traversability) {
        return InvalidArgumentError("format=ply is the elevation surface; use layer=elevation");
      }
      res.set_content(RoomTerrainPly(room), "application/x-ply");
    } else if (format == "png") {
      EXO_ASSIGN_OR_RETURN(TerrainPicture picture,
                           RenderRoomTerrain(store_, map_id, room,
                                             traversability ? std::optional(step) : std::nullopt));
      res.set_content(std::move(picture.png), "image/png");
    } else {
      const core::GridMap* shown = &room.grid;
      std::string shown_layer = terrain::kElevation;
      core::GridMap computed;
      if (traversability) {
        EXO_ASSIGN_OR_RETURN(computed, ComputeRoomTraversability(store_, map_id, room, step));
        shown = &computed;
        shown_layer = terrain::kTraversability;
      }
      api::v1::TerrainGrid grid;
      grid.set_version_id(room.version_id);
      grid.set_room_id(room.room.room_id);
      *grid.mutable_grid() = ToProto(*room.room.terrain);
      grid.set_layer(layer);
      const auto& values = shown->layer(shown_layer);
      grid.mutable_values()->Reserve(shown->size_x() * shown->size_y());
      for (int j = 0; j < shown->size_y(); ++j) {
        for (int i = 0; i < shown->size_x(); ++i) grid.add_values(values(i, j));
      }
      if (traversability) {
        grid.set_stride_m(step.stride_m);
        grid.set_step_height_m(step.step_height_m);
      }
      Reply(req, res, grid);
      return Status::Ok();
    }
    res.status = 200;
    return Status::Ok();
  }

  Status GetKeyframeImage(const httplib::Request& req, httplib::Response& res) {
    EXO_ASSIGN_OR_RETURN(int64_t map_id, ParseId(req.matches[1], "map id"));
    EXO_ASSIGN_OR_RETURN(int64_t keyframe_id, ParseId(req.matches[2], "keyframe id"));
    storage::ImageKind kind = storage::ImageKind::kColor;
    if (req.has_param("kind")) {
      const std::string value = req.get_param_value("kind");
      if (value == "depth") {
        kind = storage::ImageKind::kDepth;
      } else if (value != "color") {
        return InvalidArgumentError("query parameter 'kind' must be 'color' or 'depth', got '" +
                                    value.substr(0, 40) + "'");
      }
    }
    EXO_ASSIGN_OR_RETURN(core::EncodedImage image,
                         store_->GetKeyframeImage(map_id, keyframe_id, kind));
    if (image.codec == "depth-vst16") {
      // Clients get depth as a plain 16-bit PNG in the keyframe's depth units (at the stored
      // resolution, which may be below the colour image's).
      EXO_ASSIGN_OR_RETURN(cv::Mat depth, pipeline::DecodeImage(image));
      EXO_ASSIGN_OR_RETURN(image, pipeline::EncodeDepthPng16(depth, {}));
    }
    res.status = 200;
    // Keyframe images never change once written.
    res.set_header("Cache-Control", "private, max-age=31536000, immutable");
    res.set_content(std::move(image.bytes), image.codec == "jpeg" ? "image/jpeg" : "image/png");
    return Status::Ok();
  }

  storage::MapStore* store_;
  const ServerOptions options_;
  RequestMetrics metrics_;
  const std::chrono::steady_clock::time_point started_;
  httplib::Server server_;
  std::thread thread_;
  int port_ = -1;
};

MapServer::MapServer(storage::MapStore* store, ServerOptions options)
    : impl_(std::make_unique<Impl>(store, std::move(options))) {}
MapServer::~MapServer() = default;
Status MapServer::Start() { return impl_->Start(); }
int MapServer::port() const { return impl_->port(); }
void MapServer::Wait() { impl_->Wait(); }
void MapServer::Stop() { impl_->Stop(); }

}  // namespace exo::server
