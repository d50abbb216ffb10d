// Shared by the server's route files: replies, parameter and body parsing, and the route table
// whose access rules are checked before a request's body is read. Internal to server/.
#ifndef EXO_SERVER_INTERNAL_HTTP_H_
#define EXO_SERVER_INTERNAL_HTTP_H_

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <semaphore>
#include <string>
#include <string_view>
#include <vector>

#include <google/protobuf/message.h>

#include "core/status.h"
#include "server/auth.h"
#include "storage/map_store.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo::server::internal {

inline constexpr char kProtobufType[] = "application/x-protobuf";
inline constexpr char kJsonType[] = "application/json";

// Protobuf when the Accept header asks for it, JSON otherwise.
void Reply(const httplib::Request& req, httplib::Response& res,
           const google::protobuf::Message& message, int http_status = 200);
// An Error body with an explicit HTTP status (for rejections that bypass Status mapping).
void ReplyHttpError(const httplib::Request& req, httplib::Response& res, int http_status,
                    std::string_view code, std::string message);
void ReplyError(const httplib::Request& req, httplib::Response& res, const Status& status);

class ResponseCache;
// Answers with what `cache` keeps under `key` (200) and returns true, or returns false.
bool ReplyFromCache(ResponseCache* cache, const std::string& key, httplib::Response& res);
// Keeps `res`'s body and Content-Type under `key`, for ReplyFromCache.
void KeepInCache(ResponseCache* cache, const std::string& key, const httplib::Response& res);

// A decimal id from a route capture or query value (1..2^63-1).
StatusOr<int64_t> ParseId(const std::string& text, std::string_view what);
// The map id of a route under /v1/maps/{id} (the first capture).
inline StatusOr<int64_t> MapId(const httplib::Request& req) {
  return ParseId(req.matches[1], "map id");
}
// A room id (0..2^31-1); past int32 is NotFound.
StatusOr<int32_t> ParseRoomId(const std::string& text);
// ?version=V|latest (absent = latest).
StatusOr<std::optional<int64_t>> ParseVersionParam(const httplib::Request& req);
// A finite decimal query parameter within [min, max]; `fallback` when absent.
StatusOr<double> ParseDoubleParam(const httplib::Request& req, const std::string& name,
                                  double fallback, double min, double max);
// One of `allowed` (the first is the default when absent).
StatusOr<std::string> ParseChoiceParam(const httplib::Request& req, const std::string& name,
                                       const std::vector<std::string>& allowed);
// The request body as `message`, by Content-Type (application/x-protobuf or application/json),
// within api/conversions.h's nesting limits. 415 for any other type.
Status ParseBody(const httplib::Request& req, google::protobuf::Message* message);

// What a route's captures name, for the object-level check.
enum class Object {
  kNone,
  kMap,      // Capture 1 is a map id.
  kSession,  // Capture 1 is a session id.
  kJob,      // Capture 1 is a job id.
};

using Handler = std::function<Status(const httplib::Request&, httplib::Response&)>;
// A handler that needs only the store.
using StoreHandler = Status (*)(storage::MapStore*, const httplib::Request&, httplib::Response&);
inline Handler WithStore(storage::MapStore* store, StoreHandler fn) {
  return [store, fn](const httplib::Request& req, httplib::Response& res) {
    return fn(store, req, res);
  };
}

struct RouteRule {
  std::string method;
  std::string pattern;           // The path as registered with httplib: segments "([^/]+)" capture.
  std::optional<Action> action;  // nullopt: public (no token).
  Object object = Object::kNone;
};

// Does `path` match a route pattern whose segments are literals or "([^/]+)" (any non-empty
// segment)? Fills `captures` (may be null) with the captured segments. The same answer as
// httplib's std::regex_match for the patterns the server registers, without std::regex (whose
// code GCC 12 flags as maybe-uninitialized under -O1 with sanitizers).
bool MatchRoute(std::string_view pattern, std::string_view path,
                std::vector<std::string>* captures = nullptr);

// The caller of the request this worker thread is handling (set by Router::Authorise).
const storage::TokenRecord& Caller();

// Registers routes with httplib together with who may call them, so that one table decides
// access for every route, before the body is read (httplib's pre-routing handler).
// Requests per token: a bucket of `burst` refilled at `per_s` (each token id its own bucket).
class RateLimiter {
 public:
  RateLimiter(double per_s, double burst) : per_s_(per_s), burst_(burst) {}
  // False when the token's bucket is empty (the request gets 429).
  bool Allow(int64_t token_id);

 private:
  struct Bucket {
    double level = 0.0;
    std::chrono::steady_clock::time_point at;
  };
  const double per_s_, burst_;
  std::mutex mutex_;
  std::map<int64_t, Bucket> buckets_;
};

// CPU-bound work (relocalisation, terrain rendering, accessibility) at most so many at once; the
// rest wait. Work beyond the cores only adds latency to everything, and a burst of requests for
// heavy answers must not starve the light ones.
using WorkLimit = std::counting_semaphore<>;

// Holds one of a WorkLimit's slots for its lifetime.
class WorkSlot {
 public:
  explicit WorkSlot(WorkLimit* limit) : limit_(limit) { limit_->acquire(); }
  ~WorkSlot() { limit_->release(); }
  WorkSlot(const WorkSlot&) = delete;
  WorkSlot& operator=(const WorkSlot&) = delete;

 private:
  WorkLimit* limit_;
};

class Router {
 public:
  Router(httplib::Server* server, storage::MapStore* store, RateLimiter* limiter)
      : server_(server), store_(store), limiter_(limiter) {}

  void Add(const std::string& method, const std::string& pattern, std::optional<Action> action,
           Object object, Handler handler);
  const std::vector<RouteRule>& rules() const { return rules_; }
  // The route `path` takes, as a metrics label: its pattern with "{id}" for each capture
  // ("/v1/maps/{id}/rooms/{id}/label"), or "(no route)". Never client text, and as many labels
  // as routes whatever clients send.
  std::string RouteLabel(std::string_view path) const;

  // Authenticates the caller (401), applies its rate limit (429), checks its kind against the
  // route's action (403) and its homes against the object the path names (404, as if absent), and
  // sets Caller(). Paths no
  // route matches need a valid token too (then httplib answers 404).
  Status Authorise(const httplib::Request& req) const;
  // Forgets the caller of this thread's last request.
  static void EndRequest();

 private:
  StatusOr<int64_t> MapOfObject(Object object, const std::string& capture) const;

  httplib::Server* server_;
  storage::MapStore* store_;
  RateLimiter* limiter_;
  std::vector<RouteRule> rules_;
};

}  // namespace exo::server::internal

#endif  // EXO_SERVER_INTERNAL_HTTP_H_
