// POST /v1/maps/{id}/relocalise: "where am I?" from one RGB-D frame, against the map version the
// request names (default: latest), with the version's index kept warm in the RelocaliserCache.
#include <chrono>
#include <memory>

#include <opencv2/imgcodecs.hpp>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "core/image_header.h"
#include "pipeline/place/relocaliser.h"
#include "server/metrics.h"
#include "server/relocaliser_cache.h"
// Last (see http.h).
#include "server/internal/routes.h"

namespace exo::server::internal {
namespace {

constexpr int kMaxImageSide = 4096;

// Checks an image's header against the size the request declares, before any decoding: the
// colour image is width x height; the depth image that, or half or a quarter of it (the
// relocaliser reads depth only around the features, and a device can send a quarter of the bytes).
Status CheckImage(const std::string& bytes, std::string_view what, int width, int height,
                  bool depth) {
  EXO_ASSIGN_OR_RETURN(core::ImageHeader header, core::ReadImageHeader(bytes, what));
  if (header.width > kMaxImageSide || header.height > kMaxImageSide) {
    return InvalidArgumentError(std::string(what) + " is " + std::to_string(header.width) + " x " +
                                std::to_string(header.height) + ", larger than " +
                                std::to_string(kMaxImageSide) + " pixels a side");
  }
  bool size_ok = header.width == width && header.height == height;
  for (int factor : {2, 4}) {
    size_ok |= depth && header.width * factor == width && header.height * factor == height;
  }
  if (!size_ok) {
    return InvalidArgumentError(std::string(what) + " is " + std::to_string(header.width) + " x " +
                                std::to_string(header.height) + " but the intrinsics say " +
                                std::to_string(width) + " x " + std::to_string(height) +
                                (depth ? " (depth may also be 1/2 or 1/4 of that)" : ""));
  }
  if (depth && (header.format != "png" || header.bit_depth != 16 || header.channels != 1)) {
    return InvalidArgumentError(std::string(what) + " must be a 16-bit single-channel PNG");
  }
  return Status::Ok();
}

Status Relocalise(RelocaliserCache* cache, RequestMetrics* metrics, WorkLimit* limit,
                  const httplib::Request& req, httplib::Response& res) {
  const auto t0 = std::chrono::steady_clock::now();
  api::v1::RelocaliseRequest request;
  EXO_RETURN_IF_ERROR(ParseBody(req, &request));
  EXO_ASSIGN_OR_RETURN(int64_t map_id, ParseId(req.matches[1], "map id"));
  EXO_ASSIGN_OR_RETURN(core::CameraIntrinsics intrinsics, api::FromProto(request.intrinsics()));
  const int width = intrinsics.width, height = intrinsics.height;
  EXO_RETURN_IF_ERROR(CheckImage(request.color(), "color", width, height, false));
  const bool has_depth = !request.depth().empty();
  if (has_depth) EXO_RETURN_IF_ERROR(CheckImage(request.depth(), "depth", width, height, true));
  if (has_depth && !(request.depth_scale_m() > 0.0 && request.depth_scale_m() < 1.0)) {
    return InvalidArgumentError("depth_scale_m must be in (0, 1) metres per unit");
  }
  core::SE3 T_body_camera;
  if (request.has_t_body_camera()) {
    EXO_ASSIGN_OR_RETURN(T_body_camera, api::FromProto(request.t_body_camera()));
  }
  std::optional<core::SE3> prior;
  if (request.has_prior_t_world_body()) {
    EXO_ASSIGN_OR_RETURN(core::SE3 T_world_body, api::FromProto(request.prior_t_world_body()));
    prior = T_world_body * T_body_camera;
  }
  if (!std::isfinite(request.prior_radius_m()) || request.prior_radius_m() < 0.0) {
    return InvalidArgumentError("prior_radius_m must be a finite number >= 0");
  }
  if (request.version_id() < 0) return InvalidArgumentError("version_id must be >= 0");
  const std::optional<int64_t> version =
      request.version_id() == 0 ? std::nullopt : std::optional<int64_t>(request.version_id());
  EXO_ASSIGN_OR_RETURN(std::shared_ptr<const RelocalisationIndex> index,
                       cache->Get(map_id, version));

  const auto t_wait = std::chrono::steady_clock::now();
  const WorkSlot slot(limit);  // Decoding and localising are the CPU-bound part.
  const auto t_decode = std::chrono::steady_clock::now();
  const cv::Mat color = cv::imdecode(
      cv::Mat(1, static_cast<int>(request.color().size()), CV_8U,
              const_cast<char*>(request.color().data())),
      cv::IMREAD_GRAYSCALE);  // All the relocaliser looks at; 1 ms less than decoding colour.
  if (color.empty()) return InvalidArgumentError("color: the image does not decode");
  const auto t_colour = std::chrono::steady_clock::now();
  double depth_ms = 0.0;
  pipeline::place::RelocalisationQuery query;
  query.color = &color;
  if (has_depth) {  // Decoded on another core while the colour image's features are detected.
    query.decode_depth = [&request, &depth_ms]() -> StatusOr<cv::Mat> {
      const auto t = std::chrono::steady_clock::now();
      cv::Mat depth = cv::imdecode(cv::Mat(1, static_cast<int>(request.depth().size()), CV_8U,
                                           const_cast<char*>(request.depth().data())),
                                   cv::IMREAD_UNCHANGED);
      depth_ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
      if (depth.empty() || depth.type() != CV_16UC1) {
        return InvalidArgumentError("depth: the image does not decode as 16-bit");
      }
      return depth;
    };
  }
  query.depth_scale_m = has_depth ? request.depth_scale_m() : 1e-3;
  query.intrinsics = intrinsics;
  query.prior_T_world_camera = prior;
  EXO_ASSIGN_OR_RETURN(pipeline::place::RelocalisationResult result,
                       index->relocaliser->Localise(query));
  const auto t_done = std::chrono::steady_clock::now();
  api::v1::RelocaliseResult out;
  out.set_version_id(index->version_id);
  out.set_localised(result.localised);
  out.set_reason(result.reason);
  if (result.localised) {
    *out.mutable_t_world_body() = api::ToProto(result.T_world_camera * T_body_camera.Inverse());
    auto it = index->keyframe_ids.find(result.keyframe);
    out.set_keyframe_id(it == index->keyframe_ids.end() ? 0 : it->second);
    out.set_inliers(result.inliers);
  }
  auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  out.set_elapsed_ms(ms(t0, std::chrono::steady_clock::now()));
  out.set_wait_ms(ms(t_wait, t_decode));
  // Decoding's CPU time (the depth's overlaps localising), and the rest.
  out.set_decode_ms(ms(t_decode, t_colour) + depth_ms);
  out.set_localise_ms(ms(t_colour, t_done));
  metrics->RecordRelocalisation(result.localised ? "localised" : "not_localised");
  Reply(req, res, out);
  return Status::Ok();
}

}  // namespace

void AddRelocaliseRoutes(Router& router, RelocaliserCache* cache, RequestMetrics* metrics,
                         WorkLimit* limit) {
  router.Add("POST", R"(/v1/maps/([^/]+)/relocalise)", Action::kRelocalise, Object::kMap,
             [cache, metrics, limit](const httplib::Request& req, httplib::Response& res) {
               Status status = Relocalise(cache, metrics, limit, req, res);
               if (!status.ok()) metrics->RecordRelocalisation("rejected");
               return status;
             });
}

}  // namespace exo::server::internal
