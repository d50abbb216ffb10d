// The live loop's input side: per-stream queues that the source's threads fill, and the frame
// sets the odometry takes from them in time order (live_loop.h states the rules: the camera queue
// bound and its drop rule, waiting for every stream and the IMU up to a set's time, not
// waiting for a late or silent live stream). Thread-safe: Deliver and EndOfStream from the
// source's threads, Next from the odometry's, the rest from anywhere.
#ifndef EXO_PIPELINE_LIVE_INTERNAL_FRAME_SETS_H_
#define EXO_PIPELINE_LIVE_INTERNAL_FRAME_SETS_H_

#include <cmath>
#include <condition_variable>
#include <deque>
#include <limits>
#include <map>
#include <mutex>
#include <optional>
#include <vector>

#include "core/imu_sample.h"
#include "pipeline/live/live_loop.h"
#include "pipeline/live/sensor_source.h"

namespace exo::pipeline::live::internal {

// What a stream is to the odometry.
enum class StreamRole {
  kIgnored,   // Delivered and counted, not used.
  kImu,       // The odometry's IMU: never dropped.
  kMember,    // A camera the odometry tracks: its frames make frame sets.
  kRight,     // The right camera of a stereo pair: joins its left camera's frame of one index.
  kPoseOnly,  // An RGB-D camera the odometry does not track: in sets, posed by interpolation.
};

struct StreamSetup {
  std::string name;
  StreamRole role = StreamRole::kIgnored;
  int input = -1;  // kMember: the odometry input; kRight: its left camera's input.
  // The odometry's trigger camera (FrameSetGrouping::kByTrigger): its frames make the sets, the
  // other members' frames join the first trigger frame at or after them. At most one stream.
  bool trigger = false;
};

struct FrameSet {
  // A preview: one frame of a tracked camera other than the trigger, handed over before its set
  // so that the odometry can track it off the trigger's path (VisualInertialOdometry::
  // PretrackImage). Its one member stays queued and comes again in its set; `imu` holds the
  // samples up to the first at or after its time.
  bool preview = false;
  double timestamp_s = 0.0;
  Clock::time_point first_arrival;  // The earliest arrival among its members of its time.
  // kMember and kPoseOnly frames of this time and, in a trigger's set, those attached to it
  // (earlier timestamps: at most one per stream).
  std::vector<SensorPacket> members;
  std::map<int, SensorPacket> rights;  // By their left camera's input.
  // To feed before it: all before its time and the first at or after it (NextImu: the next).
  std::vector<core::ImuSample> imu;
};

class FrameSetAssembler {
 public:
  FrameSetAssembler(std::vector<StreamSetup> streams, bool paced, size_t camera_queue,
                    double max_wait_s);

  void Deliver(SensorPacket packet);
  void EndOfStream(int stream, const Status& status);
  // The next frame set in time order; waits for it, handing over previews (FrameSet::preview)
  // while it waits. Empty once every member stream has ended and its queue is drained, or after
  // Close. A frame is previewed when its set is the next one, it is not at a time the trigger has
  // or is due to have (such a frame is tracked beside the trigger's, in parallel), and the IMU
  // has reached it.
  std::optional<FrameSet> Next();
  // The IMU sample after the last one taken (the second at or after the set's time, which the
  // window solve interpolates with); waits for it. Empty without an IMU, once it has ended, after
  // Close, or (live) when it has not come within the wait limit.
  std::optional<core::ImuSample> NextImu();
  // Ends Next and wakes producers waiting for room; later deliveries are counted and discarded.
  void Close();

  const StreamSetup& stream(int k) const { return streams_[static_cast<size_t>(k)].setup; }
  std::vector<StreamCounts> counts() const;
  size_t queued() const;   // Camera and RGB-D frames waiting, all streams.
  size_t dropped() const;  // By the camera queue rule, all streams.
  size_t high_water() const;

 private:
  struct StreamState {
    StreamSetup setup;
    std::deque<SensorPacket> queue;
    double watermark = -std::numeric_limits<double>::infinity();
    Clock::time_point last_arrival;
    double spacing_s = 0.0;  // Between its last two frames (its period, once it has two).
    double previewed_t = -std::numeric_limits<double>::infinity();  // Its last preview's time.
    bool ended = false;
    StreamCounts counts;
  };
  static bool InSets(const StreamState& s) {
    return s.setup.role == StreamRole::kMember || s.setup.role == StreamRole::kPoseOnly;
  }
  // A live stream that delivered before and nothing for a second (a driver that hangs).
  static bool Silent(const StreamState& s, Clock::time_point now) {
    return std::isfinite(s.watermark) && now - s.last_arrival > std::chrono::seconds(1);
  }
  bool CaughtUp(double t, Clock::time_point first_arrival, Clock::time_point now) const;
  // The next set's time, and whether it is a trigger's (which takes attached frames); infinity
  // while nothing is queued.
  std::pair<double, bool> NextTime(Clock::time_point now) const;
  FrameSet Take(double t, bool attach, Clock::time_point first_arrival);
  // A preview of a frame whose set is the one at `next_t` (see Next), or none.
  std::optional<FrameSet> TakePreview(double next_t);
  // Moves the IMU samples up to the first at or after `t` into `out`.
  void TakeImuUpTo(double t, std::vector<core::ImuSample>* out);

  const bool paced_;
  const size_t camera_queue_;
  const double max_wait_s_;
  mutable std::mutex mutex_;
  std::condition_variable ready_;     // Something arrived or ended (Next waits).
  std::condition_variable space_;     // A queue has room (paced producers wait).
  std::vector<StreamState> streams_;  // Guarded by mutex_, as are the three below.
  double taken_t_ = -std::numeric_limits<double>::infinity();
  bool closed_ = false;
  size_t high_water_ = 0;
};

}  // namespace exo::pipeline::live::internal

#endif  // EXO_PIPELINE_LIVE_INTERNAL_FRAME_SETS_H_
