#include "api/internal/parse_footprint.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/message.h>
#include <google/protobuf/wire_format_lite.h>

#include <algorithm>
#include <map>

#include "api/conversions.h"

namespace exo::api::internal {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::internal::WireFormatLite;
using google::protobuf::io::CodedInputStream;

constexpr size_t kSlotBytes = sizeof(void*);  // A repeated field's pointer to its element.
constexpr size_t kStringBytes = sizeof(std::string);
constexpr size_t kUnknownFieldBytes = 48;  // An UnknownField record and its share of a set.

// The values of a packed repeated scalar field of `length` wire bytes: fixed-size values take
// their wire size; a varint takes at least one wire byte and is stored in 4 or 8.
size_t PackedBytes(const FieldDescriptor& field, size_t length) {
  switch (field.type()) {
    case FieldDescriptor::TYPE_FLOAT:
    case FieldDescriptor::TYPE_DOUBLE:
    case FieldDescriptor::TYPE_FIXED32:
    case FieldDescriptor::TYPE_FIXED64:
    case FieldDescriptor::TYPE_SFIXED32:
    case FieldDescriptor::TYPE_SFIXED64:
      return length;
    case FieldDescriptor::TYPE_INT64:
    case FieldDescriptor::TYPE_UINT64:
    case FieldDescriptor::TYPE_SINT64:
      return 8 * length;
    default:  // int32, uint32, sint32, enum, bool.
      return 4 * length;
  }
}

class Walker {
 public:
  explicit Walker(size_t budget) : budget_(budget) {}

  // Walks the fields until the stream's limit or end (or a group's end when in_group); false once
  // past the budget or on malformed bytes (the total then stands as it is).
  bool Walk(CodedInputStream* in, const Descriptor* type, int depth, bool in_group) {
    if (depth > kMaxNesting) return false;
    while (true) {
      const uint32_t tag = in->ReadTag();
      if (tag == 0) return true;
      const int number = WireFormatLite::GetTagFieldNumber(tag);
      const FieldDescriptor* field = type == nullptr ? nullptr : type->FindFieldByNumber(number);
      const size_t slot = field != nullptr && field->is_repeated() ? kSlotBytes : 0;
      switch (WireFormatLite::GetTagWireType(tag)) {
        case WireFormatLite::WIRETYPE_VARINT: {
          uint64_t value = 0;
          if (!in->ReadVarint64(&value)) return false;
          if (!Add(field == nullptr ? kUnknownFieldBytes : slot + 8)) return false;
          break;
        }
        case WireFormatLite::WIRETYPE_FIXED64:
          if (!in->Skip(8) || !Add(field == nullptr ? kUnknownFieldBytes : slot + 8)) return false;
          break;
        case WireFormatLite::WIRETYPE_FIXED32:
          if (!in->Skip(4) || !Add(field == nullptr ? kUnknownFieldBytes : slot + 4)) return false;
          break;
        case WireFormatLite::WIRETYPE_LENGTH_DELIMITED: {
          uint32_t length = 0;
          if (!in->ReadVarint32(&length)) return false;
          if (field != nullptr && field->type() == FieldDescriptor::TYPE_MESSAGE) {
            if (!Add(slot + EmptySize(field->message_type()))) return false;
            const CodedInputStream::Limit limit = in->PushLimit(static_cast<int>(length));
            if (!Walk(in, field->message_type(), depth + 1, false)) return false;
            if (in->BytesUntilLimit() != 0) return false;  // Malformed inside.
            in->PopLimit(limit);
            break;
          }
          // Strings and bytes: a string each; packed scalars: their values; unknown: a record
          // and its bytes.
          const bool text = field != nullptr && (field->type() == FieldDescriptor::TYPE_STRING ||
                                                 field->type() == FieldDescriptor::TYPE_BYTES);
          const size_t bytes = field == nullptr ? kUnknownFieldBytes + length
                               : text           ? slot + kStringBytes + length
                                                : PackedBytes(*field, length);
          if (!Add(bytes) || !in->Skip(static_cast<int>(length))) return false;
          break;
        }
        case WireFormatLite::WIRETYPE_START_GROUP:
          // No field of ours is a group: an unknown group, kept as a nested unknown field set.
          if (!Add(kUnknownFieldBytes) || !Walk(in, nullptr, depth + 1, true)) return false;
          if (!in->LastTagWas(
                  WireFormatLite::MakeTag(number, WireFormatLite::WIRETYPE_END_GROUP))) {
            return false;
          }
          break;
        case WireFormatLite::WIRETYPE_END_GROUP:
          return in_group;
        default:
          return false;
      }
    }
  }

  size_t total() const { return total_; }

 private:
  bool Add(size_t bytes) {
    total_ += bytes;
    return total_ <= budget_;
  }

  size_t EmptySize(const Descriptor* type) {
    auto [it, inserted] = empty_.try_emplace(type, 0);
    if (inserted) {
      const google::protobuf::Message* prototype =
          google::protobuf::MessageFactory::generated_factory()->GetPrototype(type);
      it->second = prototype == nullptr ? 256 : prototype->SpaceUsedLong();
    }
    return it->second;
  }

  const size_t budget_;
  size_t total_ = 0;
  std::map<const Descriptor*, size_t> empty_;
};

}  // namespace

size_t ProtobufFootprint(std::string_view wire, const Descriptor& type, size_t budget) {
  if (wire.size() > static_cast<size_t>(INT32_MAX)) return budget + 1;
  CodedInputStream in(reinterpret_cast<const uint8_t*>(wire.data()), static_cast<int>(wire.size()));
  Walker walker(budget);
  walker.Walk(&in, &type, 0, false);
  return walker.total();
}

JsonShape ScanJson(std::string_view json) {
  size_t objects = 0, strings = 0, values = 0;
  int depth = 0;
  JsonShape shape;
  bool in_string = false;
  for (size_t i = 0; i < json.size(); ++i) {
    const char c = json[i];
    if (in_string) {
      if (c == '\\') {
        ++i;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
      ++strings;
    } else if (c == '{' || c == '[') {
      ++(c == '{' ? objects : values);
      shape.max_depth = std::max(shape.max_depth, ++depth);
    } else if (c == '}' || c == ']') {
      --depth;
    } else if (c == ',') {
      ++values;
    }
  }
  shape.footprint =
      objects * kJsonObjectBytes + strings * (kSlotBytes + kStringBytes) + values * 8 + json.size();
  return shape;
}

}  // namespace exo::api::internal
