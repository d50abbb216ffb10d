#include "pipeline/dataset/internal/text_index.h"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <system_error>

namespace exo::pipeline::internal {

namespace fs = std::filesystem;

Status CheckFileSize(const std::string& path, size_t max_bytes, std::string_view limit_name) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return NotFoundError(path + ": file not found");
  const uintmax_t size = fs::file_size(path, ec);
  if (ec) return UnavailableError(path + ": cannot stat: " + ec.message());
  if (size > max_bytes) {
    return ResourceExhaustedError(path + ": " + std::to_string(size) +
                                  " bytes exceeds the limit of " + std::to_string(max_bytes) +
                                  " bytes (" + std::string(limit_name) + ")");
  }
  return Status::Ok();
}

StatusOr<std::string> ReadTextFile(const std::string& path, size_t max_bytes,
                                   std::string_view limit_name) {
  EXO_RETURN_IF_ERROR(CheckFileSize(path, max_bytes, limit_name));
  std::error_code ec;
  const uintmax_t size = fs::file_size(path, ec);
  if (ec) return UnavailableError(path + ": cannot stat: " + ec.message());
  std::ifstream in(path, std::ios::binary);
  if (!in) return UnavailableError(path + ": cannot open for reading");
  std::string text(static_cast<size_t>(size), '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  // The file may have shrunk between stat and read; keep what was read.
  text.resize(static_cast<size_t>(in.gcount()));
  if (in.bad()) return UnavailableError(path + ": read error");
  return text;
}

std::string_view Trim(std::string_view s) {
  constexpr std::string_view kBlanks = " \t\r\n\v\f";
  const size_t begin = s.find_first_not_of(kBlanks);
  if (begin == std::string_view::npos) return {};
  const size_t end = s.find_last_not_of(kBlanks);
  return s.substr(begin, end - begin + 1);
}

std::vector<TextLine> SplitLines(std::string_view text, bool skip_comments) {
  constexpr std::string_view kBom = "\xEF\xBB\xBF";
  if (text.substr(0, kBom.size()) == kBom) text.remove_prefix(kBom.size());
  std::vector<TextLine> lines;
  int number = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    ++number;
    const std::string_view line = Trim(text.substr(pos, end - pos));
    pos = end + 1;
    if (skip_comments && (line.empty() || line.front() == '#')) continue;
    lines.push_back({number, line});
  }
  return lines;
}

std::vector<std::string_view> SplitFields(std::string_view line, std::string_view delimiters) {
  std::vector<std::string_view> fields;
  size_t pos = 0;
  while (pos < line.size()) {
    const size_t begin = line.find_first_not_of(delimiters, pos);
    if (begin == std::string_view::npos) break;
    size_t end = line.find_first_of(delimiters, begin);
    if (end == std::string_view::npos) end = line.size();
    fields.push_back(line.substr(begin, end - begin));
    pos = end;
  }
  return fields;
}

bool ParseDouble(std::string_view field, double* value) {
  field = Trim(field);
  if (field.empty()) return false;
  double parsed = 0.0;
  const auto [ptr, ec] = std::from_chars(field.data(), field.data() + field.size(), parsed);
  if (ec != std::errc() || ptr != field.data() + field.size() || !std::isfinite(parsed)) {
    return false;
  }
  *value = parsed;
  return true;
}

bool ParseInt64(std::string_view field, int64_t* value) {
  field = Trim(field);
  if (field.empty()) return false;
  int64_t parsed = 0;
  const auto [ptr, ec] = std::from_chars(field.data(), field.data() + field.size(), parsed);
  if (ec != std::errc() || ptr != field.data() + field.size()) return false;
  *value = parsed;
  return true;
}

std::string LineRef(std::string_view source, int line) {
  std::string ref(source);
  ref += ':';
  ref += std::to_string(line);
  return ref;
}

Status LineError(std::string_view source, int line, std::string_view message) {
  std::string text = LineRef(source, line);
  text += ": ";
  text += message;
  return InvalidArgumentError(std::move(text));
}

Status CheckIncreasing(std::string_view source, int line, double previous, double t) {
  if (t <= previous) {
    return LineError(source, line,
                     "timestamp " + std::to_string(t) + " is not after the previous one (" +
                         std::to_string(previous) + ")");
  }
  return Status::Ok();
}

std::string ResolvePath(const std::string& root, std::string_view listed) {
  return (fs::path(root) / fs::path(listed)).lexically_normal().string();
}

bool IsRegularFile(const std::string& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}

bool IsDirectory(const std::string& path) {
  std::error_code ec;
  return fs::is_directory(path, ec);
}

StatusOr<bool> CheckListedFile(const std::string& path, std::string_view source, int line,
                               bool skip_missing, CappedWarnings* warnings) {
  if (IsRegularFile(path)) return true;
  std::string message = LineRef(source, line) + ": listed file not found: " + path;
  if (!skip_missing) return NotFoundError(std::move(message));
  warnings->Add(std::move(message) + " (frame skipped)");
  return false;
}

StatusOr<std::vector<ListedFrame>> ReadFrameList(const std::string& root, const std::string& source,
                                                 bool with_depth, const SequenceOptions& options,
                                                 std::vector<std::string>* warnings) {
  EXO_ASSIGN_OR_RETURN(const std::string text, ReadTextFile(source, options.max_index_file_bytes));
  CappedWarnings missing(warnings, source + ": missing files");
  const size_t expected_fields = with_depth ? 3 : 2;
  std::vector<ListedFrame> frames;
  double previous = -std::numeric_limits<double>::infinity();
  for (const TextLine& line : SplitLines(text)) {
    const std::vector<std::string_view> fields = SplitFields(line.text);
    if (fields.size() != expected_fields) {
      return LineError(source, line.number,
                       std::string("expected '") +
                           (with_depth ? "timestamp color_path depth_path" : "timestamp path") +
                           "', got " + std::to_string(fields.size()) + " field(s): '" +
                           std::string(line.text) + "'");
    }
    ListedFrame frame;
    frame.line = line.number;
    if (!ParseDouble(fields[0], &frame.record.timestamp_s)) {
      return LineError(source, line.number, "'" + std::string(fields[0]) + "' is not a timestamp");
    }
    EXO_RETURN_IF_ERROR(CheckIncreasing(source, line.number, previous, frame.record.timestamp_s));
    previous = frame.record.timestamp_s;
    frame.record.image_path = ResolvePath(root, fields[1]);
    if (with_depth) frame.record.depth_path = ResolvePath(root, fields[2]);
    bool present = true;
    for (const std::string* path : {&frame.record.image_path, &frame.record.depth_path}) {
      if (path->empty()) continue;
      EXO_ASSIGN_OR_RETURN(
          const bool found,
          CheckListedFile(*path, source, line.number, options.skip_missing_frames, &missing));
      present = present && found;
    }
    if (present) frames.push_back(std::move(frame));
  }
  return frames;
}

StatusOr<core::Trajectory> ReadGroundtruth(const std::string& path, size_t max_bytes,
                                           std::vector<std::string>* warnings) {
  EXO_ASSIGN_OR_RETURN(const std::string text, ReadTextFile(path, max_bytes));
  return core::ParseTumTrajectory(text, path, warnings);
}

void CappedWarnings::Add(std::string warning) {
  if (count_ < cap_) out_->push_back(std::move(warning));
  ++count_;
}

void CappedWarnings::Flush() {
  if (flushed_ || count_ <= cap_) return;
  flushed_ = true;
  out_->push_back(summary_ + ": " + std::to_string(count_ - cap_) + " more like the above");
}

}  // namespace exo::pipeline::internal
