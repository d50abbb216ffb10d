#include "pipeline/rooms/clinician_labels.h"

#include <map>
#include <sstream>

namespace exo::pipeline::rooms {
namespace {

Status CheckLabel(const LabelOverride& o) {
  if (o.label.empty() || o.label.size() > 64) {
    return InvalidArgumentError("label override for keyframe " + std::to_string(o.seq) +
                                ": label must be 1-64 characters");
  }
  for (char c : o.label) {
    if (static_cast<unsigned char>(c) < 0x21 || c == 0x7f) {
      return InvalidArgumentError("label override for keyframe " + std::to_string(o.seq) +
                                  ": label must be printable without spaces");
    }
  }
  return Status::Ok();
}

}  // namespace

StatusOr<size_t> ApplyLabelOverrides(const std::vector<LabelOverride>& overrides,
                                     std::vector<core::KeyframeData>* keyframes) {
  std::map<int32_t, size_t> index_of_seq;
  for (size_t i = 0; i < keyframes->size(); ++i) index_of_seq[(*keyframes)[i].seq] = i;
  std::map<size_t, const std::string*> changes;
  for (const LabelOverride& o : overrides) {
    EXO_RETURN_IF_ERROR(CheckLabel(o));
    auto it = index_of_seq.find(o.seq);
    if (it == index_of_seq.end()) {
      return NotFoundError("label override names keyframe " + std::to_string(o.seq) +
                           ", which is not among the " + std::to_string(keyframes->size()) +
                           " keyframes");
    }
    changes[it->second] = &o.label;
  }
  for (const auto& [index, label] : changes) (*keyframes)[index].room_labels = {{*label, 1.0f}};
  return changes.size();
}

StatusOr<size_t> ApplyLabelOverrides(const std::vector<LabelOverride>& overrides,
                                     std::vector<std::vector<core::LabelScore>>* labels) {
  std::map<size_t, const std::string*> changes;
  for (const LabelOverride& o : overrides) {
    EXO_RETURN_IF_ERROR(CheckLabel(o));
    if (o.seq < 0 || static_cast<size_t>(o.seq) >= labels->size()) {
      return NotFoundError("label override names keyframe " + std::to_string(o.seq) +
                           ", outside 0.." + std::to_string(labels->size()));
    }
    changes[static_cast<size_t>(o.seq)] = &o.label;
  }
  for (const auto& [index, label] : changes) (*labels)[index] = {{*label, 1.0f}};
  return changes.size();
}

StatusOr<std::vector<LabelOverride>> ParseLabelOverrides(const std::string& text,
                                                         const std::string& source) {
  std::vector<LabelOverride> out;
  std::istringstream in(text);
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    LabelOverride o;
    std::string extra;
    if (!(fields >> o.seq >> o.label) || (fields >> extra)) {
      return InvalidArgumentError(source + ":" + std::to_string(number) + ": expected 'seq label'");
    }
    EXO_RETURN_IF_ERROR(CheckLabel(o).WithContext(source + ":" + std::to_string(number)));
    out.push_back(std::move(o));
  }
  return out;
}

}  // namespace exo::pipeline::rooms
