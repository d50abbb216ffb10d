#include "api/conversions.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/util/json_util.h>

#include <cmath>

#include "api/internal/parse_footprint.h"

namespace exo::api {
namespace {

std::string AmplificationMessage(const google::protobuf::Message& message, size_t body_bytes,
                                 size_t footprint, const char* format) {
  return format + std::string(" body for ") + message.GetTypeName() + " of " +
         std::to_string(body_bytes) + " bytes would take " +
         (footprint > (size_t{1} << 20) ? std::to_string(footprint >> 20) + " MiB"
                                        : std::to_string(footprint) + " bytes") +
         " or more parsed (empty or repeated entries?); refused before parsing";
}

}  // namespace

v1::Pose ToProto(const core::SE3& T) {
  v1::Pose pose;
  pose.set_tx(T.translation().x());
  pose.set_ty(T.translation().y());
  pose.set_tz(T.translation().z());
  pose.set_qx(T.rotation().x());
  pose.set_qy(T.rotation().y());
  pose.set_qz(T.rotation().z());
  pose.set_qw(T.rotation().w());
  return pose;
}

StatusOr<core::SE3> FromProto(const v1::Pose& pose) {
  const Eigen::Vector3d t(pose.tx(), pose.ty(), pose.tz());
  const Eigen::Quaterniond q(pose.qw(), pose.qx(), pose.qy(), pose.qz());
  if (!t.allFinite() || !q.coeffs().allFinite()) {
    return InvalidArgumentError("pose has a non-finite value");
  }
  if (q.norm() < 1e-9) return InvalidArgumentError("pose quaternion is zero");
  return core::SE3(q, t);
}

v1::CameraIntrinsics ToProto(const core::CameraIntrinsics& intrinsics) {
  v1::CameraIntrinsics out;
  out.set_model(std::string(core::CameraModelTypeName(intrinsics.model)));
  out.set_width(intrinsics.width);
  out.set_height(intrinsics.height);
  out.set_fx(intrinsics.fx);
  out.set_fy(intrinsics.fy);
  out.set_cx(intrinsics.cx);
  out.set_cy(intrinsics.cy);
  for (double d : intrinsics.distortion) out.add_distortion(d);
  return out;
}

StatusOr<core::CameraIntrinsics> FromProto(const v1::CameraIntrinsics& intrinsics) {
  core::CameraIntrinsics out;
  EXO_ASSIGN_OR_RETURN(out.model, core::ParseCameraModelType(intrinsics.model()));
  out.width = intrinsics.width();
  out.height = intrinsics.height();
  out.fx = intrinsics.fx();
  out.fy = intrinsics.fy();
  out.cx = intrinsics.cx();
  out.cy = intrinsics.cy();
  out.distortion.assign(intrinsics.distortion().begin(), intrinsics.distortion().end());
  EXO_RETURN_IF_ERROR(out.Validate());
  return out;
}

std::string ToJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string json;
  // Printing a valid in-memory message cannot fail except for programmer errors (Any types).
  (void)google::protobuf::util::MessageToJsonString(message, &json, options);
  return json;
}

Status FromJson(std::string_view json, google::protobuf::Message* message) {
  // Nesting and size are bounded before parsing: protobuf's parser recurses once per level, and
  // turns the text into the wire format, then parses that.
  const internal::JsonShape shape = internal::ScanJson(json);
  if (shape.max_depth > kMaxNesting) {
    return InvalidArgumentError("JSON for " + message->GetTypeName() + " nests deeper than " +
                                std::to_string(kMaxNesting) + " levels");
  }
  if (shape.footprint > internal::ParseBudget(json.size(), 8)) {
    return InvalidArgumentError(
        AmplificationMessage(*message, json.size(), shape.footprint, "JSON"));
  }
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(json.data(), json.size()), message, options);
  if (!status.ok()) {
    return InvalidArgumentError("invalid JSON for " + message->GetTypeName() + ": " +
                                std::string(status.message()));
  }
  return Status::Ok();
}

std::string ToBinary(const google::protobuf::Message& message) {
  return message.SerializeAsString();
}

Status FromBinary(std::string_view bytes, google::protobuf::Message* message) {
  if (bytes.size() > static_cast<size_t>(INT32_MAX)) {
    return InvalidArgumentError("protobuf body for " + message->GetTypeName() + " is too large");
  }
  const size_t budget = internal::ParseBudget(bytes.size(), 2);
  const size_t footprint = internal::ProtobufFootprint(bytes, *message->GetDescriptor(), budget);
  if (footprint > budget) {
    return InvalidArgumentError(
        AmplificationMessage(*message, bytes.size(), footprint, "protobuf"));
  }
  google::protobuf::io::CodedInputStream input(reinterpret_cast<const uint8_t*>(bytes.data()),
                                               static_cast<int>(bytes.size()));
  input.SetRecursionLimit(kMaxNesting);
  input.SetTotalBytesLimit(static_cast<int>(bytes.size()));
  if (!message->ParseFromCodedStream(&input) || !input.ConsumedEntireMessage()) {
    return InvalidArgumentError("invalid protobuf bytes for " + message->GetTypeName() +
                                " (truncated, malformed or nested deeper than " +
                                std::to_string(kMaxNesting) + " levels)");
  }
  return Status::Ok();
}

}  // namespace exo::api
