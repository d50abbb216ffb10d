// The ONNX labeller on a tiny image encoder the test writes itself: the ONNX ModelProto is
// protobuf, hand-encoded here (no onnx Python module needed). Graph, opset 11:
//   pixel_values [1,3,H,W] -> GlobalAveragePool -> Flatten(axis 1) -> MatMul(W [3,4]) -> embeds
// W is 3 x 4 so that the embedding is (R, G, B, R+G+B) of the normalised channel means.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <opencv2/core.hpp>

#include "core/status_testing.h"
#include "pipeline/rooms/onnx_room_labeler.h"
#include "pipeline/rooms/room_classes.h"
#include "pipeline/rooms/room_labeler.h"

namespace exo::pipeline::rooms {
namespace {

// Minimal protobuf writer: varints, length-delimited fields, packed floats.
class Proto {
 public:
  Proto& Int(int field, int64_t v) {
    Tag(field, 0);
    Varint(static_cast<uint64_t>(v));
    return *this;
  }
  Proto& Bytes(int field, const std::string& bytes) {
    Tag(field, 2);
    Varint(bytes.size());
    out_ += bytes;
    return *this;
  }
  Proto& Message(int field, const Proto& m) { return Bytes(field, m.out_); }
  Proto& PackedFloats(int field, const std::vector<float>& values) {
    std::string raw(values.size() * 4, '\0');
    std::memcpy(raw.data(), values.data(), raw.size());  // Little-endian host (x86-64).
    return Bytes(field, raw);
  }
  const std::string& bytes() const { return out_; }

