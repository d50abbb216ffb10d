#include "pipeline/live/internal/frame_sets.h"

#include <algorithm>
#include <cmath>

namespace exo::pipeline::live::internal {
namespace {

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

}  // namespace

FrameSetAssembler::FrameSetAssembler(std::vector<StreamSetup> streams, bool paced,
                                     size_t camera_queue, double max_wait_s)
    : paced_(paced), camera_queue_(camera_queue), max_wait_s_(max_wait_s) {
  for (StreamSetup& setup : streams) {
    StreamState state;
    state.counts.name = setup.name;
    state.setup = std::move(setup);
    streams_.push_back(std::move(state));
  }
}

void FrameSetAssembler::Deliver(SensorPacket packet) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (packet.stream < 0 || packet.stream >= static_cast<int>(streams_.size())) return;
  StreamState& s = streams_[static_cast<size_t>(packet.stream)];
  ++s.counts.delivered;
  if (s.setup.role == StreamRole::kIgnored || closed_) return;
  if (s.setup.role != StreamRole::kImu) {
    // Waiting first: Next reads the watermark as "this stream has delivered up to here", which
    // holds only once the packet is in the queue.
    if (paced_) {
      space_.wait(lock, [&] { return closed_ || s.queue.size() < camera_queue_; });
      if (closed_) return;
    }
    if (packet.timestamp_s <= taken_t_) {  // Its frame set has gone without it.
      ++s.counts.late;
      s.watermark = std::max(s.watermark, packet.timestamp_s);
      ready_.notify_all();
      return;
    }
    if (!paced_ && s.queue.size() >= camera_queue_) {
      s.queue.pop_front();
      ++s.counts.dropped;
    }
  }
  if (std::isfinite(s.watermark) && packet.timestamp_s > s.watermark) {
    s.spacing_s = packet.timestamp_s - s.watermark;
  }
  s.watermark = std::max(s.watermark, packet.timestamp_s);
  s.last_arrival = packet.arrival;
  s.queue.push_back(std::move(packet));
  if (s.setup.role != StreamRole::kImu) high_water_ = std::max(high_water_, s.queue.size());
  ready_.notify_all();
}

void FrameSetAssembler::EndOfStream(int stream, const Status& status) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (stream < 0 || stream >= static_cast<int>(streams_.size())) return;
  streams_[static_cast<size_t>(stream)].ended = true;
  if (!status.ok()) streams_[static_cast<size_t>(stream)].counts.error = status.message();
  ready_.notify_all();
}

void FrameSetAssembler::Close() {
  std::lock_guard<std::mutex> lock(mutex_);
  closed_ = true;
  ready_.notify_all();
  space_.notify_all();
}

bool FrameSetAssembler::CaughtUp(double t, Clock::time_point first_arrival,
                                 Clock::time_point now) const {
  const bool waited_enough = !paced_ && Seconds(now - first_arrival) > max_wait_s_;
  for (const StreamState& s : streams_) {
    if (s.setup.role == StreamRole::kIgnored || s.ended || waited_enough) continue;
    // A live stream silent for a second is not waited for (a driver that hangs).
    if (!paced_ && Silent(s, now)) continue;
    if (s.setup.role == StreamRole::kImu) {
      // The pose needs the IMU up to t: one sample at or after it (the window solve, the next).
      const bool covered = std::any_of(s.queue.begin(), s.queue.end(),
                                       [t](const SensorPacket& p) { return p.timestamp_s >= t; });
      if (!covered) return false;
    } else if (s.watermark < t) {
      // A live camera whose next frame is not due before t has nothing for this set (a 15 Hz
      // RGB-D camera beside a 20 Hz trigger: waiting for its next frame would hold the pose up to
      // a period). Due: a quarter of a period early, for jitter.
      const bool due = !(s.spacing_s > 0.0) || s.watermark + 0.75 * s.spacing_s <= t;
      if (paced_ || due) return false;
    }
  }
  return true;
}

