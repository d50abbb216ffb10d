// Where the live loop's sensor data comes from (DESIGN.md, "The live loop"): a source delivers
// each stream's frames and IMU samples on its own threads, on its own clock, to a receiver that
// must never hold it up (a camera driver does not wait). The recording replay below is one such
// source; a live camera is another behind the same interface (README, "The live loop").
#ifndef EXO_PIPELINE_LIVE_SENSOR_SOURCE_H_
#define EXO_PIPELINE_LIVE_SENSOR_SOURCE_H_

#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "core/imu_sample.h"
#include "core/rgbd_frame.h"
#include "core/status.h"
#include "pipeline/dataset/sequence.h"

namespace exo::pipeline::live {

using Clock = std::chrono::steady_clock;

// One delivery: an IMU sample, a camera image or an RGB-D frame of stream `stream`.
struct SensorPacket {
  int stream = 0;             // Index into the source's rig().streams.
  size_t index = 0;           // Frame or sample number within its stream, from 0.
  double timestamp_s = 0.0;   // Sensor time.
  Clock::time_point arrival;  // When the source delivered it (the frame "reached" the loop).
  core::ImuSample imu;        // IMU streams.
  cv::Mat grey;               // Camera streams: CV_8UC1.
  core::RgbdFrame rgbd;       // RGB-D streams: colour (BGR) and depth (CV_16UC1).
};

// What a source delivers to. Called from the source's threads, one thread per stream (so
// concurrently for different streams, in order within a stream).
class SensorReceiver {
 public:
  virtual ~SensorReceiver() = default;
  // Takes the packet. With SensorSource::paced() false it must return at once; with true it may
  // wait (back-pressure on a recording read as fast as it can be processed).
  virtual void Deliver(SensorPacket packet) = 0;
  // Stream `stream` delivers nothing more: its end, a driver stop, or an error (`status`).
  virtual void EndOfStream(int stream, const Status& status) = 0;
};

class SensorSource {
 public:
  virtual ~SensorSource() = default;
  // The rig: every stream's sensor (name, kind, intrinsics, extrinsics, rates, noise). A live
  // driver leaves the streams' frame lists empty; a recording has them.
  virtual const Sequence& rig() const = 0;
  // Whether Deliver may wait: true only for a recording replayed as fast as possible.
  virtual bool paced() const = 0;
  // Starts delivering to `receiver` (which must outlive Stop). Call once.
  virtual Status Start(SensorReceiver* receiver) = 0;
  // Stops delivering and joins the source's threads; EndOfStream has been called for every
  // stream when it returns. Idempotent; the destructor calls it.
  virtual void Stop() = 0;
  // CPU time the source's threads spent decoding so far [s]: a recording's PNG and JPEG files,
  // work a driver that hands over raw frames does not do (the loop reports its CPU with and
  // without it). Default: 0.
  virtual double decode_cpu_s() const { return 0.0; }
};

struct ReplayOptions {
  // Playback speed: 1 = real time (each packet delivered when the recording's clock reaches its
  // timestamp), 2 = twice as fast, 0 = as fast as the receiver takes them (paced). Default: 1.
  double rate = 1.0;
  // Streams to replay, by name. Empty = all.
  std::vector<std::string> streams;
  // A stream of this name stops (EndOfStream, as a driver that dies) at sensor time
  // `stop_stream_at_s` after its first packet. Empty = none. For tests of a source that stops.
  std::string stop_stream;
  double stop_stream_at_s = 0.0;
  // Nice steps below the caller for the decoding threads (a camera driver hands over decoded
  // frames; the recording's decoding should not take a core from the loop's pose path). Each
  // frame is decoded a period ahead, so the lower priority costs no lateness unless the machine
  // is saturated. 0: same priority. Default: 10.
  int decode_nice = 10;
  Status Validate() const;
};

// Replays `recording` (which must outlive the source), each stream on its own thread: each frame
// is decoded (a driver's work) while the previous one is due, so that it is ready at its own
// timestamp (scaled by the rate), when it is delivered. The clock starts at Start() at the
// earliest timestamp of all streams. A frame that cannot be decoded ends its stream with the
// error.
StatusOr<std::unique_ptr<SensorSource>> CreateReplaySource(const Sequence& recording,
                                                           const ReplayOptions& options);

}  // namespace exo::pipeline::live

#endif  // EXO_PIPELINE_LIVE_SENSOR_SOURCE_H_
