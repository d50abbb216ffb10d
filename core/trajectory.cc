#include "core/trajectory.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string_view>
#include <system_error>

namespace exo::core {
namespace {

constexpr std::array<const char*, 8> kFieldNames = {"t", "tx", "ty", "tz", "qx", "qy", "qz", "qw"};

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

std::string Where(const std::string& source_name, int line_number) {
  return source_name + ":" + std::to_string(line_number) + ": ";
}

// Splits on blanks (tabs, spaces; a trailing '\r' of CRLF files counts as a blank).
std::vector<std::string_view> SplitFields(std::string_view line) {
  std::vector<std::string_view> fields;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && IsSpace(line[i])) ++i;
    const size_t begin = i;
    while (i < line.size() && !IsSpace(line[i])) ++i;
    if (i > begin) fields.push_back(line.substr(begin, i - begin));
  }
  return fields;
}

// Parses the whole token as a double; a leading '+' is accepted (from_chars does not).
bool ParseDouble(std::string_view token, double* value) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, *value);
  return ec == std::errc() && ptr == end;
}

}  // namespace

StatusOr<Trajectory> ParseTumTrajectory(const std::string& text, const std::string& source_name,
                                        std::vector<std::string>* warnings) {
  Trajectory trajectory;
  int line_number = 0;
  int previous_line = 0;
  int repeats = 0, first_repeat_line = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    size_t eol = text.find('\n', pos);
    if (eol == std::string::npos) eol = text.size();
    const std::string_view line(text.data() + pos, eol - pos);
    pos = eol + 1;
    ++line_number;

    const std::vector<std::string_view> fields = SplitFields(line);
    if (fields.empty() || fields.front().front() == '#') continue;
    if (fields.size() != kFieldNames.size()) {
      return InvalidArgumentError(Where(source_name, line_number) +
                                  "expected 8 numbers 't tx ty tz qx qy qz qw', got " +
                                  std::to_string(fields.size()) + " fields");
    }
    std::array<double, 8> v{};
    for (size_t k = 0; k < fields.size(); ++k) {
      if (!ParseDouble(fields[k], &v[k])) {
        return InvalidArgumentError(Where(source_name, line_number) + "field " + kFieldNames[k] +
                                    ": '" + std::string(fields[k]) + "' is not a number");
      }
      if (!std::isfinite(v[k])) {
        return InvalidArgumentError(Where(source_name, line_number) + "field " + kFieldNames[k] +
                                    ": non-finite value '" + std::string(fields[k]) + "'");
      }
    }
    const Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    const double norm = q.norm();
    // Guards both an all-zero quaternion and one too small to normalise meaningfully.
    if (!(norm > 1e-12) || !std::isfinite(norm)) {
      return InvalidArgumentError(Where(source_name, line_number) +
                                  "zero or degenerate quaternion (norm " + std::to_string(norm) +
                                  ")");
    }
    if (!trajectory.empty() && v[0] == trajectory.back().timestamp_s) {
      // Real files repeat a time now and then (TUM's own fr2/desk ground truth does); TUM's and
      // evo's tools take one pose per time. The first is kept.
      if (repeats++ == 0) first_repeat_line = line_number;
      continue;
    }
    if (!trajectory.empty() && !(v[0] > trajectory.back().timestamp_s)) {
      char buffer[160];
      std::snprintf(buffer, sizeof(buffer),
                    "timestamp %.9f is not after the previous one %.9f (line %d); sort the file "
                    "by time",
                    v[0], trajectory.back().timestamp_s, previous_line);
      return InvalidArgumentError(Where(source_name, line_number) + buffer);
    }
    StampedPose pose;
    pose.timestamp_s = v[0];
    pose.T_world_body = SE3(q, Eigen::Vector3d(v[1], v[2], v[3]));
    trajectory.push_back(pose);
    previous_line = line_number;
  }
  if (repeats > 0) {
    const std::string warning =
        Where(source_name, first_repeat_line) + std::to_string(repeats) + " pose" +
        (repeats == 1 ? " repeats" : "s repeat") +
        " the timestamp of the line before; the first pose of each time is kept";
    if (warnings != nullptr) {
      warnings->push_back(warning);
    } else {
      std::fprintf(stderr, "warning: %s\n", warning.c_str());
    }
  }
  return trajectory;
}

