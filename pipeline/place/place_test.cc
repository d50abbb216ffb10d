#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/status_testing.h"
#include "pipeline/place/features.h"
#include "pipeline/place/localiser.h"
#include "pipeline/place/place_database.h"
#include "pipeline/place/relocaliser.h"
#include "pipeline/place/vocabulary.h"

namespace exo::pipeline::place {
namespace {

const std::string kVocabulary = std::string(EXO_SOURCE_DIR) + "/data/vocabulary/orb-k10l4.voc";
const std::string kKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";

std::shared_ptr<const Vocabulary> ShippedVocabulary() {
  static const std::shared_ptr<const Vocabulary> vocabulary = [] {
    StatusOr<Vocabulary> v = Vocabulary::Load(kVocabulary);
    EXO_EXPECT_OK(v);
    return v.ok() ? std::make_shared<const Vocabulary>(std::move(*v)) : nullptr;
  }();
  return vocabulary;
}

Descriptor RandomDescriptor(std::mt19937_64* rng) {
  return {(*rng)(), (*rng)(), (*rng)(), (*rng)()};
}

// Flips `bits` random bits of d.
Descriptor Perturb(Descriptor d, int bits, std::mt19937_64* rng) {
  for (int i = 0; i < bits; ++i) {
    const int b = static_cast<int>((*rng)() % 256);
    d[b / 64] ^= 1ull << (b % 64);
  }
  return d;
}

TEST(FeaturesTest, EncodeDecodeRoundTripsWithinTheCodecsResolution) {
  std::mt19937_64 rng(3);
  std::vector<Feature> features(50);
  for (size_t i = 0; i < features.size(); ++i) {
    features[i].uv = Eigen::Vector2f(12.3f + i, 456.7f - i);
    features[i].octave = static_cast<int>(i % 8);
    if (i % 3 != 0) features[i].p_cam = Eigen::Vector3f(0.1f * i - 2.0f, 0.5f, 1.0f + 0.05f * i);
    features[i].descriptor = RandomDescriptor(&rng);
  }
  const core::Blob blob = EncodeFeatures(features);
  EXPECT_EQ(blob.codec, "orb-v1");
  EXPECT_EQ(blob.bytes.size(), 4 + 43 * features.size());  // The header's documented layout.
  StatusOr<std::vector<Feature>> decoded = DecodeFeatures(blob);
  EXO_ASSERT_OK(decoded);
  ASSERT_EQ(decoded->size(), features.size());
  for (size_t i = 0; i < features.size(); ++i) {
    const Feature& a = features[i];
    const Feature& b = (*decoded)[i];
    EXPECT_LE((a.uv - b.uv).cwiseAbs().maxCoeff(), 1.0f / 16.0f);  // 1/8 px steps.
    EXPECT_EQ(a.octave, b.octave);
    EXPECT_EQ(a.has_point(), b.has_point());
    if (a.has_point()) {
      EXPECT_LE((a.p_cam - b.p_cam).cwiseAbs().maxCoeff(), 0.0005f);  // 1 mm steps.
    }
    EXPECT_EQ(a.descriptor, b.descriptor);
  }
}

TEST(FeaturesTest, DamagedPayloadsAreDataLoss) {
  std::vector<Feature> features(3);
  core::Blob blob = EncodeFeatures(features);
  core::Blob truncated = blob;
  truncated.bytes.pop_back();
  EXPECT_EQ(DecodeFeatures(truncated).status().code(), StatusCode::kDataLoss);
  core::Blob longer = blob;
  longer.bytes.push_back('x');
  EXPECT_EQ(DecodeFeatures(longer).status().code(), StatusCode::kDataLoss);
  core::Blob huge_count = blob;
  huge_count.bytes[3] = '\x7f';
  EXPECT_EQ(DecodeFeatures(huge_count).status().code(), StatusCode::kDataLoss);
  core::Blob other = blob;
  other.codec = "jpeg";
  EXPECT_EQ(DecodeFeatures(other).status().code(), StatusCode::kDataLoss);
}

TEST(FeaturesTest, DepthGivesCameraFramePointsAndBadInputIsAnError) {
  // A textured plane 2 m in front of a 640x480 pinhole camera.
  cv::Mat image(480, 640, CV_8UC1);
  cv::randu(image, 0, 255);
  cv::Mat depth(240, 320, CV_16UC1, cv::Scalar(2000));  // Half resolution, 1 mm units.
  StatusOr<std::unique_ptr<core::CameraModel>> camera =
      core::CreateCameraModel(core::CameraIntrinsics::Pinhole(640, 480, 500, 500, 320, 240));
  EXO_ASSERT_OK(camera);
  StatusOr<std::vector<Feature>> features =
      ExtractFeatures(image, depth, 1e-3, **camera, FeatureOptions{});
  EXO_ASSERT_OK(features);
  ASSERT_GT(features->size(), 500u);
  for (const Feature& f : *features) {
    ASSERT_TRUE(f.has_point());
    EXPECT_NEAR(f.p_cam.z(), 2.0f, 1e-4f);
    // x = (u - cx) z / fx: exact for the pinhole model.
    EXPECT_NEAR(f.p_cam.x(), (f.uv.x() - 320.0f) * 2.0f / 500.0f, 1e-3f);
  }
  const cv::Mat wrong_depth(100, 100, CV_16UC1, cv::Scalar(1000));
  EXPECT_EQ(ExtractFeatures(image, wrong_depth, 1e-3, **camera, {}).status().code(),
            StatusCode::kInvalidArgument);
  const cv::Mat wrong_size(100, 100, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(ExtractFeatures(wrong_size, cv::Mat(), 1e-3, **camera, {}).status().code(),
            StatusCode::kInvalidArgument);
  // A black frame has no features, and that is not an error.
  const cv::Mat black(480, 640, CV_8UC1, cv::Scalar(0));
  StatusOr<std::vector<Feature>> none = ExtractFeatures(black, depth, 1e-3, **camera, {});
  EXO_ASSERT_OK(none);
  EXPECT_TRUE(none->empty());
}

// DetectFeatures runs cv::ORB one pyramid level per task; its features must be cv::ORB's own
// (multi-level, in one call), or maps stored before and queries after would not match.
TEST(FeaturesTest, LevelByLevelDetectionIsOpenCvsOrbBitForBit) {
  StatusOr<std::unique_ptr<core::CameraModel>> camera =
      core::CreateCameraModel(core::CameraIntrinsics::Pinhole(640, 480, 525, 525, 320, 240));
  EXO_ASSERT_OK(camera);
  for (const char* frame : {"000000", "000300", "000930"}) {
    const cv::Mat grey =
        cv::imread(kKitchen + "/rgb/frame-" + frame + ".color.jpg", cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(grey.empty()) << frame;
    for (const FeatureOptions& options : {FeatureOptions{}, FeatureOptions{.max_features = 500,
                                                            .pyramid_levels = 4,
                                                            .scale_factor = 1.5,
                                                            .fast_threshold = 12}}) {
      cv::Ptr<cv::ORB> orb = cv::ORB::create(
          options.max_features, static_cast<float>(options.scale_factor), options.pyramid_levels,
          31, 0, 2, cv::ORB::HARRIS_SCORE, 31, options.fast_threshold);
      std::vector<cv::KeyPoint> keypoints;
      cv::Mat descriptors;
      orb->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
      StatusOr<std::vector<Feature>> features = DetectFeatures(grey, **camera, options);
      EXO_ASSERT_OK(features);
      ASSERT_EQ(features->size(), keypoints.size()) << frame;
      ASSERT_GT(keypoints.size(), 400u) << frame;
      for (size_t i = 0; i < keypoints.size(); ++i) {
        const Feature& f = (*features)[i];
        ASSERT_EQ(f.uv.x(), keypoints[i].pt.x) << frame << " feature " << i;
        ASSERT_EQ(f.uv.y(), keypoints[i].pt.y) << frame << " feature " << i;
        ASSERT_EQ(f.octave, keypoints[i].octave) << frame << " feature " << i;
        ASSERT_EQ(std::memcmp(f.descriptor.data(), descriptors.ptr(static_cast<int>(i)), 32), 0)
            << frame << " feature " << i;
        EXPECT_FALSE(f.has_point());
      }
    }
  }
}

// 20 well-separated centres, 50 noisy copies of each spread over 10 images.
std::vector<std::vector<Descriptor>> ClusteredImages(std::vector<Descriptor>* centres) {
  std::mt19937_64 rng(7);
  centres->clear();
  for (int c = 0; c < 20; ++c) centres->push_back(RandomDescriptor(&rng));
  std::vector<std::vector<Descriptor>> images(10);
  for (int c = 0; c < 20; ++c) {
    for (int k = 0; k < 50; ++k) images[k % 10].push_back(Perturb((*centres)[c], 8, &rng));
  }
  return images;
}

TEST(VocabularyTest, TrainingSeparatesClustersAndSerialisationRoundTrips) {
  std::vector<Descriptor> centres;
  const auto images = ClusteredImages(&centres);
  VocabularyTrainOptions options;
  options.branching = 4;
  options.levels = 3;
  StatusOr<Vocabulary> v = Vocabulary::Train(images, options);
  EXO_ASSERT_OK(v);
  EXPECT_LE(v->word_count(), 64u);  // At most k^L leaves.
  EXPECT_GE(v->word_count(), 20u);  // At least one word per true cluster.
  // Copies of one centre share a word far more often than copies of different centres. Random
  // 256-bit descriptors are ~128 bits apart and the copies 16 apart, so the tree separates them.
  std::mt19937_64 rng(11);
  int same = 0;
  for (int c = 0; c < 20; ++c) {
    const uint32_t w = v->Transform(centres[c]);
    for (int k = 0; k < 10; ++k) same += v->Transform(Perturb(centres[c], 8, &rng)) == w;
  }
  EXPECT_GE(same, 150);  // of 200; the rest fall into sibling leaves of the same cluster.

  const std::string bytes = v->Serialise();
  StatusOr<Vocabulary> parsed = Vocabulary::Parse(bytes);
  EXO_ASSERT_OK(parsed);
  EXPECT_EQ(parsed->id(), v->id());
  EXPECT_EQ(parsed->word_count(), v->word_count());
  for (int c = 0; c < 20; ++c) {
    EXPECT_EQ(parsed->Transform(centres[c]), v->Transform(centres[c]));
    EXPECT_FLOAT_EQ(parsed->Idf(v->Transform(centres[c])), v->Idf(v->Transform(centres[c])));
  }
  // Every word was seen in every image here (10 copies of each centre spread over 10 images)...
  // except when a cluster splits over leaves: idf is log(10 / images with the word) >= 0.
  for (uint32_t w = 0; w < v->word_count(); ++w) EXPECT_GE(v->Idf(w), 0.0f);
}

TEST(VocabularyTest, DamagedFilesAreRefused) {
  std::vector<Descriptor> centres;
  StatusOr<Vocabulary> v = Vocabulary::Train(ClusteredImages(&centres), {});
  EXO_ASSERT_OK(v);
  const std::string bytes = v->Serialise();
  for (size_t at : {size_t{0}, size_t{9}, bytes.size() / 2, bytes.size() - 1}) {
    std::string damaged = bytes;
    damaged[at] ^= 0x20;
    EXPECT_EQ(Vocabulary::Parse(damaged).status().code(), StatusCode::kDataLoss) << at;
  }
  EXPECT_EQ(Vocabulary::Parse(bytes.substr(0, bytes.size() - 9)).status().code(),
            StatusCode::kDataLoss);
  EXPECT_EQ(Vocabulary::Parse("").status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(Vocabulary::Load("/nonexistent/v.voc").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(Vocabulary::Train({{centres[0]}}, {}).status().code(), StatusCode::kInvalidArgument);
}

TEST(VocabularyTest, ShippedVocabularyLoadsInWellUnderASecond) {
  const auto t0 = std::chrono::steady_clock::now();
  StatusOr<Vocabulary> v = Vocabulary::Load(kVocabulary);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXO_ASSERT_OK(v);
  EXPECT_GT(v->word_count(), 5000u);  // k = 10, L = 4 trained on 270k descriptors: ~10^4 words.
  EXPECT_EQ(v->branching(), 10);
  EXPECT_EQ(v->levels(), 4);
  // Not a speed test (that is in bench/): a loose bound that catches a pathological loader, e.g.
  // one that re-trains or parses text. It loads in a few milliseconds.
  EXPECT_LT(s, 1.0);
}

TEST(BowTest, ScoresMatchHandComputedValues) {
  std::vector<Descriptor> centres;
  StatusOr<Vocabulary> v = Vocabulary::Train(ClusteredImages(&centres), {});
  EXO_ASSERT_OK(v);
  BowVector a, b;
  a.words = {1, 2, 5};
  a.weights = {0.5f, 0.25f, 0.25f};
  b.words = {2, 5, 9};
  b.weights = {0.5f, 0.25f, 0.25f};
  // 1 - |a - b|_1 / 2 = 1 - (0.5 + 0.25 + 0 + 0.25) / 2 = 0.5.
  EXPECT_NEAR(BowScore(a, b), 0.5, 1e-7);
  EXPECT_NEAR(BowScore(a, a), 1.0, 1e-7);
  BowVector c;
  c.words = {3};
  c.weights = {1.0f};
  EXPECT_EQ(BowScore(a, c), 0.0);

  // TF-IDF: word weights proportional to count x idf, normalised to sum 1.
  const uint32_t w0 = v->Transform(centres[0]);
  const uint32_t w1 = v->Transform(centres[1]);
  ASSERT_NE(w0, w1);
  const BowVector bow = MakeBowVector(*v, {w0, w0, w1});
  double sum = 0.0;
  for (float w : bow.weights) sum += w;
  EXPECT_NEAR(sum, 1.0, 1e-6);

  // Words survive the payload codec and are refused with another vocabulary.
  const core::Blob blob = EncodeWords(*v, {w0, w1, w0});
  StatusOr<std::vector<uint32_t>> words = DecodeWords(blob, *v);
  EXO_ASSERT_OK(words);
  EXPECT_EQ(*words, (std::vector<uint32_t>{w0, w1, w0}));
  auto shipped = ShippedVocabulary();
  ASSERT_TRUE(shipped);
  EXPECT_EQ(DecodeWords(blob, *shipped).status().code(), StatusCode::kFailedPrecondition);
  core::Blob truncated = blob;
  truncated.bytes.resize(blob.bytes.size() - 2);
  EXPECT_EQ(DecodeWords(truncated, *v).status().code(), StatusCode::kDataLoss);
}

TEST(PlaceDatabaseTest, QueryRanksTheMostSimilarEntryFirstAndFilters) {
  PlaceDatabase db;
  auto vec = [](std::vector<uint32_t> words) {
    BowVector v;
    v.words = words;
    v.weights.assign(words.size(), 1.0f / words.size());
    return v;
  };
  db.Add(vec({1, 2, 3, 4}));
  db.Add(vec({3, 4, 5, 6}));
  db.Add(vec({7, 8}));
  const auto results = db.Query(vec({1, 2, 3, 5}), 10);
  ASSERT_EQ(results.size(), 2u);  // Entry 2 shares no word: score 0, not returned.
  EXPECT_EQ(results[0].entry, 0u);
  EXPECT_NEAR(results[0].score, 0.75, 1e-6);  // Three common words of weight 0.25.
  EXPECT_EQ(results[1].entry, 1u);
  EXPECT_NEAR(results[1].score, 0.5, 1e-6);
  const auto filtered = db.Query(vec({1, 2, 3, 5}), 10, [](size_t e) { return e != 0; });
  ASSERT_EQ(filtered.size(), 1u);
  EXPECT_EQ(filtered[0].entry, 1u);
  EXPECT_EQ(db.Query(vec({1, 2, 3, 5}), 1).size(), 1u);
}

core::SE3 Pose(double x, double y, double yaw_deg) {
  return core::SE3(
      Eigen::Quaterniond(Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ())),
      Eigen::Vector3d(x, y, 0.0));
}

TEST(LocaliserTest, NeedsTwoAgreeingFixesThenGatesFixesByOdometry) {
  // The odometry frame is the map frame moved by 2 m and turned 30 degrees.
  const core::SE3 T_world_odom = Pose(2.0, -1.0, 30.0);
  Localiser localiser;
  auto odom = [](int i) { return Pose(0.1 * i, 0.0, 0.0); };  // 10 cm per step along x.
  auto truth = [&](int i) { return T_world_odom * odom(i); };

  LocaliserUpdate u = localiser.Step(odom(0), std::nullopt);
  EXPECT_FALSE(u.localised);
  u = localiser.Step(odom(1), truth(1));
  EXPECT_FALSE(u.localised);  // One fix is not trusted on its own.
  EXPECT_FALSE(u.fix_accepted);
  u = localiser.Step(odom(2), truth(2));
  ASSERT_TRUE(u.localised);
  EXPECT_TRUE(u.fix_accepted);
  EXPECT_TRUE(u.T_world_body.IsApprox(truth(2), 1e-9));

  // Odometry only: the correction carries the pose forward.
  u = localiser.Step(odom(5), std::nullopt);
  EXPECT_TRUE(u.T_world_body.IsApprox(truth(5), 1e-9));
  EXPECT_NEAR(u.distance_since_fix_m, 0.3, 1e-9);

  // A fix 1 m off is rejected: the tolerance after 0.3 m is 0.10 + 0.05 x 0.3 = 0.115 m.
  u = localiser.Step(odom(6), Pose(1.0, 0.0, 0.0) * truth(6));
  EXPECT_TRUE(u.fix_offered);
  EXPECT_FALSE(u.fix_accepted);
  EXPECT_NE(u.rejection.find("disagrees"), std::string::npos);
  EXPECT_TRUE(u.T_world_body.IsApprox(truth(6), 1e-9));
  // A fix 5 cm off is within the tolerance and becomes the new correction.
  const core::SE3 nudged = Pose(0.05, 0.0, 0.0) * truth(7);
  u = localiser.Step(odom(7), nudged);
  EXPECT_TRUE(u.fix_accepted);
  EXPECT_TRUE(u.T_world_body.IsApprox(nudged, 1e-9));
}

TEST(LocaliserTest, ARunOfMutuallyConsistentFixesReplacesAWrongCorrection) {
  Localiser localiser;
  auto odom = [](int i) { return Pose(0.1 * i, 0.0, 0.0); };
  const core::SE3 wrong = Pose(3.0, 0.0, 0.0);  // A wrong initial correction...
  localiser.Step(odom(0), wrong * odom(0));
  ASSERT_TRUE(localiser.Step(odom(1), wrong * odom(1)).localised);
  // ...then the true one (identity) three times in a row (reinitialise_after = 3).
  EXPECT_FALSE(localiser.Step(odom(2), odom(2)).fix_accepted);
  EXPECT_FALSE(localiser.Step(odom(3), odom(3)).fix_accepted);
  const LocaliserUpdate u = localiser.Step(odom(4), odom(4));
  EXPECT_TRUE(u.fix_accepted);
  EXPECT_TRUE(u.T_world_body.IsApprox(odom(4), 1e-9));
  LocaliserOptions bad;
  bad.tolerance_m = -1.0;
  EXPECT_FALSE(bad.Validate().ok());
}

}  // namespace
}  // namespace exo::pipeline::place
