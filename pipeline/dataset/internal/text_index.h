// Helpers shared by the sequence readers: reading index files under a size guard, splitting them
// into numbered lines and fields, strict number parsing, and "file:line: message" errors.
//
// Not part of the public interface of exo_pipeline; only pipeline/dataset/*.cc include this.
#ifndef EXO_PIPELINE_DATASET_INTERNAL_TEXT_INDEX_H_
#define EXO_PIPELINE_DATASET_INTERNAL_TEXT_INDEX_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/status.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"

namespace exo::pipeline::internal {

// One line of a text file, without its line terminator ("\n" or "\r\n") and with surrounding
// blanks trimmed. `number` is 1-based.
struct TextLine {
  int number = 0;
  std::string_view text;
};

// Reads a whole file. NotFound when it does not exist; ResourceExhausted when it is larger than
// `max_bytes` (SequenceOptions::max_index_file_bytes), so that a wrong path to a huge file fails
// fast instead of filling memory.
Status CheckFileSize(const std::string& path, size_t max_bytes,
                     std::string_view limit_name = "SequenceOptions::max_index_file_bytes");
StatusOr<std::string> ReadTextFile(
    const std::string& path, size_t max_bytes,
    std::string_view limit_name = "SequenceOptions::max_index_file_bytes");

// Splits `text` into lines, dropping a leading UTF-8 byte-order mark. With `skip_comments`, lines
// that are empty after trimming or that start with '#' are left out (their numbers are skipped,
// so the remaining lines keep their true 1-based numbers). The views point into `text`.
std::vector<TextLine> SplitLines(std::string_view text, bool skip_comments = true);

// Splits a line into fields separated by any run of the characters in `delimiters`; empty fields
// are dropped, so "a, b" with delimiters ", " gives {"a", "b"}.
std::vector<std::string_view> SplitFields(std::string_view line,
                                          std::string_view delimiters = " \t");

// Strict parsers: the whole (trimmed) field must be a number; doubles must be finite.
bool ParseDouble(std::string_view field, double* value);
bool ParseInt64(std::string_view field, int64_t* value);

std::string_view Trim(std::string_view s);

// InvalidArgument "<source>:<line>: <message>".
Status LineError(std::string_view source, int line, std::string_view message);
std::string LineRef(std::string_view source, int line);

// Fails with LineError unless t > previous.
Status CheckIncreasing(std::string_view source, int line, double previous, double t);

// A path listed in an index file, resolved against the folder it is relative to. Absolute paths
// are kept. The result is lexically normalised.
std::string ResolvePath(const std::string& root, std::string_view listed);

// True when `path` names an existing regular file (or a symlink to one). Never throws.
bool IsRegularFile(const std::string& path);
bool IsDirectory(const std::string& path);

class CappedWarnings;

// Checks a file listed at `source`:`line`. Returns true when it exists. When it does not: with
// `skip_missing` records a warning naming both and returns false; else fails with NotFound
// "<source>:<line>: listed file not found: <path>".
StatusOr<bool> CheckListedFile(const std::string& path, std::string_view source, int line,
                               bool skip_missing, CappedWarnings* warnings);

// A frame read from an index file, with the 1-based line that listed it.
struct ListedFrame {
  FrameRecord record;
  int line = 0;
};

// Reads a frame list: "t path" lines, or "t color_path depth_path" with `with_depth`; '#' comment
// lines. Paths are resolved against `root`; timestamps must increase strictly. A frame whose file
// is missing fails (NotFound naming source:line and the path) or, with
// options.skip_missing_frames, is left out with a warning.
StatusOr<std::vector<ListedFrame>> ReadFrameList(const std::string& root, const std::string& source,
                                                 bool with_depth, const SequenceOptions& options,
                                                 std::vector<std::string>* warnings);

// Reads a TUM-format ground-truth trajectory (core::ParseTumTrajectory) under the size guard;
// repeated timestamps become a warning.
StatusOr<core::Trajectory> ReadGroundtruth(const std::string& path, size_t max_bytes,
                                           std::vector<std::string>* warnings);

// Collects warnings of one kind, keeping the first `cap` verbatim and summarising the rest in one
// extra line when Flush() is called: "<summary>: 123 more like the above". Nothing is dropped
// silently.
class CappedWarnings {
 public:
  CappedWarnings(std::vector<std::string>* out, std::string summary, size_t cap = 10)
      : out_(out), summary_(std::move(summary)), cap_(cap) {}
  CappedWarnings(const CappedWarnings&) = delete;
  CappedWarnings& operator=(const CappedWarnings&) = delete;
  ~CappedWarnings() { Flush(); }

  void Add(std::string warning);
  void Flush();
  size_t count() const { return count_; }

 private:
  std::vector<std::string>* out_;
  std::string summary_;
  size_t cap_;
  size_t count_ = 0;
  bool flushed_ = false;
};

}  // namespace exo::pipeline::internal

#endif  // EXO_PIPELINE_DATASET_INTERNAL_TEXT_INDEX_H_