StatusOr<Trajectory> ReadTumTrajectory(const std::string& path,
                                       std::vector<std::string>* warnings) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return NotFoundError("cannot open trajectory '" + path + "': " + std::strerror(errno));
  }
  std::ostringstream contents;
  contents << in.rdbuf();
  if (in.bad()) return DataLossError("error reading trajectory '" + path + "'");
  return ParseTumTrajectory(contents.str(), path, warnings);
}

std::string FormatTumPose(const StampedPose& pose) {
  char buffer[512];
  // The timestamp in the shortest fixed form that reads back to the same double, so that
  // timestamps still match other files exactly (%.9f would print representation noise).
  const auto [end, ec] =
      std::to_chars(buffer, buffer + 64, pose.timestamp_s, std::chars_format::fixed);
  if (ec != std::errc()) return {};  // Cannot happen for finite timestamps below 1e50.
  std::string out(buffer, end);
  const Eigen::Vector3d& t = pose.T_world_body.translation();
  const Eigen::Quaterniond& q = pose.T_world_body.rotation();
  const int n = std::snprintf(buffer, sizeof(buffer), " %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n",
                              t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
  if (n > 0) out.append(buffer, std::min<size_t>(static_cast<size_t>(n), sizeof(buffer) - 1));
  return out;
}

std::string FormatTumTrajectory(const Trajectory& trajectory) {
  std::string out = kTumHeader;
  for (const StampedPose& pose : trajectory) out += FormatTumPose(pose);
  return out;
}

Status WriteTumTrajectory(const std::string& path, const Trajectory& trajectory) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    return InvalidArgumentError("cannot open '" + path + "' for writing: " + std::strerror(errno));
  }
  const std::string text = FormatTumTrajectory(trajectory);
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  out.close();
  if (!out) return DataLossError("error writing trajectory '" + path + "'");
  return Status::Ok();
}

StatusOr<SE3> InterpolatePose(const Trajectory& trajectory, double t, double max_gap_s,
                              double tolerance_s) {
  if (!std::isfinite(t)) {
    return InvalidArgumentError("InterpolatePose: non-finite time " + std::to_string(t));
  }
  if (trajectory.empty()) {
    return OutOfRangeError("InterpolatePose: trajectory is empty");
  }
  char buffer[200];
  const StampedPose& first = trajectory.front();
  const StampedPose& last = trajectory.back();
  if (t < first.timestamp_s - tolerance_s || t > last.timestamp_s + tolerance_s) {
    std::snprintf(buffer, sizeof(buffer),
                  "InterpolatePose: t = %.9f outside the trajectory [%.9f, %.9f]", t,
                  first.timestamp_s, last.timestamp_s);
    return OutOfRangeError(buffer);
  }
  if (t <= first.timestamp_s) return first.T_world_body;
  if (t >= last.timestamp_s) return last.T_world_body;

  // First sample strictly after t; it exists and is not the first one (checked above).
  const auto after = std::upper_bound(
      trajectory.begin(), trajectory.end(), t,
      [](double time, const StampedPose& pose) { return time < pose.timestamp_s; });
  const StampedPose& b = *after;
  const StampedPose& a = *(after - 1);
  if (t == a.timestamp_s) return a.T_world_body;
  const double dt = b.timestamp_s - a.timestamp_s;
  if (dt > max_gap_s) {
    // A time within the tolerance of a sample is that sample, even next to a gap.
    if (t - a.timestamp_s <= tolerance_s) return a.T_world_body;
    if (b.timestamp_s - t <= tolerance_s) return b.T_world_body;
    std::snprintf(buffer, sizeof(buffer),
                  "InterpolatePose: t = %.9f falls in a gap of %.6f s between samples at %.9f "
                  "and %.9f (max gap %.6f s)",
                  t, dt, a.timestamp_s, b.timestamp_s, max_gap_s);
    return OutOfRangeError(buffer);
  }
  return SE3::Interpolate(a.T_world_body, b.T_world_body, (t - a.timestamp_s) / dt);
}

}  // namespace exo::core
