#include "pipeline/live/sensor_source.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <ctime>
#include <limits>
#include <mutex>
#include <thread>

#include <opencv2/core.hpp>

#include "pipeline/live/internal/thread_priority.h"

namespace exo::pipeline::live {
namespace {

double ThreadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

class ReplaySource final : public SensorSource {
 public:
  ReplaySource(const Sequence& recording, ReplayOptions options)
      : recording_(recording), options_(std::move(options)) {}
  ~ReplaySource() override { Stop(); }

  const Sequence& rig() const override { return recording_; }
  bool paced() const override { return options_.rate == 0.0; }
  double decode_cpu_s() const override { return 1e-9 * static_cast<double>(decode_cpu_ns_); }

  Status Start(SensorReceiver* receiver) override {
    if (!threads_.empty()) return FailedPreconditionError("replay: already started");
    double t0 = std::numeric_limits<double>::infinity();
    std::vector<int> streams;
    for (size_t k = 0; k < recording_.streams.size(); ++k) {
      const SensorStream& s = recording_.streams[k];
      if (!options_.streams.empty() && std::find(options_.streams.begin(), options_.streams.end(),
                                                 s.sensor.name) == options_.streams.end()) {
        continue;
      }
      streams.push_back(static_cast<int>(k));
      if (!s.frames.empty()) t0 = std::min(t0, s.frames.front().timestamp_s);
      if (!s.imu.empty()) t0 = std::min(t0, s.imu.front().timestamp_s);
    }
    if (streams.empty()) return FailedPreconditionError(recording_.root + ": no stream to replay");
    t0_ = std::isfinite(t0) ? t0 : 0.0;
    start_ = Clock::now();
    for (int k : streams) threads_.emplace_back([this, k, receiver] { Play(k, receiver); });
    return Status::Ok();
  }

  void Stop() override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    for (std::thread& t : threads_) {
      if (t.joinable()) t.join();
    }
  }

 private:
  // Waits until the recording's clock reaches sensor time t; false when stopped meanwhile.
  bool WaitUntilDue(double t) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (options_.rate > 0.0) {
      const auto due = start_ + std::chrono::duration_cast<Clock::duration>(
                                    std::chrono::duration<double>((t - t0_) / options_.rate));
      wake_.wait_until(lock, due, [this] { return stop_; });
    }
    return !stop_;
  }

  StatusOr<SensorPacket> Decode(const SensorStream& stream, int k, size_t i) const {
    SensorPacket packet;
    packet.stream = k;
    packet.index = i;
    try {
      if (stream.sensor.kind == SensorKind::kRgbd) {
        EXO_ASSIGN_OR_RETURN(packet.rgbd, LoadRgbdFrame(stream, i));
        packet.timestamp_s = packet.rgbd.timestamp_s;
      } else {
        EXO_ASSIGN_OR_RETURN(packet.grey, LoadGreyImage(stream, i));
        packet.timestamp_s = stream.frames[i].timestamp_s;
      }
    } catch (const cv::Exception& e) {  // Never let it end the thread (and the process).
      return DataLossError(stream.frames[i].image_path + ": " + e.what());
    }
    return packet;
  }

  void Play(int k, SensorReceiver* receiver) {
    const SensorStream& stream = recording_.streams[static_cast<size_t>(k)];
    const bool stops = !options_.stop_stream.empty() && stream.sensor.name == options_.stop_stream;
    if (stream.sensor.kind != SensorKind::kImu)
      internal::LowerThisThreadsPriority(options_.decode_nice);
    const size_t n =
        stream.sensor.kind == SensorKind::kImu ? stream.imu.size() : stream.frames.size();
    Status status;
    double first_t = std::numeric_limits<double>::quiet_NaN();
    for (size_t i = 0; i < n; ++i) {
      SensorPacket packet;
      if (stream.sensor.kind == SensorKind::kImu) {
        packet.stream = k;
        packet.index = i;
        packet.imu = stream.imu[i];
        packet.timestamp_s = packet.imu.timestamp_s;
      } else {
        const double cpu_before = ThreadCpuSeconds();
        StatusOr<SensorPacket> decoded = Decode(stream, k, i);
        decode_cpu_ns_ += static_cast<int64_t>(1e9 * (ThreadCpuSeconds() - cpu_before));
        if (!decoded.ok()) {
          status = decoded.status();
          break;
        }
        packet = *std::move(decoded);
      }
      if (std::isnan(first_t)) first_t = packet.timestamp_s;
      if (stops && packet.timestamp_s - first_t >= options_.stop_stream_at_s) break;
      if (!WaitUntilDue(packet.timestamp_s)) break;
      packet.arrival = Clock::now();
      receiver->Deliver(std::move(packet));
    }
    receiver->EndOfStream(k, status);
  }

  const Sequence& recording_;
  const ReplayOptions options_;
  double t0_ = 0.0;
  Clock::time_point start_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;  // Guarded by mutex_.
  std::vector<std::thread> threads_;
  std::atomic<int64_t> decode_cpu_ns_{0};
};

}  // namespace

Status ReplayOptions::Validate() const {
  if (!(rate >= 0.0) || !std::isfinite(rate)) {
    return InvalidArgumentError("replay rate must be >= 0 (0 = as fast as possible), got " +
                                std::to_string(rate));
  }
  if (!(stop_stream_at_s >= 0.0)) return InvalidArgumentError("stop_stream_at_s must be >= 0");
  if (decode_nice < 0 || decode_nice > 19) {
    return InvalidArgumentError("decode_nice must be 0..19, got " + std::to_string(decode_nice));
  }
  return Status::Ok();
}

StatusOr<std::unique_ptr<SensorSource>> CreateReplaySource(const Sequence& recording,
                                                           const ReplayOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  for (const std::string& name : options.streams) {
    if (recording.Find(name) == nullptr) {
      return InvalidArgumentError(recording.root + ": no stream named '" + name + "' to replay");
    }
  }
  return std::unique_ptr<SensorSource>(new ReplaySource(recording, options));
}

}  // namespace exo::pipeline::live