 private:
  void Tag(int field, int wire_type) { Varint(static_cast<uint64_t>(field << 3 | wire_type)); }
  void Varint(uint64_t v) {
    do {
      const uint8_t byte = (v & 0x7f) | (v > 0x7f ? 0x80 : 0);
      out_.push_back(static_cast<char>(byte));
      v >>= 7;
    } while (v != 0);
  }
  std::string out_;
};

// onnx.proto field numbers used below.
constexpr int kFloat = 1;  // TensorProto.DataType.FLOAT

Proto TensorValueInfo(const std::string& name, const std::vector<int64_t>& shape) {
  Proto dims;
  for (int64_t d : shape) dims.Message(1, Proto().Int(1, d));  // TensorShapeProto.dim.dim_value
  Proto tensor_type;
  tensor_type.Int(1, kFloat).Message(2, dims);                                // elem_type, shape
  return Proto().Bytes(1, name).Message(2, Proto().Message(1, tensor_type));  // name, type
}

Proto Node(const std::vector<std::string>& inputs, const std::string& output,
           const std::string& op) {
  Proto node;
  for (const std::string& in : inputs) node.Bytes(1, in);
  node.Bytes(2, output).Bytes(3, op + "_0").Bytes(4, op);
  return node;
}

// W is 3 x dim, row-major.
std::string TinyEncoderOnnx(int width, int height, int dim, const std::vector<float>& W) {
  Proto weights;
  weights.Int(1, 3).Int(1, dim).Int(2, kFloat).PackedFloats(4, W).Bytes(8, "W");
  Proto flatten = Node({"pooled"}, "flat", "Flatten");
  flatten.Message(5, Proto().Bytes(1, "axis").Int(3, 1).Int(20, 2));  // AttributeProto INT
  Proto graph;
  graph.Message(1, Node({"pixel_values"}, "pooled", "GlobalAveragePool"))
      .Message(1, flatten)
      .Message(1, Node({"flat", "W"}, "embeds", "MatMul"))
      .Bytes(2, "tiny-encoder")
      .Message(5, weights)
      .Message(11, TensorValueInfo("pixel_values", {1, 3, height, width}))
      .Message(12, TensorValueInfo("embeds", {1, dim}));
  Proto model;
  model
      .Int(1, 7)                        // ir_version
      .Bytes(2, "exosense-test")        // producer_name
      .Message(7, graph)                // graph
      .Message(8, Proto().Int(2, 11));  // opset_import { version: 11 }
  return model.bytes();
}

const std::vector<float> kW = {1, 0, 0, 1,   // R
                               0, 1, 0, 1,   // G
                               0, 0, 1, 1};  // B

RoomClasses Classes(int dim) {
  RoomClasses c;
  c.input.width = 32;
  c.input.height = 32;
  c.input.mean = {0, 0, 0};
  c.input.std = {1, 1, 1};
  auto unit = [](std::vector<float> v) {
    double n = 0;
    for (float x : v) n += x * x;
    for (float& x : v) x = static_cast<float>(x / std::sqrt(n));
    return v;
  };
  c.labels = {"kitchen", "bedroom", "bathroom", "office"};
  if (dim == 4) {
    c.embeddings = {unit({1, 0, 0, 1}), unit({0, 1, 0, 1}), unit({0, 0, 1, 1}), unit({1, 1, 1, 3})};
  } else {
    c.embeddings = {unit({1, 0, 0}), unit({0, 1, 0}), unit({0, 0, 1}), unit({1, 1, 1})};
  }
  return c;
}

class OnnxRoomLabelerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("exo_onnx_rooms_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
    model_ = Write("tiny.onnx", TinyEncoderOnnx(32, 32, 4, kW));
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Write(const std::string& name, const std::string& bytes) {
    const std::string path = (dir_ / name).string();
    std::ofstream(path, std::ios::binary) << bytes;
    return path;
  }
  std::filesystem::path dir_;
  std::string model_;
};

TEST_F(OnnxRoomLabelerTest, OpenCvRunsTheHandWrittenModelAndTheLabelFollowsTheColour) {
  auto labeler = CreateOnnxRoomLabeler({.model_path = model_}, Classes(4));
  EXO_ASSERT_OK(labeler);
  const cv::Mat red(48, 64, CV_8UC3, cv::Scalar(0, 0, 255));  // BGR
  auto result = (*labeler)->LabelImage(red);
  EXO_ASSERT_OK(result);
  ASSERT_EQ(result->embedding.size(), 4u);
  EXPECT_NEAR(result->embedding[0], 1.0, 1e-4);  // R first: the tensor is RGB.
  EXPECT_NEAR(result->embedding[1], 0.0, 1e-4);
  EXPECT_NEAR(result->embedding[2], 0.0, 1e-4);
  EXPECT_NEAR(result->embedding[3], 1.0, 1e-4);
  ASSERT_EQ(result->labels.size(), 4u);
  EXPECT_EQ(result->labels[0].label, "kitchen");
  EXPECT_GT(result->labels[0].score, 0.99f);
  double sum = 0;
  for (size_t i = 0; i < result->labels.size(); ++i) {
    sum += result->labels[i].score;
    if (i > 0) {
      EXPECT_GE(result->labels[i - 1].score, result->labels[i].score);
    }
  }
  EXPECT_NEAR(sum, 1.0, 1e-5);
}

TEST_F(OnnxRoomLabelerTest, MixedImageGetsTheSoftmaxOfCosinesTimes100) {
  auto labeler = CreateOnnxRoomLabeler({.model_path = model_}, Classes(4));
  EXO_ASSERT_OK(labeler);
  cv::Mat image(40, 40, CV_8UC3, cv::Scalar(255, 255, 255));  // White: (1, 1, 1, 3).
  auto result = (*labeler)->LabelImage(image);
  EXO_ASSERT_OK(result);
  // cos with office (1,1,1,3)/sqrt(12) is 1; with the others (1+3)/(sqrt(12)*sqrt(2)) = 0.8165.
  const double other = std::exp(100.0 * (4.0 / std::sqrt(24.0) - 1.0));
  EXPECT_EQ(result->labels[0].label, "office");
  EXPECT_NEAR(result->labels[0].score, 1.0 / (1.0 + 3.0 * other), 1e-4);
  EXPECT_NEAR(result->labels[1].score, other / (1.0 + 3.0 * other), 1e-6);
}

TEST_F(OnnxRoomLabelerTest, DeviceEmbeddingIsUsedWithoutAnImage) {
  auto labeler = CreateOnnxRoomLabeler({.model_path = model_}, Classes(4));
  EXO_ASSERT_OK(labeler);
  auto result = (*labeler)->Label(cv::Mat(), {0.0f, 0.0f, 2.0f, 2.0f});
  EXO_ASSERT_OK(result);
  EXPECT_EQ(result->labels[0].label, "bathroom");
  EXPECT_FALSE((*labeler)->Label(cv::Mat(), {1.0f, 2.0f}).ok());  // Wrong size.
}

TEST_F(OnnxRoomLabelerTest, BadInputsAreErrorsNotCrashes) {
  auto labeler = CreateOnnxRoomLabeler({.model_path = model_}, Classes(4));
  EXO_ASSERT_OK(labeler);
  EXPECT_EQ((*labeler)->LabelImage(cv::Mat()).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*labeler)->LabelImage(cv::Mat(8, 8, CV_8UC1, cv::Scalar(3))).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ((*labeler)->LabelImage(cv::Mat(8, 8, CV_32FC3)).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(OnnxRoomLabelerTest, ModelFilesThatCannotWorkAreRefusedWithTheirName) {
  auto missing = CreateOnnxRoomLabeler({.model_path = (dir_ / "none.onnx").string()}, Classes(4));
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);

  const std::string garbage = Write("garbage.onnx", "this is not a protobuf \x01\x02\xff");
  auto bad = CreateOnnxRoomLabeler({.model_path = garbage}, Classes(4));
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("garbage.onnx"), std::string::npos)
      << bad.status().ToString();

  const std::string full = TinyEncoderOnnx(32, 32, 4, kW);
  auto truncated = CreateOnnxRoomLabeler(
      {.model_path = Write("truncated.onnx", full.substr(0, full.size() / 2))}, Classes(4));
  EXPECT_FALSE(truncated.ok());

  // The encoder outputs 4 values, the text embeddings have 3.
  auto mismatch = CreateOnnxRoomLabeler({.model_path = model_}, Classes(3));
  ASSERT_FALSE(mismatch.ok());
  EXPECT_NE(mismatch.status().message().find("outputs 4 values"), std::string::npos)
      << mismatch.status().ToString();
  EXPECT_EQ(CreateOnnxRoomLabeler({}, Classes(4)).status().code(), StatusCode::kInvalidArgument);
}

TEST(EncoderBlobTest, CropsTheCentreAndNormalisesPerChannel) {
  EncoderInput input;
  input.width = 4;
  input.height = 4;
  input.mean = {0.5f, 0.25f, 0.0f};
  input.std = {0.5f, 0.25f, 1.0f};
  // 8 x 4: left and right quarters black, the centre mid-grey-blue; the crop keeps the centre.
  cv::Mat image(4, 8, CV_8UC3, cv::Scalar(0, 0, 0));
  image(cv::Rect(2, 0, 4, 4)).setTo(cv::Scalar(255, 51, 0));  // B=255 G=51 R=0
  auto blob = EncoderBlob(image, input);
  EXO_ASSERT_OK(blob);
  ASSERT_EQ(blob->dims, 4);
  EXPECT_EQ(blob->size[1], 3);
  const float* p = blob->ptr<float>();
  EXPECT_NEAR(p[0 * 16 + 5], (0.0 - 0.5) / 0.5, 1e-5);           // R plane
  EXPECT_NEAR(p[1 * 16 + 5], (51 / 255.0 - 0.25) / 0.25, 1e-5);  // G plane
  EXPECT_NEAR(p[2 * 16 + 5], 1.0, 1e-5);                         // B plane
}

TEST(DeviceEmbeddingLabelerTest, LabelsKeyframesFromTheirStoredEmbedding) {
  auto labeler = CreateDeviceEmbeddingLabeler(Classes(3));
  EXO_ASSERT_OK(labeler);
  core::KeyframeData kf;
  kf.seq = 12;
  EXPECT_EQ(LabelKeyframe(**labeler, cv::Mat(), &kf).code(), StatusCode::kFailedPrecondition);
  kf.room_embedding = {0.1f, 0.9f, 0.0f};
  EXO_ASSERT_OK(LabelKeyframe(**labeler, cv::Mat(), &kf));
  EXPECT_EQ(TopLabel(kf.room_labels), "bedroom");
  kf.room_embedding = {0.1f, 0.9f, 0.0f, 1.0f};
  const Status wrong = LabelKeyframe(**labeler, cv::Mat(), &kf);
  EXPECT_EQ(wrong.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(wrong.message().find("keyframe 12"), std::string::npos) << wrong.ToString();
}

}  // namespace
}  // namespace exo::pipeline::rooms
