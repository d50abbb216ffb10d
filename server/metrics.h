// Request metrics of the map server in the Prometheus text exposition format (version 0.0.4),
// served at GET /metrics: requests by method, route and status, a latency histogram by route, and
// relocalisations by outcome.
// A route is the pattern the request matched, with "{id}" for its ids (Router::RouteLabel), so
// that the number of series stays bounded by the API's shape, not by the maps, keyframes and rooms
// (or garbage) that clients ask for, and no client text reaches a label.
#ifndef EXO_SERVER_METRICS_H_
#define EXO_SERVER_METRICS_H_

#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <tuple>

namespace exo::server {

class RequestMetrics {
 public:
  // Upper bounds of the latency buckets [s] (plus +Inf).
  static constexpr std::array<double, 10> kBuckets = {0.001, 0.0025, 0.005, 0.01, 0.025,
                                                      0.05,  0.1,    0.25,  1.0,  5.0};

  // Thread-safe. seconds < 0: no latency known (counted, not in the histogram).
  void Record(const std::string& method, const std::string& route, int status, double seconds);
  // outcome: "localised", "not_localised" (a valid query without a fix) or "rejected" (bad input,
  // unknown version). Thread-safe.
  void RecordRelocalisation(const std::string& outcome);
  // The exposition text, series sorted by labels. Thread-safe.
  std::string Render() const;

 private:
  struct Latency {
    std::array<uint64_t, kBuckets.size()> buckets{};  // Non-cumulative counts.
    uint64_t count = 0;
    double sum_s = 0.0;
  };
  mutable std::mutex mutex_;
  std::map<std::tuple<std::string, std::string, int>, uint64_t> requests_;
  std::map<std::string, Latency> latency_;
  std::map<std::string, uint64_t> relocalisations_;
};

}  // namespace exo::server

#endif  // EXO_SERVER_METRICS_H_
