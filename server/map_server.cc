#include "server/map_server.h"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cstdio>
#include <optional>
#include <string_view>
#include <thread>
#include <utility>

#include "api/exosense.pb.h"
#include "server/internal/merge_worker.h"
#include "server/internal/response_cache.h"
#include "server/metrics.h"
#include "server/relocaliser_cache.h"
// Last (see http.h).
#include "server/internal/guarded_server.h"
#include "server/internal/routes.h"

namespace exo::server {
namespace {

using internal::ReplyError;
using internal::ReplyHttpError;

// When the worker thread's current request reached routing (reset once it is logged): requests
// the library rejects before routing (e.g. too large) are counted without a latency.
thread_local std::optional<std::chrono::steady_clock::time_point> request_started;
// The worker thread's current request passed the checks on its head already (it asked for
// `100 Continue`): they are not run, nor its rate counted, twice.
thread_local bool head_accepted = false;

constexpr char kSoftwareVersion[] = "0.1.0";
constexpr size_t kMaxHeaders = 64;

// cpp-httplib 0.11.4 compresses text and JSON answers with brotli at quality 11 whenever the client
// accepts "br", as browsers do: 1.5 s of CPU for a 1.2 MB map of 1,000 keyframes, 40 ms for the
// viewer's 27 KB script. With "br" taken out of Accept-Encoding it uses gzip instead: 35 ms for
// that map, a seventh of its bytes (measured with curl, 2026-12-19). The request is the library's
// own mutable object, handed to handlers as const.
void PreferGzipToBrotli(const httplib::Request& req) {
  auto it = req.headers.find("Accept-Encoding");
  if (it == req.headers.end() || it->second.find("br") == std::string::npos) return;
  std::string kept;
  size_t start = 0;
  while (start <= it->second.size()) {
    size_t end = it->second.find(',', start);
    if (end == std::string::npos) end = it->second.size();
    std::string coding = it->second.substr(start, end - start);
    const size_t first = coding.find_first_not_of(' ');
    coding = first == std::string::npos ? "" : coding.substr(first);
    if (!coding.empty() && coding.substr(0, coding.find_first_of(" ;")) != "br") {
      kept += (kept.empty() ? "" : ", ") + coding;
    }
    start = end + 1;
  }
  const_cast<httplib::Request&>(req).headers.erase(it);
  if (!kept.empty()) const_cast<httplib::Request&>(req).headers.emplace("Accept-Encoding", kept);
}

// cpp-httplib 0.11.4 splits each "key=value" of a query at every '=' and keeps the last piece:
// "version=1 OR 1=1" reads as version "1", and a number prefix passes for a number. The query is
// parsed again here, each pair split at its first '='.
void ReparseQuery(const httplib::Request& req) {
  httplib::Params& params = const_cast<httplib::Request&>(req).params;
  params.clear();
  const size_t question = req.target.find('?');
  if (question == std::string::npos) return;
  const std::string_view query = std::string_view(req.target).substr(question + 1);
  size_t start = 0;
  while (start <= query.size()) {
    const size_t end = std::min(query.find('&', start), query.size());
    const std::string_view pair = query.substr(start, end - start);
    const size_t equals = std::min(pair.find('='), pair.size());
    const std::string key(pair.substr(0, equals));
    if (!key.empty()) {
      const std::string value(equals < pair.size() ? pair.substr(equals + 1) : std::string_view());
      params.emplace(httplib::detail::decode_url(key, true),
                     httplib::detail::decode_url(value, true));
    }
    start = end + 1;
  }
}

// Guards against weaknesses of cpp-httplib 0.11.4 that later releases fixed, applied before the
// library reads a body (the pre-routing handler runs between the headers and the body):
//  - multi-range `Range` requests make it build one copy of the body per range (OOM with
//    overlapping ranges; fixed upstream in 0.14.3): we serve whole representations only;
//  - its chunked-body decoder accepts malformed chunk sizes (fixed upstream in 0.43.4), and a
//    chunked body bypasses the Content-Length check against the payload limit: every client of
//    ours sends Content-Length, so chunked request bodies are refused;
//  - it inflates gzip/deflate/brotli bodies without bounding the inflated size (a 10 MB bomb
//    becomes 10 GB): compressed bodies are refused;
//  - it has no limit on the number of headers: more than kMaxHeaders are refused (nginx in front
//    bounds their total size, see deploy/nginx);
//  - it reads (and discards) a body larger than the payload limit before answering 413: the
//    declared Content-Length is checked first;
//  - it never reads the body of a GET, HEAD, OPTIONS or TRACE and takes it for the next request
//    on the connection (request smuggling through a proxy that reuses connections): such bodies
//    are refused, and the connection closes (see CloseAfter);
//  - it reads a POST, PUT or PATCH body without Content-Length until the peer closes, with no
//    limit: 411 before reading. A DELETE without one has no body (RFC 9112 6.3), which the
//    library would also read until the peer closes: it is told so.
bool RejectUnsafeRequest(const httplib::Request& req, httplib::Response& res,
                         size_t max_body_bytes) {
  const bool bodiless_method = req.method == "GET" || req.method == "HEAD" ||
                               req.method == "OPTIONS" || req.method == "TRACE";
  const bool declares_body =
      req.has_header("Transfer-Encoding") ||
      (req.has_header("Content-Length") && req.get_header_value("Content-Length") != "0");
  if (bodiless_method && declares_body) {
    ReplyHttpError(req, res, 400, "INVALID_ARGUMENT",
                   "a " + req.method + " request carries no body (Content-Length or " +
                       "Transfer-Encoding given)");
    return true;
  }
  for (auto it = req.params.begin(); it != req.params.end();
       it = req.params.upper_bound(it->first)) {
    if (req.params.count(it->first) > 1) {
      // Which one a handler reads is the library's choice, a proxy's may differ: refused.
      ReplyHttpError(req, res, 400, "INVALID_ARGUMENT",
                     "query parameter '" + it->first.substr(0, 40) + "' given twice");
      return true;
    }
  }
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
  if (req.has_header("Content-Encoding") &&
      req.get_header_value("Content-Encoding") != "identity") {
    ReplyHttpError(req, res, 415, "INVALID_ARGUMENT",
                   "compressed request bodies (Content-Encoding) are not accepted");
    return true;
  }
  if (req.headers.size() > kMaxHeaders) {
    ReplyHttpError(req, res, 431, "INVALID_ARGUMENT",
                   "too many header fields (" + std::to_string(req.headers.size()) + ", at most " +
                       std::to_string(kMaxHeaders) + ")");
    return true;
  }
  if (!req.has_header("Content-Length")) {
    if (req.method == "POST" || req.method == "PUT" || req.method == "PATCH") {
      ReplyHttpError(req, res, 411, "INVALID_ARGUMENT",
                     "a " + req.method + " request must send Content-Length");
      return true;
    }
    if (req.method == "DELETE") {
      const_cast<httplib::Request&>(req).headers.emplace("Content-Length", "0");
    }
  } else {
    const std::string text = req.get_header_value("Content-Length");
    uint64_t length = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), length);
    if (ec != std::errc() || end != text.data() + text.size() ||
        req.get_header_value_count("Content-Length") != 1) {
      ReplyHttpError(req, res, 400, "INVALID_ARGUMENT", "malformed Content-Length");
      return true;
    }
    if (length > max_body_bytes) {
      ReplyHttpError(req, res, 413, "RESOURCE_EXHAUSTED",
                     "request body of " + std::to_string(length) + " bytes is over the limit of " +
                         std::to_string(max_body_bytes));
      return true;
    }
  }
  return false;
}

