#include "api/conversions.h"
#include "api/internal/parse_footprint.h"
#include "core/status_testing.h"

#include <cmath>

#include <gtest/gtest.h>

namespace exo::api {
namespace {

TEST(ConversionsTest, PoseRoundTrip) {
  const core::SE3 T(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized())),
      Eigen::Vector3d(1.5, -2.0, 0.25));
  auto back = FromProto(ToProto(T));
  EXO_ASSERT_OK(back);
  EXPECT_TRUE(back->IsApprox(T, 1e-12));
}

TEST(ConversionsTest, BadPoseIsRejected) {
  v1::Pose pose;  // All zero: zero quaternion.
  EXPECT_EQ(FromProto(pose).status().code(), StatusCode::kInvalidArgument);
  pose.set_qw(1.0);
  pose.set_tx(std::nan(""));
  EXPECT_EQ(FromProto(pose).status().code(), StatusCode::kInvalidArgument);
}

TEST(ConversionsTest, IntrinsicsRoundTripAndValidation) {
  core::CameraIntrinsics c =
      core::CameraIntrinsics::Pinhole(752, 480, 458.654, 457.296, 367.215, 248.375);
  c.distortion = {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05};
  auto back = FromProto(ToProto(c));
  EXO_ASSERT_OK(back);
  EXPECT_EQ(back->width, 752);
  EXPECT_EQ(back->distortion, c.distortion);
  v1::CameraIntrinsics bad = ToProto(c);
  bad.set_fx(-1);
  EXPECT_EQ(FromProto(bad).status().code(), StatusCode::kInvalidArgument);
  bad = ToProto(c);
  bad.set_model("orthographic");
  EXPECT_FALSE(FromProto(bad).ok());
}

TEST(ConversionsTest, JsonUsesProtoFieldNamesAndRejectsUnknownFields) {
  v1::MapSummary summary;
  summary.set_id(7);
  summary.set_name("home");
  summary.set_keyframe_count(0);
  const std::string json = ToJson(summary);
  EXPECT_NE(json.find("\"keyframe_count\":0"), std::string::npos) << json;
  EXPECT_NE(json.find("\"id\":\"7\""), std::string::npos) << json;  // int64 as string (proto3 JSON)
  v1::MapSummary parsed;
  EXO_ASSERT_OK(FromJson(json, &parsed));
  EXPECT_EQ(parsed.name(), "home");
  const Status unknown = FromJson(R"({"id": 1, "bogus": 2})", &parsed);
  EXPECT_EQ(unknown.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.message().find("bogus"), std::string::npos) << unknown.message();
  EXPECT_FALSE(FromJson("{not json", &parsed).ok());
}

TEST(ConversionsTest, BinaryRoundTripAndGarbage) {
  v1::MapList list;
  list.add_maps()->set_name("a");
  list.add_maps()->set_name("b");
  v1::MapList parsed;
  EXO_ASSERT_OK(FromBinary(ToBinary(list), &parsed));
  ASSERT_EQ(parsed.maps_size(), 2);
  EXPECT_EQ(parsed.maps(1).name(), "b");
  EXPECT_FALSE(FromBinary(std::string("\xff\xff\xff\xff\xff", 5), &parsed).ok());
}

