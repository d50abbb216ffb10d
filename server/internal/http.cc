#include "server/internal/http.h"

#include <algorithm>
#include <charconv>
#include <cmath>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "api/http_status.h"
#include "server/internal/response_cache.h"
#include "server/map_server.h"

namespace exo::server::internal {
namespace {

// The caller of this thread's current request (see Router::Authorise).
thread_local std::optional<storage::TokenRecord> current_caller;

bool WantsProtobuf(const httplib::Request& req) {
  const std::string accept = req.get_header_value("Accept");
  return accept.find("application/x-protobuf") != std::string::npos ||
         accept.find("application/protobuf") != std::string::npos;
}

}  // namespace

void Reply(const httplib::Request& req, httplib::Response& res,
           const google::protobuf::Message& message, int http_status) {
  res.status = http_status;
  if (WantsProtobuf(req)) {
    res.set_content(api::ToBinary(message), kProtobufType);
  } else {
    res.set_content(api::ToJson(message), kJsonType);
  }
}

bool ReplyFromCache(ResponseCache* cache, const std::string& key, httplib::Response& res) {
  std::shared_ptr<const CachedResponse> hit = cache->Find(key);
  if (!hit) return false;
  res.status = 200;
  res.set_content(hit->body, hit->content_type.c_str());
  return true;
}

void KeepInCache(ResponseCache* cache, const std::string& key, const httplib::Response& res) {
  cache->Put(key, std::make_shared<const CachedResponse>(
                      CachedResponse{res.body, res.get_header_value("Content-Type")}));
}

void ReplyHttpError(const httplib::Request& req, httplib::Response& res, int http_status,
                    std::string_view code, std::string message) {
  api::v1::Error error;
  error.set_http_status(http_status);
  error.set_code(std::string(code));
  error.set_message(std::move(message));
  Reply(req, res, error, http_status);
}

void ReplyError(const httplib::Request& req, httplib::Response& res, const Status& status) {
  if (status.code() == StatusCode::kUnauthenticated) {
    res.set_header("WWW-Authenticate", "Bearer realm=\"exosense\"");
  }
  // Internal details (SQL, file paths) stay in the server's log, not in the client's answer.
  const bool internal =
      status.code() == StatusCode::kInternal || status.code() == StatusCode::kDataLoss;
  ReplyHttpError(req, res, api::HttpStatusFor(status.code()), StatusCodeName(status.code()),
                 internal ? "internal error; the server log has the details" : status.message());
  if (internal) std::fprintf(stderr, "exosense serve: %s\n", status.ToString().c_str());
}

StatusOr<int64_t> ParseId(const std::string& text, std::string_view what) {
  int64_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size() || value <= 0) {
    return InvalidArgumentError(std::string(what) + " must be a positive integer, got '" +
                                text.substr(0, 40) + "'");
  }
  return value;
}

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

Status ParseBody(const httplib::Request& req, google::protobuf::Message* message) {
  std::string type = req.get_header_value("Content-Type");
  type = type.substr(0, type.find(';'));
  if (type == "application/x-protobuf" || type == "application/protobuf") {
    return api::FromBinary(req.body, message);
  }
  if (type == kJsonType) return api::FromJson(req.body, message);
  return InvalidArgumentError(
      "Content-Type must be application/x-protobuf or application/json, got '" +
      type.substr(0, 60) + "'");
}

const storage::TokenRecord& Caller() {
  static const storage::TokenRecord kNobody{.name = "anonymous"};
  return current_caller ? *current_caller : kNobody;
}

void Router::Add(const std::string& method, const std::string& pattern,
                 std::optional<Action> action, Object object, Handler handler) {
  rules_.push_back({method, pattern, action, object});
  auto wrapped = [handler = std::move(handler)](const httplib::Request& req,
                                                httplib::Response& res) {
    const Status status = handler(req, res);
    if (!status.ok()) ReplyError(req, res, status);
  };
  if (method == "GET") {
    server_->Get(pattern, wrapped);
  } else if (method == "POST") {
    server_->Post(pattern, wrapped);
  } else if (method == "PUT") {
    server_->Put(pattern, wrapped);
  } else if (method == "DELETE") {
    server_->Delete(pattern, wrapped);
  }
}

