// TUM RGB-D layout (also 7-Scenes as published by andyzeng/tsdf-fusion-python). See sequence.h.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <tuple>

#include "pipeline/dataset/internal/text_index.h"
#include "pipeline/dataset/sequence.h"

namespace exo::pipeline {

namespace {

namespace fs = std::filesystem;
using internal::CappedWarnings;
using internal::LineError;
using internal::LineRef;
using internal::ListedFrame;

// TUM's associate.py default --max_difference: pairs must be strictly closer than this.
constexpr double kMaxAssociationGapS = 0.02;

// Reads associations.txt: "t_rgb rgb_path t_depth depth_path" lines.
StatusOr<std::vector<FrameRecord>> ReadAssociations(const std::string& root,
                                                    const std::string& source,
                                                    const SequenceOptions& options,
                                                    std::vector<std::string>* warnings) {
  EXO_ASSIGN_OR_RETURN(const std::string text,
                       internal::ReadTextFile(source, options.max_index_file_bytes));
  CappedWarnings missing(warnings, source + ": missing files");
  std::vector<FrameRecord> frames;
  double previous = -std::numeric_limits<double>::infinity();
  for (const internal::TextLine& line : internal::SplitLines(text)) {
    const auto fields = internal::SplitFields(line.text);
    if (fields.size() != 4) {
      return LineError(source, line.number,
                       "expected 't_rgb rgb_path t_depth depth_path', got " +
                           std::to_string(fields.size()) + " field(s): '" + std::string(line.text) +
                           "'");
    }
    FrameRecord frame;
    double t_depth = 0.0;
    if (!internal::ParseDouble(fields[0], &frame.timestamp_s)) {
      return LineError(source, line.number, "'" + std::string(fields[0]) + "' is not a timestamp");
    }
    if (!internal::ParseDouble(fields[2], &t_depth)) {
      return LineError(source, line.number, "'" + std::string(fields[2]) + "' is not a timestamp");
    }
    EXO_RETURN_IF_ERROR(
        internal::CheckIncreasing(source, line.number, previous, frame.timestamp_s));
    previous = frame.timestamp_s;
    frame.image_path = internal::ResolvePath(root, fields[1]);
    frame.depth_path = internal::ResolvePath(root, fields[3]);
    bool present = true;
    for (const std::string* path : {&frame.image_path, &frame.depth_path}) {
      EXO_ASSIGN_OR_RETURN(const bool found,
                           internal::CheckListedFile(*path, source, line.number,
                                                     options.skip_missing_frames, &missing));
      present = present && found;
    }
    if (present) frames.push_back(std::move(frame));
  }
  return frames;
}

// Pairs colour and depth frames as TUM's associate.py does: all pairs closer than the gap, taken
// greedily from the closest, each frame used at most once; the result is in colour order.
std::vector<FrameRecord> Associate(const std::vector<ListedFrame>& rgb,
                                   const std::vector<ListedFrame>& depth,
                                   const std::string& rgb_txt, const std::string& depth_txt,
                                   std::vector<std::string>* warnings) {
  std::vector<std::tuple<double, size_t, size_t>> candidates;  // (|dt|, rgb, depth)
  for (size_t i = 0; i < rgb.size(); ++i) {
    const double t = rgb[i].record.timestamp_s;
    auto it = std::lower_bound(
        depth.begin(), depth.end(), t - kMaxAssociationGapS,
        [](const ListedFrame& entry, double value) { return entry.record.timestamp_s < value; });
    for (; it != depth.end() && it->record.timestamp_s < t + kMaxAssociationGapS; ++it) {
      const double gap = std::abs(it->record.timestamp_s - t);
      if (gap < kMaxAssociationGapS) {
        candidates.emplace_back(gap, i, static_cast<size_t>(it - depth.begin()));
      }
    }
  }
  std::sort(candidates.begin(), candidates.end());
  std::vector<int> depth_of_rgb(rgb.size(), -1);
  std::vector<bool> depth_used(depth.size(), false);
  for (const auto& [gap, i, j] : candidates) {
    if (depth_of_rgb[i] >= 0 || depth_used[j]) continue;
    depth_of_rgb[i] = static_cast<int>(j);
    depth_used[j] = true;
  }

  std::vector<FrameRecord> frames;
  CappedWarnings unmatched_rgb(warnings, rgb_txt + ": colour frames without depth");
  for (size_t i = 0; i < rgb.size(); ++i) {
    if (depth_of_rgb[i] < 0) {
      unmatched_rgb.Add(LineRef(rgb_txt, rgb[i].line) + ": no depth frame within 0.02 s of t=" +
                        std::to_string(rgb[i].record.timestamp_s) + " (colour frame not used)");
      continue;
    }
    FrameRecord frame = rgb[i].record;
    frame.depth_path = depth[static_cast<size_t>(depth_of_rgb[i])].record.image_path;
    frames.push_back(std::move(frame));
  }
  unmatched_rgb.Flush();
  CappedWarnings unmatched_depth(warnings, depth_txt + ": depth frames without colour");
  for (size_t j = 0; j < depth.size(); ++j) {
    if (depth_used[j]) continue;
    unmatched_depth.Add(LineRef(depth_txt, depth[j].line) +
                        ": no colour frame within 0.02 s of t=" +
                        std::to_string(depth[j].record.timestamp_s) + " (depth frame not used)");
  }
  return frames;
}

// Width and height from a PNG's IHDR chunk, without decoding the image.
bool ReadPngSize(const std::string& path, int* width, int* height) {
  std::ifstream in(path, std::ios::binary);
  unsigned char header[24] = {};
  if (!in.read(reinterpret_cast<char*>(header), sizeof(header))) return false;
  static constexpr unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (!std::equal(kSignature, kSignature + 8, header) ||
      std::string(header + 12, header + 16) != std::string("IHDR")) {
    return false;
  }
  auto be32 = [&](int offset) {
    return (uint32_t{header[offset]} << 24) | (uint32_t{header[offset + 1]} << 16) |
           (uint32_t{header[offset + 2]} << 8) | uint32_t{header[offset + 3]};
  };
  const uint32_t w = be32(16), h = be32(20);
  if (w == 0 || h == 0 || w > 1u << 16 || h > 1u << 16) return false;
  *width = static_cast<int>(w);
  *height = static_cast<int>(h);
  return true;
}

// camera-intrinsics.txt: a 3x3 matrix [fx 0 cx; 0 fy cy; 0 0 1], 7-Scenes style.
StatusOr<core::CameraIntrinsics> ReadIntrinsicsMatrix(const std::string& path,
                                                      const std::string& first_depth_path,
                                                      const SequenceOptions& options,
                                                      std::vector<std::string>* warnings) {
  EXO_ASSIGN_OR_RETURN(const std::string text,
                       internal::ReadTextFile(path, options.max_index_file_bytes));
  std::vector<double> k;
  int last_line = 0;
  for (const internal::TextLine& line : internal::SplitLines(text)) {
    for (std::string_view field : internal::SplitFields(line.text, " \t,")) {
      double value = 0.0;
      if (!internal::ParseDouble(field, &value)) {
        return LineError(path, line.number, "'" + std::string(field) + "' is not a number");
      }
      k.push_back(value);
    }
    last_line = line.number;
  }
  if (k.size() != 9) {
    return LineError(path, last_line,
                     "expected a 3x3 matrix (9 numbers), got " + std::to_string(k.size()));
  }
  if (k[1] != 0.0 || k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0) {
    return InvalidArgumentError(path + ": expected [fx 0 cx; 0 fy cy; 0 0 1] (no skew)");
  }
  int width = 640, height = 480;  // Kinect v1, the sensor of TUM RGB-D and 7-Scenes.
  if (first_depth_path.empty() || !ReadPngSize(first_depth_path, &width, &height)) {
    warnings->push_back(path + ": image size not known from a depth PNG; assuming 640x480");
  }
  return core::CameraIntrinsics::Pinhole(width, height, k[0], k[4], k[2], k[5]);
}

StatusOr<core::CameraIntrinsics> ResolveIntrinsics(const std::string& dir,
                                                   const std::string& first_depth_path,
                                                   const SequenceOptions& options,
                                                   std::vector<std::string>* warnings) {
  core::CameraIntrinsics intrinsics;
  const std::string matrix_path = (fs::path(dir) / "camera-intrinsics.txt").string();
  if (options.tum_intrinsics) {
    intrinsics = *options.tum_intrinsics;
    EXO_RETURN_IF_ERROR(intrinsics.Validate().WithContext("SequenceOptions::tum_intrinsics"));
    return intrinsics;
  }
  if (internal::IsRegularFile(matrix_path)) {
    EXO_ASSIGN_OR_RETURN(intrinsics,
                         ReadIntrinsicsMatrix(matrix_path, first_depth_path, options, warnings));
    EXO_RETURN_IF_ERROR(intrinsics.Validate().WithContext(matrix_path));
    return intrinsics;
  }
  warnings->push_back(dir +
                      ": no intrinsics given (SequenceOptions::tum_intrinsics) and no "
                      "camera-intrinsics.txt; using the TUM default fx=fy=525 cx=319.5 cy=239.5 "
                      "at 640x480");
  return core::CameraIntrinsics::Pinhole(640, 480, 525.0, 525.0, 319.5, 239.5);
}

}  // namespace

StatusOr<Sequence> OpenTumSequence(const std::string& dir, const SequenceOptions& options) {
  if (!internal::IsDirectory(dir)) return NotFoundError(dir + ": sequence folder not found");
  if (!(options.tum_depth_scale_m > 0.0) || !std::isfinite(options.tum_depth_scale_m)) {
    return InvalidArgumentError("SequenceOptions::tum_depth_scale_m must be positive, got " +
                                std::to_string(options.tum_depth_scale_m));
  }
  const fs::path root(dir);
  Sequence sequence;
  sequence.root = dir;
  sequence.format = "tum";

  const std::string associations_txt = (root / "associations.txt").string();
  const std::string rgb_txt = (root / "rgb.txt").string();
  const std::string depth_txt = (root / "depth.txt").string();
  std::vector<FrameRecord> frames;
  if (internal::IsRegularFile(associations_txt)) {
    EXO_ASSIGN_OR_RETURN(frames,
                         ReadAssociations(dir, associations_txt, options, &sequence.warnings));
  } else if (internal::IsRegularFile(rgb_txt)) {
    if (!internal::IsRegularFile(depth_txt)) {
      return NotFoundError(depth_txt + ": file not found (needed with " + rgb_txt +
                           " when there is no associations.txt)");
    }
    EXO_ASSIGN_OR_RETURN(const auto rgb, internal::ReadFrameList(dir, rgb_txt, /*with_depth=*/false,
                                                                 options, &sequence.warnings));
    EXO_ASSIGN_OR_RETURN(const auto depth, internal::ReadFrameList(dir, depth_txt, false, options,
                                                                   &sequence.warnings));
    frames = Associate(rgb, depth, rgb_txt, depth_txt, &sequence.warnings);
  } else {
    return NotFoundError(dir +
                         ": not a TUM RGB-D sequence: looked for associations.txt and rgb.txt");
  }
  if (frames.empty()) return InvalidArgumentError(dir + ": no RGB-D frames");

  SensorStream stream;
  stream.sensor.name = "rgbd";
  stream.sensor.kind = SensorKind::kRgbd;
  stream.sensor.depth_scale_m = options.tum_depth_scale_m;
  EXO_ASSIGN_OR_RETURN(stream.sensor.intrinsics, ResolveIntrinsics(dir, frames.front().depth_path,
                                                                   options, &sequence.warnings));
  stream.frames = std::move(frames);
  sequence.streams.push_back(std::move(stream));

  const std::string groundtruth_txt = (root / "groundtruth.txt").string();
  if (internal::IsRegularFile(groundtruth_txt)) {
    EXO_ASSIGN_OR_RETURN(sequence.groundtruth,
                         internal::ReadGroundtruth(groundtruth_txt, options.max_index_file_bytes,
                                                   &sequence.warnings));
  }
  return sequence;
}

}  // namespace exo::pipeline
