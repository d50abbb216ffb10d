// The built-in labeller on synthetic "rooms": each room type has its wall and floor colours and
// a wall pattern; views differ by horizon height, offset, furniture boxes and noise (seeded).
// Its accuracy on the simulated homes is measured by exo_room_label_eval (BENCHMARKS.md).
#include <gtest/gtest.h>

#include "core/status_testing.h"

#include <random>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/rooms/prototype_room_labeler.h"

namespace exo::pipeline::rooms {
namespace {

struct RoomLook {
  std::string label;
  cv::Scalar wall, floor;  // BGR
  int stripe_period;       // Wall pattern [px]; 0 = plain.
  bool vertical;
};

const std::vector<RoomLook>& Looks() {
  static const std::vector<RoomLook> looks = {
      {"kitchen", {200, 220, 235}, {90, 90, 90}, 24, false},
      {"bedroom", {170, 150, 200}, {40, 80, 130}, 0, false},
      {"bathroom", {230, 210, 160}, {220, 220, 220}, 12, true},
      {"office", {180, 200, 180}, {60, 60, 110}, 40, true},
  };
  return looks;
}

cv::Mat View(const RoomLook& look, std::mt19937& rng) {
  std::uniform_int_distribution<int> horizon(200, 300), offset(0, 40), box(0, 500), size(40, 140);
  cv::Mat image(480, 640, CV_8UC3, look.wall);
  const int h = horizon(rng);
  image(cv::Rect(0, h, 640, 480 - h)).setTo(look.floor);
  if (look.stripe_period > 0) {
    const int start = offset(rng);
    for (int x = start; x < 640 && look.vertical; x += look.stripe_period) {
      cv::line(image, {x, 0}, {x, h}, look.wall * 0.7, 3);
    }
    for (int y = start % look.stripe_period; y < h && !look.vertical; y += look.stripe_period) {
      cv::line(image, {0, y}, {640, y}, look.wall * 0.7, 3);
    }
  }
  for (int i = 0; i < 2; ++i) {  // Furniture in a colour of no room.
    cv::rectangle(image, cv::Rect(box(rng), h - 60, size(rng), size(rng)),
                  cv::Scalar(30 + 40 * i, 140, 60), cv::FILLED);
  }
  cv::Mat noise(image.size(), CV_8UC3);
  cv::randn(noise, cv::Scalar::all(0), cv::Scalar::all(6));
  cv::Mat noisy;
  cv::add(image, noise, noisy, cv::noArray(), CV_8UC3);  // Saturating.
  return noisy;
}

TEST(PrototypeRoomLabelerTest, ThreeExamplesPerRoomLabelUnseenViews) {
  auto labeler = PrototypeRoomLabeler::Create({});
  EXO_ASSERT_OK(labeler);
  std::mt19937 rng(7);
  for (const RoomLook& look : Looks()) {
    for (int i = 0; i < 3; ++i) EXO_ASSERT_OK((*labeler)->AddExample(View(look, rng), look.label));
  }
  EXPECT_EQ((*labeler)->prototypes(), 12u);
  int correct = 0, total = 0;
  for (int i = 0; i < 25; ++i) {
    for (const RoomLook& look : Looks()) {
      auto result = (*labeler)->LabelImage(View(look, rng));
      EXO_ASSERT_OK(result);
      ASSERT_EQ(result->labels.size(), 4u);
      float sum = 0;
      for (const core::LabelScore& s : result->labels) sum += s.score;
      EXPECT_NEAR(sum, 1.0f, 1e-5f);
      EXPECT_EQ(result->embedding.size(), (*labeler)->descriptor_size());
      correct += TopLabel(result->labels) == look.label;
      ++total;
    }
  }
  // Distinct looks: every unseen view must be right (issue 7 target: >= 95% on simulated homes).
  EXPECT_EQ(correct, total);
}

TEST(PrototypeRoomLabelerTest, RejectsAViewLikeNoPrototype) {
  PrototypeLabelerOptions options;
  options.reject_similarity = 0.5f;
  auto labeler = PrototypeRoomLabeler::Create(options);
  EXO_ASSERT_OK(labeler);
  std::mt19937 rng(3);
  for (const RoomLook& look : Looks())
    EXO_ASSERT_OK((*labeler)->AddExample(View(look, rng), look.label));
  const cv::Mat red(480, 640, CV_8UC3, cv::Scalar(0, 0, 255));
  auto result = (*labeler)->LabelImage(red);
  EXO_ASSERT_OK(result);
  EXPECT_TRUE(result->rejected);
  EXPECT_NEAR(result->labels[0].score, 0.25f, 1e-5f);  // Uniform: no evidence.
  auto kitchen = (*labeler)->LabelImage(View(Looks()[0], rng));
  EXO_ASSERT_OK(kitchen);
  EXPECT_FALSE(kitchen->rejected);
}

TEST(PrototypeRoomLabelerTest, SavedPrototypesLabelIdentically) {
  auto labeler = PrototypeRoomLabeler::Create({});
  EXO_ASSERT_OK(labeler);
  std::mt19937 rng(11);
  for (const RoomLook& look : Looks())
    EXO_ASSERT_OK((*labeler)->AddExample(View(look, rng), look.label));
  auto loaded = PrototypeRoomLabeler::FromJson((*labeler)->ToJson(), "prototypes.json");
  EXO_ASSERT_OK(loaded);
  EXPECT_EQ((*loaded)->labels(), (*labeler)->labels());
  const cv::Mat view = View(Looks()[2], rng);
  auto a = (*labeler)->LabelImage(view);
  auto b = (*loaded)->LabelImage(view);
  ASSERT_TRUE(a.ok() && b.ok());
  for (size_t i = 0; i < a->labels.size(); ++i) {
    EXPECT_EQ(a->labels[i].label, b->labels[i].label);
    EXPECT_NEAR(a->labels[i].score, b->labels[i].score, 1e-5f);
  }
  EXPECT_FALSE(PrototypeRoomLabeler::FromJson("{\"format\": 1}", "p.json").ok());
  EXPECT_FALSE(PrototypeRoomLabeler::FromJson("[", "p.json").ok());
}

TEST(PrototypeRoomLabelerTest, BadInputsAreErrors) {
  auto labeler = PrototypeRoomLabeler::Create({});
  EXO_ASSERT_OK(labeler);
  const cv::Mat grey(48, 64, CV_8UC3, cv::Scalar::all(128));
  EXPECT_EQ((*labeler)->LabelImage(grey).status().code(), StatusCode::kFailedPrecondition);
  EXPECT_FALSE((*labeler)->AddExample(cv::Mat(), "kitchen").ok());
  EXPECT_FALSE((*labeler)->AddExample(cv::Mat(4, 4, CV_16UC1), "kitchen").ok());
  EXPECT_FALSE((*labeler)->AddExample(grey, "").ok());
  EXPECT_FALSE((*labeler)->AddDescriptor({1.0f, 2.0f}, "kitchen").ok());
  EXO_ASSERT_OK((*labeler)->AddExample(grey, "kitchen"));
  EXPECT_FALSE((*labeler)->LabelImage(cv::Mat()).ok());
  EXPECT_FALSE(PrototypeRoomLabeler::Create({.smoothing = 0.0f}).ok());
  EXPECT_FALSE(PrototypeRoomLabeler::Create({.reject_similarity = 1.0f}).ok());
}

}  // namespace
}  // namespace exo::pipeline::rooms