StatusOr<int64_t> Router::MapOfObject(Object object, const std::string& capture) const {
  switch (object) {
    case Object::kNone:
      return 0;
    case Object::kMap:
      return ParseId(capture, "map id");
    case Object::kSession: {
      EXO_ASSIGN_OR_RETURN(int64_t id, ParseId(capture, "session id"));
      EXO_ASSIGN_OR_RETURN(storage::SessionRecord session, store_->GetSession(id));
      return session.map_id;
    }
    case Object::kJob: {
      EXO_ASSIGN_OR_RETURN(int64_t id, ParseId(capture, "job id"));
      EXO_ASSIGN_OR_RETURN(storage::JobRecord job, store_->GetJob(id));
      return job.map_id;
    }
  }
  return InternalError("unknown route object");
}

Status Router::Authorise(const httplib::Request& req) const {
  current_caller.reset();
  const RouteRule* rule = nullptr;
  std::vector<std::string> captures;
  // httplib answers HEAD with the GET handler: it must pass the GET route's checks.
  const std::string& method = req.method == "HEAD" ? std::string("GET") : req.method;
  for (const RouteRule& r : rules_) {
    if (r.method == method && MatchRoute(r.pattern, req.path, &captures)) {
      rule = &r;
      break;
    }
  }
  if (rule != nullptr && !rule->action) return Status::Ok();  // Public.
  EXO_ASSIGN_OR_RETURN(std::string secret, BearerToken(req.get_header_value("Authorization")));
  EXO_ASSIGN_OR_RETURN(storage::TokenRecord caller, Authenticate(store_, secret));
  current_caller = caller;
  if (!limiter_->Allow(caller.id)) {
    return ResourceExhaustedError("too many requests for this token; slow down and retry");
  }
  if (rule == nullptr) return Status::Ok();
  EXO_RETURN_IF_ERROR(CheckAction(caller, *rule->action));
  if (rule->object == Object::kNone) return Status::Ok();
  StatusOr<int64_t> map_id =
      MapOfObject(rule->object, captures.empty() ? std::string() : captures.front());
  if (!map_id.ok()) {
    if (map_id.status().code() == StatusCode::kNotFound) {
      // The same words whatever the reason, so that ids of other homes cannot be probed.
      return NotFoundError("no such resource: " + req.path.substr(0, 80));
    }
    return map_id.status();
  }
  StatusOr<storage::MapSummary> map = store_->GetMap(*map_id);
  if (!map.ok() || !MaySeeMap(caller, map->name)) {
    if (map.ok() || map.status().code() == StatusCode::kNotFound) {
      return NotFoundError("no such resource: " + req.path.substr(0, 80));
    }
    return map.status();
  }
  return Status::Ok();
}

void Router::EndRequest() { current_caller.reset(); }

std::string Router::RouteLabel(std::string_view path) const {
  constexpr std::string_view kCapture = "([^/]+)";
  for (const RouteRule& rule : rules_) {
    if (!MatchRoute(rule.pattern, path)) continue;
    std::string label = rule.pattern;
    for (size_t at = label.find(kCapture); at != std::string::npos; at = label.find(kCapture, at)) {
      label.replace(at, kCapture.size(), "{id}");
    }
    return label;
  }
  return "(no route)";
}

bool MatchRoute(std::string_view pattern, std::string_view path,
                std::vector<std::string>* captures) {
  constexpr std::string_view kCapture = "([^/]+)";
  if (captures != nullptr) captures->clear();
  size_t p = 0, q = 0;
  while (p < pattern.size() || q < path.size()) {
    if (p >= pattern.size() || q >= path.size() || pattern[p] != '/' || path[q] != '/') {
      return false;
    }
    // The capture holds a '/' of its own.
    const bool capture = pattern.substr(p + 1, kCapture.size()) == kCapture;
    const size_t p_end =
        capture ? p + 1 + kCapture.size() : std::min(pattern.find('/', p + 1), pattern.size());
    const size_t q_end = std::min(path.find('/', q + 1), path.size());
    const std::string_view want = pattern.substr(p + 1, p_end - p - 1);
    const std::string_view got = path.substr(q + 1, q_end - q - 1);
    if (capture) {
      if (got.empty()) return false;
      if (captures != nullptr) captures->emplace_back(got);
    } else if (want != got) {
      return false;
    }
    p = p_end;
    q = q_end;
  }
  return true;
}

bool RateLimiter::Allow(int64_t token_id) {
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> lock(mutex_);
  auto [it, fresh] = buckets_.try_emplace(token_id, Bucket{burst_, now});
  Bucket& b = it->second;
  if (!fresh) {
    b.level =
        std::min(burst_, b.level + per_s_ * std::chrono::duration<double>(now - b.at).count());
    b.at = now;
  }
  if (b.level < 1.0) return false;
  b.level -= 1.0;
  return true;
}

}  // namespace exo::server::internal