std::pair<double, bool> FrameSetAssembler::NextTime(Clock::time_point now) const {
  const StreamState* trigger = nullptr;
  for (const StreamState& s : streams_) {
    if (s.setup.trigger && s.setup.role == StreamRole::kMember) trigger = &s;
  }
  // Without a trigger stream, or once it has ended or (live) fallen silent: one set per time.
  if (trigger == nullptr || (trigger->ended && trigger->queue.empty()) ||
      (!paced_ && Silent(*trigger, now))) {
    double next = std::numeric_limits<double>::infinity();
    for (const StreamState& s : streams_) {
      if (InSets(s) && !s.queue.empty()) next = std::min(next, s.queue.front().timestamp_s);
    }
    return {next, false};
  }
  if (trigger->queue.empty()) return {std::numeric_limits<double>::infinity(), true};
  const double t = trigger->queue.front().timestamp_s;
  // Two frames of one stream before the trigger's: the earlier is a set of its own (as
  // RunOdometry plans them), first.
  double own = std::numeric_limits<double>::infinity();
  for (const StreamState& s : streams_) {
    if (InSets(s) && &s != trigger && s.queue.size() >= 2 && s.queue[1].timestamp_s <= t) {
      own = std::min(own, s.queue.front().timestamp_s);
    }
  }
  return own < t ? std::make_pair(own, false) : std::make_pair(t, true);
}

std::optional<FrameSet> FrameSetAssembler::Next() {
  std::optional<FrameSet> set;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    while (!set) {
      if (closed_) return std::nullopt;
      bool open = false;
      for (const StreamState& s : streams_) {
        if (InSets(s) && (!s.ended || !s.queue.empty())) open = true;
      }
      if (!open) return std::nullopt;
      const auto [next, attach] = NextTime(Clock::now());
      if (!std::isfinite(next)) {
        if ((set = TakePreview(next))) break;
        ready_.wait_for(lock, std::chrono::milliseconds(20));
        continue;
      }
      Clock::time_point arrival = Clock::time_point::max();
      for (const StreamState& s : streams_) {
        if (InSets(s) && !s.queue.empty() && s.queue.front().timestamp_s == next) {
          arrival = std::min(arrival, s.queue.front().arrival);
        }
      }
      const Clock::time_point now = Clock::now();
      if (CaughtUp(next, arrival, now)) {
        set = Take(next, attach, arrival);
      } else if ((set = TakePreview(next))) {
        break;
      } else {
        const auto give_up = arrival + std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(max_wait_s_));
        ready_.wait_until(lock, std::min(now + std::chrono::milliseconds(5), give_up));
      }
    }
  }
  space_.notify_all();
  return set;
}

std::optional<core::ImuSample> FrameSetAssembler::NextImu() {
  std::unique_lock<std::mutex> lock(mutex_);
  StreamState* imu = nullptr;
  for (StreamState& s : streams_) {
    if (s.setup.role == StreamRole::kImu) imu = &s;
  }
  if (imu == nullptr) return std::nullopt;
  const Clock::time_point give_up = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                       std::chrono::duration<double>(max_wait_s_));
  while (imu->queue.empty() && !imu->ended && !closed_) {
    if (!paced_ && (Clock::now() >= give_up || Silent(*imu, Clock::now()))) return std::nullopt;
    ready_.wait_until(lock, paced_ ? Clock::now() + std::chrono::milliseconds(20) : give_up);
  }
  if (imu->queue.empty()) return std::nullopt;
  const core::ImuSample sample = imu->queue.front().imu;
  imu->queue.pop_front();
  ++imu->counts.used;
  return sample;
}