// A rejected request's body is never read: the connection cannot carry another request.
void CloseAfter(httplib::Response& res) {
  res.set_header("Connection", "close");
  internal::CloseConnectionAfterThisRequest();
}

internal::ConnectionLimits ConnectionLimitsOf(const ServerOptions& options) {
  return {.max_head_bytes = options.max_head_bytes,
          .head_timeout_s = options.head_timeout_s,
          .read_timeout_s = options.read_timeout_s,
          .write_timeout_s = options.write_timeout_s,
          .keep_alive_timeout_s = options.keep_alive_timeout_s,
          .keep_alive_max_requests = options.keep_alive_max_requests};
}

}  // namespace

int DefaultConcurrency() {
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

Status ServerOptions::Validate() const {
  if (port < 0 || port > 65535) {
    return InvalidArgumentError("port must be in 0..65535, got " + std::to_string(port));
  }
  if (threads < 1 || threads > 256) {
    return InvalidArgumentError("threads must be in 1..256, got " + std::to_string(threads));
  }
  if (max_body_bytes == 0) return InvalidArgumentError("max_body_bytes must be > 0");
  if (read_timeout_s < 1 || write_timeout_s < 1 || keep_alive_timeout_s < 1 || head_timeout_s < 1) {
    return InvalidArgumentError("timeouts must be >= 1 s");
  }
  if (keep_alive_max_requests < 1) {
    return InvalidArgumentError("keep_alive_max_requests must be >= 1");
  }
  if (max_head_bytes < 1024) {
    return InvalidArgumentError("max_head_bytes must be >= 1024, got " +
                                std::to_string(max_head_bytes));
  }
  if (host.empty()) return InvalidArgumentError("host must not be empty");
  if (!(merge_job_stale_after_s >= 0.0)) {
    return InvalidArgumentError("merge_job_stale_after_s must be >= 0");
  }
  if (!(rate_limit_per_s > 0.0) || !(rate_limit_burst >= 1.0)) {
    return InvalidArgumentError("rate limit must be > 0 per second with a burst >= 1");
  }
  if (max_concurrent_relocalisations < 1 || max_concurrent_renders < 1) {
    return InvalidArgumentError("max_concurrent_relocalisations and _renders must be >= 1");
  }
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
    merges_.Start();
    return Status::Ok();
  }

  int port() const { return port_; }

  std::vector<MapServer::Route> Routes() const {
    std::vector<MapServer::Route> routes;
    for (const internal::RouteRule& rule : router_.rules()) {
      routes.push_back({rule.method, rule.pattern, rule.action.has_value()});
    }
    return routes;
  }

  void Wait() {
    if (thread_.joinable()) thread_.join();
  }

  void Stop() {
    server_.Shutdown();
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
    server_.set_keep_alive_timeout(options_.keep_alive_timeout_s);
    // Small answers must not wait for the client's delayed ACK (Nagle): 40 ms per request.
    server_.set_tcp_nodelay(true);
    // `Expect: 100-continue` is answered 100 only once the request would be accepted: the client
    // sends no body to a refusal.
    server_.set_expect_100_continue_handler(
        [this](const httplib::Request& req, httplib::Response& res) {
          if (RefuseBeforeTheBody(req, res)) return res.status;
          head_accepted = true;
          return 100;
        });
    server_.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      PreferGzipToBrotli(req);
      const bool refused = !std::exchange(head_accepted, false) && RefuseBeforeTheBody(req, res);
      return refused ? httplib::Server::HandlerResponse::Handled
                     : httplib::Server::HandlerResponse::Unhandled;
    });
    router_.Add(
        "GET", "/healthz", std::nullopt, internal::Object::kNone,
        [this](const httplib::Request& req, httplib::Response& res) {
          api::v1::Health health;
          health.set_status("ok");
          health.set_version(kSoftwareVersion);
          health.set_schema_version(storage::CurrentSchemaVersion());
          health.set_uptime_s(
              std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count());
          internal::Reply(req, res, health);
          return Status::Ok();
        });
    router_.Add("GET", "/metrics", Action::kOperate, internal::Object::kNone,
                [this](const httplib::Request&, httplib::Response& res) {
                  res.set_content(metrics_.Render(), "text/plain; version=0.0.4");
                  return Status::Ok();
                });
    internal::AddMapRoutes(router_, store_, &responses_, &renders_);
    internal::AddVersionRoutes(router_, store_);
    internal::AddSessionRoutes(router_, store_);
    internal::AddRelocaliseRoutes(router_, &relocalisers_, &metrics_, &relocalisations_);
    internal::AddMergeRoutes(router_, store_, &merges_);
    internal::AddViewerRoutes(router_, store_, &responses_, &renders_);
    // Every answer: browsers take its Content-Type as given (no sniffing a JSON or an image into
    // a script), and patients' data is not kept in caches unless a route says otherwise.
    server_.set_post_routing_handler([](const httplib::Request&, httplib::Response& res) {
      if (!res.has_header("X-Content-Type-Options")) {
        res.set_header("X-Content-Type-Options", "nosniff");
      }
      if (!res.has_header("Cache-Control")) res.set_header("Cache-Control", "no-store");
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
      head_accepted = false;
      internal::Router::EndRequest();
      metrics_.Record(req.method, router_.RouteLabel(req.path), res.status, seconds);
      if (options_.access_log) {
        std::fprintf(stderr, "%s %s %d %zu\n", req.method.c_str(), req.path.c_str(), res.status,
                     res.body.size());
      }
    });
  }

  // The checks on a request's head, before its body is read: an unsafe shape or a caller without
  // access gets its error (true) and the connection closes after it.
  bool RefuseBeforeTheBody(const httplib::Request& req, httplib::Response& res) {
    internal::HeadComplete();
    ReparseQuery(req);
    if (!request_started) request_started = std::chrono::steady_clock::now();
    if (RejectUnsafeRequest(req, res, options_.max_body_bytes)) {
      CloseAfter(res);
      return true;
    }
    if (Status status = router_.Authorise(req); !status.ok()) {
      ReplyError(req, res, status);
      CloseAfter(res);
      return true;
    }
    return false;
  }

  storage::MapStore* store_;
  const ServerOptions options_;
  RequestMetrics metrics_;
  const std::chrono::steady_clock::time_point started_;
  internal::GuardedServer server_{ConnectionLimitsOf(options_)};
  internal::RateLimiter limiter_{options_.rate_limit_per_s, options_.rate_limit_burst};
  internal::Router router_{&server_, store_, &limiter_};
  RelocaliserCache relocalisers_{store_, options_.relocalisation};
  internal::ResponseCache responses_{options_.response_cache_bytes};
  internal::WorkLimit relocalisations_{options_.max_concurrent_relocalisations};
  internal::WorkLimit renders_{options_.max_concurrent_renders};
  internal::MergeWorker merges_{store_, [this] { return relocalisers_.GetVocabulary(); },
                                options_.merge_job_stale_after_s};
  std::thread thread_;
  int port_ = -1;
};

MapServer::MapServer(storage::MapStore* store, ServerOptions options)
    : impl_(std::make_unique<Impl>(store, std::move(options))) {}
MapServer::~MapServer() = default;
Status MapServer::Start() { return impl_->Start(); }
int MapServer::port() const { return impl_->port(); }
std::vector<MapServer::Route> MapServer::Routes() const { return impl_->Routes(); }
bool MapServer::Route::Matches(const std::string& path) const {
  return internal::MatchRoute(pattern, path);
}
void MapServer::Wait() { impl_->Wait(); }
void MapServer::Stop() { impl_->Stop(); }

}  // namespace exo::server
