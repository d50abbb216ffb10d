#include "server/metrics.h"

#include <cstdio>
#include <sstream>

namespace exo::server {
namespace {

std::string FormatSeconds(double s) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.9g", s);
  return buffer;
}

}  // namespace

void RequestMetrics::Record(const std::string& method, const std::string& route, int status,
                            double seconds) {
  static const char* const kMethods[] = {"GET",   "HEAD",   "POST",   "PUT",
                                         "PATCH", "DELETE", "OPTIONS"};
  std::string known = "OTHER";  // Client text never reaches a label.
  for (const char* m : kMethods) {
    if (method == m) known = m;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  ++requests_[{known, route, status}];
  if (seconds < 0.0) return;
  Latency& latency = latency_[route];
  ++latency.count;
  latency.sum_s += seconds;
  for (size_t b = 0; b < kBuckets.size(); ++b) {
    if (seconds <= kBuckets[b]) {
      ++latency.buckets[b];
      break;
    }
  }
}

std::string RequestMetrics::Render() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::ostringstream out;
  out << "# HELP exosense_http_requests_total HTTP requests by method, route and status.\n"
         "# TYPE exosense_http_requests_total counter\n";
  for (const auto& [key, count] : requests_) {
    const auto& [method, route, status] = key;
    out << "exosense_http_requests_total{method=\"" << method << "\",route=\"" << route
        << "\",status=\"" << status << "\"} " << count << "\n";
  }
  out << "# HELP exosense_http_request_duration_seconds Time from routing to response, by "
         "route.\n"
         "# TYPE exosense_http_request_duration_seconds histogram\n";
  for (const auto& [route, latency] : latency_) {
    uint64_t cumulative = 0;
    for (size_t b = 0; b < kBuckets.size(); ++b) {
      cumulative += latency.buckets[b];
      out << "exosense_http_request_duration_seconds_bucket{route=\"" << route << "\",le=\""
          << FormatSeconds(kBuckets[b]) << "\"} " << cumulative << "\n";
    }
    out << "exosense_http_request_duration_seconds_bucket{route=\"" << route << "\",le=\"+Inf\"} "
        << latency.count << "\n";
    out << "exosense_http_request_duration_seconds_sum{route=\"" << route << "\"} "
        << FormatSeconds(latency.sum_s) << "\n";
    out << "exosense_http_request_duration_seconds_count{route=\"" << route << "\"} "
        << latency.count << "\n";
  }
  out << "# HELP exosense_relocalisations_total Relocalisation queries by outcome.\n"
         "# TYPE exosense_relocalisations_total counter\n";
  for (const char* outcome : {"localised", "not_localised", "rejected"}) {
    auto it = relocalisations_.find(outcome);
    out << "exosense_relocalisations_total{outcome=\"" << outcome << "\"} "
        << (it == relocalisations_.end() ? 0 : it->second) << "\n";
  }
  return out.str();
}

void RequestMetrics::RecordRelocalisation(const std::string& outcome) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++relocalisations_[outcome];
}

}  // namespace exo::server