FrameSet FrameSetAssembler::Take(double t, bool attach, Clock::time_point first_arrival) {
  FrameSet set;
  set.timestamp_s = t;
  set.first_arrival = first_arrival;
  for (StreamState& s : streams_) {
    if (!InSets(s) || s.queue.empty()) continue;
    const double front = s.queue.front().timestamp_s;
    if (front == t || (attach && front < t)) {
      set.members.push_back(std::move(s.queue.front()));
      s.queue.pop_front();
      ++s.counts.used;
    }
  }
  for (StreamState& s : streams_) {
    if (s.setup.role == StreamRole::kRight) {
      // The partner of the left camera's frame of the same index, when it came.
      for (const SensorPacket& left : set.members) {
        if (streams_[static_cast<size_t>(left.stream)].setup.input != s.setup.input) continue;
        while (!s.queue.empty() && s.queue.front().index < left.index) s.queue.pop_front();
        if (!s.queue.empty() && s.queue.front().index == left.index) {
          set.rights.emplace(s.setup.input, std::move(s.queue.front()));
          s.queue.pop_front();
          ++s.counts.used;
        }
      }
    }
  }
  TakeImuUpTo(t, &set.imu);
  taken_t_ = t;
  return set;
}

void FrameSetAssembler::TakeImuUpTo(double t, std::vector<core::ImuSample>* out) {
  for (StreamState& s : streams_) {
    if (s.setup.role != StreamRole::kImu) continue;
    bool after = false;
    while (!s.queue.empty() && !after) {
      after = s.queue.front().timestamp_s >= t;
      out->push_back(s.queue.front().imu);
      s.queue.pop_front();
      ++s.counts.used;
    }
  }
}

std::optional<FrameSet> FrameSetAssembler::TakePreview(double next_t) {
  const StreamState* trigger = nullptr;
  const StreamState* imu = nullptr;
  for (const StreamState& s : streams_) {
    if (s.setup.trigger && s.setup.role == StreamRole::kMember) trigger = &s;
    if (s.setup.role == StreamRole::kImu) imu = &s;
  }
  if (trigger == nullptr || imu == nullptr || !(trigger->spacing_s > 0.0)) return std::nullopt;
  // The trigger's next frame is due from here (a quarter of a period early, for jitter).
  const double trigger_due = trigger->watermark + 0.75 * trigger->spacing_s;
  for (StreamState& s : streams_) {
    if (s.setup.role != StreamRole::kMember || s.setup.trigger) continue;
    for (const SensorPacket& packet : s.queue) {
      const double c = packet.timestamp_s;
      if (c <= s.previewed_t) continue;
      if (c > next_t || c >= trigger_due) break;
      const bool at_trigger =
          std::any_of(trigger->queue.begin(), trigger->queue.end(),
                      [c](const SensorPacket& p) { return p.timestamp_s == c; });
      const bool imu_reached = !imu->queue.empty() && imu->queue.back().timestamp_s >= c;
      if (at_trigger || !imu_reached) break;
      FrameSet preview;
      preview.preview = true;
      preview.timestamp_s = c;
      preview.first_arrival = packet.arrival;
      preview.members.push_back(packet);  // Shares the images; the packet stays queued.
      s.previewed_t = c;
      TakeImuUpTo(c, &preview.imu);
      return preview;
    }
  }
  return std::nullopt;
}

std::vector<StreamCounts> FrameSetAssembler::counts() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<StreamCounts> out;
  for (const StreamState& s : streams_) out.push_back(s.counts);
  return out;
}

size_t FrameSetAssembler::queued() const {
  std::lock_guard<std::mutex> lock(mutex_);
  size_t n = 0;
  for (const StreamState& s : streams_) n += s.setup.role == StreamRole::kImu ? 0 : s.queue.size();
  return n;
}

size_t FrameSetAssembler::dropped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  size_t n = 0;
  for (const StreamState& s : streams_) n += s.counts.dropped;
  return n;
}

size_t FrameSetAssembler::high_water() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return high_water_;
}

}  // namespace exo::pipeline::live::internal
