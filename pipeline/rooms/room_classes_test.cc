// Class file parsing, embedding scoring and clinician overrides.
#include <gtest/gtest.h>

#include <cmath>

#include "core/status_testing.h"
#include "pipeline/rooms/clinician_labels.h"
#include "pipeline/rooms/room_classes.h"

namespace exo::pipeline::rooms {
namespace {

constexpr char kFile[] = R"({"format": "exosense-room-classes", "version": 1, "logit_scale": 10,
  "classes": [{"label": "kitchen", "embedding": [3, 4]},
              {"label": "office", "embedding": [0, 2]}],
  "input": {"width": 64, "height": 48, "mean": [0.5, 0.5, 0.5], "std": [0.2, 0.2, 0.2],
            "rgb": false, "crop": false}})";

TEST(RoomClassesTest, ParsesNormalisesAndRoundTrips) {
  auto classes = ParseRoomClassesJson(kFile, "classes.json");
  EXO_ASSERT_OK(classes);
  EXPECT_EQ(classes->labels, (std::vector<std::string>{"kitchen", "office"}));
  EXPECT_FLOAT_EQ(classes->embeddings[0][0], 0.6f);
  EXPECT_FLOAT_EQ(classes->embeddings[1][1], 1.0f);
  EXPECT_EQ(classes->input.width, 64);
  EXPECT_FALSE(classes->input.rgb);
  EXPECT_FLOAT_EQ(classes->logit_scale, 10.0f);
  auto again = ParseRoomClassesJson(RoomClassesToJson(*classes), "again");
  EXO_ASSERT_OK(again);
  EXPECT_EQ(again->labels, classes->labels);
  EXPECT_EQ(again->input.height, 48);
}

TEST(RoomClassesTest, ScoresAreSoftmaxOfScaledCosines) {
  auto classes = ParseRoomClassesJson(kFile, "classes.json");
  EXO_ASSERT_OK(classes);
  auto scores = ScoreEmbedding(*classes, {0.0f, 5.0f});  // cos: kitchen 0.8, office 1.
  EXO_ASSERT_OK(scores);
  ASSERT_EQ(scores->size(), 2u);
  EXPECT_EQ((*scores)[0].label, "office");
  const double office = 1.0 / (1.0 + std::exp(10.0 * (0.8 - 1.0)));
  EXPECT_NEAR((*scores)[0].score, office, 1e-6);
  EXPECT_NEAR((*scores)[0].score + (*scores)[1].score, 1.0, 1e-6);
  EXPECT_EQ(ScoreEmbedding(*classes, {1, 2, 3}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ScoreEmbedding(*classes, {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ScoreEmbedding(*classes, {0, 0}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(ScoreEmbedding(*classes, {NAN, 1}).ok());
}

TEST(RoomClassesTest, MalformedFilesNameTheProblem) {
  struct Case {
    const char* text;
    const char* expected;
  };
  for (const Case& c : std::vector<Case>{
           {"{", "not JSON"},
           {R"({"classes": [], "extra": 1})", "unknown key 'extra'"},
           {R"({"classes": []})", "non-empty"},
           {R"({"classes": [{"label": "a", "embedding": [1, 0]}, {"label": "b",
              "embedding": [1]}]})",
            "expected 2"},
           {R"({"classes": [{"label": "a", "embedding": [1]}, {"label": "a", "embedding": [1]}]})",
            "duplicate"},
           {R"({"classes": [{"label": "a", "embedding": [0, 0]}]})", "all zero"},
           {R"({"classes": [{"label": "a", "embedding": ["x"]}]})", "expected a number"},
           {R"({"classes": [{"label": "a", "embedding": [1]}], "input": {"widht": 2}})",
            "input: unknown key 'widht'"},
           {R"({"classes": [{"label": "a", "embedding": [1]}], "input": {"std": [1, 0, 1]}})",
            "std"},
           {R"({"format": "other", "classes": [{"label": "a", "embedding": [1]}]})", "format"},
       }) {
    auto parsed = ParseRoomClassesJson(c.text, "f.json");
    ASSERT_FALSE(parsed.ok()) << c.text;
    EXPECT_NE(parsed.status().message().find(c.expected), std::string::npos)
        << parsed.status().ToString();
    EXPECT_NE(parsed.status().message().find("f.json"), std::string::npos);
  }
  EXPECT_EQ(LoadRoomClasses("/nonexistent/classes.json").status().code(), StatusCode::kNotFound);
}

TEST(ClinicianLabelsTest, OverridesReplaceTheDistributionAllOrNothing) {
  std::vector<core::KeyframeData> keyframes(3);
  for (int i = 0; i < 3; ++i) {
    keyframes[static_cast<size_t>(i)].seq = 10 + i;
    keyframes[static_cast<size_t>(i)].room_labels = {{"corridor", 0.7f}, {"kitchen", 0.3f}};
  }
  auto changed =
      ApplyLabelOverrides({{11, "bathroom"}, {12, "office"}, {11, "bedroom"}}, &keyframes);
  EXO_ASSERT_OK(changed);
  EXPECT_EQ(*changed, 2u);
  ASSERT_EQ(keyframes[1].room_labels.size(), 1u);
  EXPECT_EQ(keyframes[1].room_labels[0].label, "bedroom");  // The last override wins.
  EXPECT_EQ(keyframes[1].room_labels[0].score, 1.0f);
  EXPECT_EQ(keyframes[0].room_labels.size(), 2u);

  auto unknown = ApplyLabelOverrides({{10, "office"}, {99, "office"}}, &keyframes);
  EXPECT_EQ(unknown.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(keyframes[0].room_labels.size(), 2u);  // Nothing applied.
  EXPECT_FALSE(ApplyLabelOverrides({{10, ""}}, &keyframes).ok());
  EXPECT_FALSE(ApplyLabelOverrides({{10, "living room"}}, &keyframes).ok());

  std::vector<std::vector<core::LabelScore>> labels(2);
  EXO_EXPECT_OK(ApplyLabelOverrides({{1, "stairs"}}, &labels));
  EXPECT_EQ(labels[1][0].label, "stairs");
  EXPECT_EQ(ApplyLabelOverrides({{2, "stairs"}}, &labels).status().code(), StatusCode::kNotFound);
}

TEST(ClinicianLabelsTest, ParsesSeqLabelLines) {
  auto parsed = ParseLabelOverrides("# seq label\n3 kitchen\n\n7 office\n", "labels.txt");
  EXO_ASSERT_OK(parsed);
  ASSERT_EQ(parsed->size(), 2u);
  EXPECT_EQ((*parsed)[1].seq, 7);
  EXPECT_EQ((*parsed)[1].label, "office");
  auto bad = ParseLabelOverrides("3 kitchen\n4 living room\n", "labels.txt");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("labels.txt:2"), std::string::npos);
}

}  // namespace
}  // namespace exo::pipeline::rooms
