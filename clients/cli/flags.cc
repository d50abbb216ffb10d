#include "clients/cli/flags.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <optional>
#include <sstream>

namespace exo::cli {
std::string FormatDouble(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

void FlagSet::AddString(std::string name, std::string* target, std::string help, bool required) {
  flags_.push_back({std::move(name), target, std::move(help), required, false, *target});
}
void FlagSet::AddDouble(std::string name, double* target, std::string help,
                        std::string default_text) {
  if (default_text.empty()) default_text = FormatDouble(*target);
  flags_.push_back({std::move(name), target, std::move(help), false, false, default_text});
}
void FlagSet::AddInt(std::string name, int* target, std::string help) {
  flags_.push_back(
      {std::move(name), target, std::move(help), false, false, std::to_string(*target)});
}
void FlagSet::AddBool(std::string name, bool* target, std::string help) {
  flags_.push_back({std::move(name), target, std::move(help), false, false, ""});
}

FlagSet::Flag* FlagSet::Find(const std::string& name) {
  for (Flag& flag : flags_) {
    if (flag.name == name) return &flag;
  }
  return nullptr;
}

Status FlagSet::Assign(Flag& flag, const std::string& value) {
  const std::string where = "--" + flag.name;
  if (auto* s = std::get_if<std::string*>(&flag.target)) {
    **s = value;
  } else if (auto* d = std::get_if<double*>(&flag.target)) {
    double parsed = 0;
    const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), parsed);
    if (ec != std::errc() || end != value.data() + value.size() || !std::isfinite(parsed)) {
      return InvalidArgumentError(where + " expects a number, got '" + value + "'");
    }
    **d = parsed;
  } else if (auto* i = std::get_if<int*>(&flag.target)) {
    int parsed = 0;
    const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), parsed);
    if (ec != std::errc() || end != value.data() + value.size()) {
      return InvalidArgumentError(where + " expects an integer, got '" + value + "'");
    }
    **i = parsed;
  } else if (auto* b = std::get_if<bool*>(&flag.target)) {
    if (value == "true" || value == "1") {
      **b = true;
    } else if (value == "false" || value == "0") {
      **b = false;
    } else {
      return InvalidArgumentError(where + " expects true or false, got '" + value + "'");
    }
  }
  flag.seen = true;
  return Status::Ok();
}

Status FlagSet::Parse(const std::vector<std::string>& args) {
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg == "--help" || arg == "-h") {
      help_requested_ = true;
      return Status::Ok();
    }
    if (arg.rfind("--", 0) != 0 || arg.size() == 2) {
      return InvalidArgumentError("unexpected argument '" + arg + "' (flags start with --)");
    }
    std::string name = arg.substr(2);
    std::optional<std::string> value;
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name.resize(eq);
    }
    Flag* flag = Find(name);
    if (flag == nullptr) {
      return InvalidArgumentError("unknown flag --" + name + " for '" + command_ +
                                  "' (see --help)");
    }
    if (std::holds_alternative<bool*>(flag->target) && !value) {
      value = "true";
    }
    if (!value) {
      if (i + 1 >= args.size()) return InvalidArgumentError("--" + name + " needs a value");
      value = args[++i];
    }
    EXO_RETURN_IF_ERROR(Assign(*flag, *value));
  }
  for (const Flag& flag : flags_) {
    if (flag.required && !flag.seen) {
      return InvalidArgumentError("missing required flag --" + flag.name + " for '" + command_ +
                                  "' (see --help)");
    }
  }
  return Status::Ok();
}

std::string FlagSet::Usage() const {
  std::ostringstream out;
  out << "usage: exosense " << command_ << " [flags]\n\n" << summary_ << "\n\nflags:\n";
  for (const Flag& flag : flags_) {
    std::string left = "  --" + flag.name;
    if (!std::holds_alternative<bool*>(flag.target)) left += " VALUE";
    out << left;
    out << std::string(left.size() < 30 ? 30 - left.size() : 1, ' ') << flag.help;
    if (flag.required) {
      out << " (required)";
    } else if (!flag.default_text.empty()) {
      out << " (default: " << flag.default_text << ")";
    }
    out << "\n";
  }
  out << "  --help                      show this help\n";
  return out.str();
}

Status ParseFrameRange(const std::string& text, size_t* first, size_t* end) {
  *first = 0;
  *end = 0;
  if (text.empty()) return Status::Ok();
  const size_t colon = text.find(':');
  auto number = [](const std::string& s, size_t* v) {
    if (s.empty() || s.size() > 9 || s.find_first_not_of("0123456789") != std::string::npos) {
      return false;
    }
    *v = std::stoul(s);
    return true;
  };
  if (colon == std::string::npos || !number(text.substr(0, colon), first) ||
      (colon + 1 < text.size() && !number(text.substr(colon + 1), end))) {
    return InvalidArgumentError("--frames must be A:B or A: with frame numbers, got '" + text +
                                "'");
  }
  if (*end != 0 && *end <= *first) {
    return InvalidArgumentError("--frames " + text + " is empty (B must be greater than A)");
  }
  return Status::Ok();
}

StatusOr<core::CameraIntrinsics> ParseIntrinsics(const std::string& text) {
  std::vector<double> values;
  std::stringstream in(text);
  for (std::string part; std::getline(in, part, ',');) {
    double v = 0.0;
    const auto [end, ec] = std::from_chars(part.data(), part.data() + part.size(), v);
    if (ec != std::errc() || end != part.data() + part.size() || !std::isfinite(v)) {
      return InvalidArgumentError("--intrinsics: '" + part + "' is not a number");
    }
    values.push_back(v);
  }
  if (values.size() != 4 && values.size() != 6) {
    return InvalidArgumentError("--intrinsics must be fx,fy,cx,cy or fx,fy,cx,cy,width,height");
  }
  const int width = values.size() == 6 ? static_cast<int>(values[4]) : 640;
  const int height = values.size() == 6 ? static_cast<int>(values[5]) : 480;
  core::CameraIntrinsics intrinsics =
      core::CameraIntrinsics::Pinhole(width, height, values[0], values[1], values[2], values[3]);
  EXO_RETURN_IF_ERROR(intrinsics.Validate().WithContext("--intrinsics"));
  return intrinsics;
}

StatusOr<std::optional<int64_t>> ParseId(const std::string& flag, const std::string& text,
                                         const std::string& keyword) {
  if (text == keyword) return std::optional<int64_t>();
  int64_t value = 0;  // The whole text, digits only: no sign, blank or suffix.
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size() || value <= 0) {
    return InvalidArgumentError("--" + flag + " expects a positive id or '" + keyword + "', got '" +
                                text + "'");
  }
  return std::optional<int64_t>(value);
}

std::string FormatFixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  return buffer;
}

}  // namespace exo::cli
