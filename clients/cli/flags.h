// A small strict command-line flag parser for the exosense CLI: `--name value` or `--name=value`,
// boolean flags without a value, `--help`. Unknown flags, missing values, malformed numbers and
// missing required flags are errors that name the flag.
#ifndef EXO_CLIENTS_CLI_FLAGS_H_
#define EXO_CLIENTS_CLI_FLAGS_H_

#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "core/camera_model.h"
#include "core/status.h"

namespace exo::cli {

class FlagSet {
 public:
  FlagSet(std::string command, std::string summary)
      : command_(std::move(command)), summary_(std::move(summary)) {}

  // Targets must outlive Parse; their current values are the defaults shown in Usage().
  void AddString(std::string name, std::string* target, std::string help, bool required = false);
  // default_text, when given, is shown instead of the target's value (a default that depends on
  // other flags).
  void AddDouble(std::string name, double* target, std::string help, std::string default_text = {});
  void AddInt(std::string name, int* target, std::string help);
  void AddBool(std::string name, bool* target, std::string help);

  // Parses args (without the program and command names). Positional arguments are errors.
  Status Parse(const std::vector<std::string>& args);
  bool help_requested() const { return help_requested_; }
  std::string Usage() const;

 private:
  struct Flag {
    std::string name;
    std::variant<std::string*, double*, int*, bool*> target;
    std::string help;
    bool required = false;
    bool seen = false;
    std::string default_text;
  };
  Flag* Find(const std::string& name);
  Status Assign(Flag& flag, const std::string& value);

  std::string command_;
  std::string summary_;
  std::vector<Flag> flags_;
  bool help_requested_ = false;
};

// "A:B" -> frames [A, B); "A:" -> from A to the end (end 0); "" -> everything.
Status ParseFrameRange(const std::string& text, size_t* first, size_t* end);

// A number as Usage() shows defaults ("0.05", "10").
std::string FormatDouble(double value);

// "fx,fy,cx,cy[,width,height]" (default size 640x480) -> pinhole intrinsics without distortion.
StatusOr<core::CameraIntrinsics> ParseIntrinsics(const std::string& text);

// `value` with `decimals` digits after the point, for reports.
std::string FormatFixed(double value, int decimals);

// An id flag: `keyword` (e.g. "latest") gives nullopt, else a positive integer; InvalidArgument
// naming --flag otherwise.
StatusOr<std::optional<int64_t>> ParseId(const std::string& flag, const std::string& text,
                                         const std::string& keyword);

}  // namespace exo::cli

#endif  // EXO_CLIENTS_CLI_FLAGS_H_
