// What parsing a body would allocate, found before parsing it. protobuf allocates a whole message
// for every two bytes of an empty repeated entry ("\x0a\x00"), and a JSON "{}," likewise: 16 MiB
// of such entries grew the server by ~1.3 GB before any count could be checked. Internal to api/.
#ifndef EXO_API_INTERNAL_PARSE_FOOTPRINT_H_
#define EXO_API_INTERNAL_PARSE_FOOTPRINT_H_

#include <cstddef>
#include <string_view>

#include <google/protobuf/descriptor.h>

namespace exo::api::internal {

// The bytes parsing `wire` as `type` allocates, about: each sub-message its empty size and a slot,
// each string or bytes its length and a string, each packed or repeated scalar its value, each
// unknown field its record. Walks the wire format with the descriptors, allocating nothing; stops
// (returning a value past `budget`) as soon as the total passes `budget`. Malformed bytes end the
// walk early: the parser itself refuses them.
size_t ProtobufFootprint(std::string_view wire, const google::protobuf::Descriptor& type,
                         size_t budget);

// The same for protobuf's JSON mapping, from the text's shape alone (one pass): each object a
// message of at most kJsonObjectBytes, each string a string, each other value a scalar; and the
// deepest nesting of objects and arrays (the parser recurses once per level).
inline constexpr size_t kJsonObjectBytes = 512;
struct JsonShape {
  size_t footprint = 0;
  int max_depth = 0;
};
JsonShape ScanJson(std::string_view json);

// What a body of `body_bytes` may take parsed: real content (images, IMU, grids) parses to about
// its size, so twice that and 4 MiB leave room for legitimate shapes and none for amplification.
inline size_t ParseBudget(size_t body_bytes, size_t ratio) {
  return ratio * body_bytes + (size_t{4} << 20);
}

}  // namespace exo::api::internal

#endif  // EXO_API_INTERNAL_PARSE_FOOTPRINT_H_