// Many empty repeated entries: two wire bytes each, a whole message each when parsed.
TEST(ConversionsTest, AmplifyingBodiesAreRefusedBeforeParsing) {
  std::string empty_keyframes;
  for (int i = 0; i < (1 << 19); ++i) empty_keyframes += std::string("\x0a\x00", 2);
  v1::SessionChunk chunk;
  Status status = FromBinary(empty_keyframes, &chunk);
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("would take"), std::string::npos) << status.ToString();
  EXPECT_EQ(chunk.keyframes_size(), 0);  // Nothing parsed.

  // One level down: empty room labels inside one keyframe.
  std::string labels;
  for (int i = 0; i < (1 << 19); ++i) labels += std::string("\x62\x00", 2);  // Field 12.
  std::string one_keyframe = "\x0a";
  for (size_t n = labels.size();; n >>= 7) {  // The length as a varint.
    one_keyframe += static_cast<char>(n < 0x80 ? n : (n & 0x7f) | 0x80);
    if (n < 0x80) break;
  }
  one_keyframe += labels;
  EXPECT_NE(FromBinary(one_keyframe, &chunk).message().find("would take"), std::string::npos);

  // Unknown fields cost a record each too.
  std::string unknown;
  for (int i = 0; i < (1 << 19); ++i) unknown += std::string("\xf8\x01\x00", 3);  // Field 31.
  EXPECT_NE(FromBinary(unknown, &chunk).message().find("would take"), std::string::npos);

  std::string json = R"({"keyframes":[)";
  for (int i = 0; i < (1 << 18); ++i) json += i == 0 ? "{}" : ",{}";
  json += "]}";
  status = FromJson(json, &chunk);
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("would take"), std::string::npos) << status.ToString();
}

// The walk's estimate is close to what parsing really takes, for content as uploads carry it.
TEST(ConversionsTest, FootprintOfARealChunkIsNearWhatParsingTakes) {
  v1::SessionChunk chunk;
  for (int k = 0; k < 10; ++k) {
    v1::KeyframeUpload* kf = chunk.add_keyframes();
    kf->set_seq(k);
    *kf->mutable_t_world_body() = ToProto(core::SE3());
    kf->mutable_color()->set_codec("jpeg");
    kf->mutable_color()->set_data(std::string(60000, 'j'));
    kf->mutable_depth()->set_data(std::string(90000, 'd'));
    kf->mutable_features()->set_data(std::string(30000, 'f'));
    for (int i = 0; i < 64; ++i) kf->add_room_embedding(0.5f);
    v1::LabelScore* label = kf->add_room_labels();
    label->set_label("kitchen");
    label->set_score(0.9f);
  }
  for (int i = 0; i < 2000; ++i) chunk.add_imu()->set_timestamp_s(i * 0.005);
  v1::GridLayer* layer = chunk.add_submaps()->mutable_grid()->add_layers();
  layer->set_name("elevation");
  for (int i = 0; i < 40000; ++i) layer->add_values(1.0f);
  const std::string wire = ToBinary(chunk);
  v1::SessionChunk parsed;
  EXO_ASSERT_OK(FromBinary(wire, &parsed));
  const size_t actual = parsed.SpaceUsedLong();
  const size_t estimate =
      internal::ProtobufFootprint(wire, *v1::SessionChunk::descriptor(), size_t{1} << 40);
  EXPECT_GT(estimate, actual / 2) << "estimate " << estimate << " actual " << actual;
  EXPECT_LT(estimate, actual * 2) << "estimate " << estimate << " actual " << actual;
  EXPECT_LT(actual, 2 * wire.size());  // Real content is not amplified.

  // Submaps only: packed floats parse to their wire size.
  v1::SessionChunk grids;
  for (int k = 0; k < 10; ++k) {
    v1::SubmapUpload* submap = grids.add_submaps();
    for (const char* name : {"elevation", "variance", "height_bound"}) {
      v1::GridLayer* grid_layer = submap->mutable_grid()->add_layers();
      grid_layer->set_name(name);
      for (int i = 0; i < 40000; ++i) grid_layer->add_values(0.25f);
    }
  }
  const std::string grid_wire = ToBinary(grids);
  EXO_ASSERT_OK(FromBinary(grid_wire, &parsed));
  const size_t grid_actual = parsed.SpaceUsedLong();
  const size_t grid_estimate =
      internal::ProtobufFootprint(grid_wire, *v1::SessionChunk::descriptor(), size_t{1} << 40);
  EXPECT_GT(grid_estimate, grid_actual / 2) << grid_estimate << " vs " << grid_actual;
  EXPECT_LT(grid_estimate, grid_actual * 2) << grid_estimate << " vs " << grid_actual;
}

}  // namespace
}  // namespace exo::api
