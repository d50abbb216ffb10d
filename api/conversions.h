// Conversions between core types and the wire format, and the one JSON mapping of messages.
#ifndef EXO_API_CONVERSIONS_H_
#define EXO_API_CONVERSIONS_H_

#include <string>
#include <string_view>

#include "api/exosense.pb.h"
#include "core/camera_model.h"
#include "core/se3.h"
#include "core/status.h"

namespace exo::api {

v1::Pose ToProto(const core::SE3& T);
// Fails on non-finite values or a zero quaternion; normalises the quaternion.
StatusOr<core::SE3> FromProto(const v1::Pose& pose);

v1::CameraIntrinsics ToProto(const core::CameraIntrinsics& intrinsics);
// Validates (core::CameraIntrinsics::Validate).
StatusOr<core::CameraIntrinsics> FromProto(const v1::CameraIntrinsics& intrinsics);

// Deepest message or array nesting a parsed body may have (ours nest at most 5 deep).
inline constexpr int kMaxNesting = 32;

// protobuf's JSON mapping, field names as in the .proto (not lowerCamelCase), defaults included.
std::string ToJson(const google::protobuf::Message& message);
// Unknown fields, nesting past kMaxNesting, and text that would parse to more than 8 times its
// size (plus 4 MiB; e.g. many empty objects) are errors; the message names the problem.
Status FromJson(std::string_view json, google::protobuf::Message* message);

// Binary wire format. Parsing fails with InvalidArgument on malformed or truncated bytes, on
// nesting past kMaxNesting, and, before anything is allocated, on bytes that would parse to more
// than twice their size plus 4 MiB (internal/parse_footprint.h: e.g. many empty entries).
std::string ToBinary(const google::protobuf::Message& message);
Status FromBinary(std::string_view bytes, google::protobuf::Message* message);

}  // namespace exo::api

#endif  // EXO_API_CONVERSIONS_H_
