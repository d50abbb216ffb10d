#include "sim/renderer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "sim/internal/render_test_util.h"
#include "sim/sensor_noise.h"
#include "sim/textures.h"

namespace exo::sim {
namespace {

using internal::Box;
using internal::Fisheye;
using internal::LookAt;
using internal::MakeMaterial;
using internal::Pinhole;
using internal::RoomPoses;
using internal::TexturedRoom;

TEST(RaycasterTest, MatchesBruteForceOnRandomBoxes) {
  std::mt19937_64 rng(7);
  SceneGeometry g;
  g.boxes = internal::RandomBoxes(rng, 60, 5.0, 1.5);
  std::uniform_real_distribution<double> pos(-5.0, 5.0);  // Ray origins and directions.
  std::normal_distribution<double> gauss;
  const Raycaster raycaster(g);
  // Brute force: the first face crossing after min_t of every box, nearest first, lower index on
  // ties; written with Eigen, independently of the renderer's slab code.
  const auto brute = [&](const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_t,
                         double min_t) {
    std::optional<RayHit> best;
    for (int i = 0; i < static_cast<int>(g.boxes.size()); ++i) {
      const SolidBox& b = g.boxes[i];
      const Eigen::Vector3d ob = b.R_world_box.transpose() * (o - b.center_m);
      const Eigen::Vector3d db = b.R_world_box.transpose() * d;
      const Eigen::Vector3d t1 = (-b.half_size_m - ob).cwiseQuotient(db);
      const Eigen::Vector3d t2 = (b.half_size_m - ob).cwiseQuotient(db);
      Eigen::Index in_axis, out_axis;
      const double t_in = t1.cwiseMin(t2).maxCoeff(&in_axis);
      const double t_out = t1.cwiseMax(t2).minCoeff(&out_axis);
      if (t_in > t_out) continue;
      const double t = t_in > min_t ? t_in : t_out;
      const Eigen::Index axis = t_in > min_t ? in_axis : out_axis;
      if (!(t > min_t && t <= max_t) || (best && t >= best->t_m)) continue;
      RayHit hit;
      hit.t_m = t;
      hit.box = i;
      hit.point_world = o + t * d;
      hit.normal_world = b.R_world_box.col(axis) * (db[axis] > 0 ? -1.0 : 1.0);
      best = hit;
    }
    return best;
  };
  int hits = 0;
  for (int k = 0; k < 5000; ++k) {
    const Eigen::Vector3d o(1.3 * pos(rng), 1.3 * pos(rng), 1.3 * pos(rng));
    const Eigen::Vector3d d = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized();
    const double max_t = k % 2 == 0 ? 1e3 : 4.0;
    const std::optional<RayHit> expected = brute(o, d, max_t, 1e-6);
    const std::optional<RayHit> actual = raycaster.Cast(o, d, max_t);
    ASSERT_EQ(expected.has_value(), actual.has_value()) << k;
    Raycaster::FaceHit face;
    const int hint = static_cast<int>(rng() % g.boxes.size());
    ASSERT_EQ(expected.has_value(), raycaster.CastFace(o, d, max_t, 1e-6, hint, &face)) << k;
    if (!expected) continue;
    ++hits;
    EXPECT_EQ(expected->box, actual->box) << k;
    EXPECT_EQ(expected->box, face.box) << k;
    EXPECT_NEAR(expected->t_m, actual->t_m, 1e-9) << k;
    EXPECT_EQ(actual->t_m, face.t_m) << k;
    EXPECT_LT((expected->normal_world - actual->normal_world).norm(), 1e-12) << k;
    EXPECT_LT((expected->point_world - actual->point_world).norm(), 1e-9) << k;
    EXPECT_LT(actual->normal_world.dot(d), 0.0) << k;  // Faces the ray's origin.
  }
  EXPECT_GT(hits, 1500);  // Both outcomes are well exercised.
  EXPECT_LT(hits, 4500);
}

// Render's per-view caster (tile culling, origin precomputation) agrees with Raycaster::Cast
// through every pixel's bearing, on random oriented boxes.
TEST(RendererTest, RenderedRangeMatchesRaycaster) {
  std::mt19937_64 rng(17);
  SceneGeometry g;
  g.materials = {Material{}};
  g.boxes = internal::RandomBoxes(rng, 150, 6.0, 1.0);
  const Raycaster raycaster(g);
  const auto camera = Fisheye();
  const core::SE3 T_world_camera(Eigen::Quaterniond(0.9, 0.1, -0.3, 0.2).normalized(),
                                 Eigen::Vector3d(0.0, 0.05, 0.0));
  RenderOptions options;
  options.max_range_m = 7.0;
  const RenderedView view = Render(raycaster, *camera, T_world_camera, options);
  int hits = 0, mismatches = 0;
  for (int v = 0; v < camera->height(); ++v) {
    for (int u = 0; u < camera->width(); ++u) {
      Eigen::Vector3d bearing;
      ASSERT_TRUE(camera->Unproject(Eigen::Vector2d(u, v), &bearing));
      const std::optional<RayHit> hit = raycaster.Cast(
          T_world_camera.translation(), T_world_camera.rotation() * bearing, options.max_range_m);
      const float range = view.range_m.at<float>(v, u);
      if (hit.has_value() != !std::isnan(range)) {
        ++mismatches;  // Only where the renderer's float bearing grazes an edge.
        continue;
      }
      if (!hit) continue;
      ++hits;
      if (std::abs(hit->t_m - range) > 1e-4) ++mismatches;
      EXPECT_NEAR(view.depth_m.at<float>(v, u), hit->t_m * bearing.z(), 1e-4);
    }
  }
  EXPECT_GT(hits, 100000);
  EXPECT_LT(mismatches, 20);
}

TEST(RendererTest, PlaneDepthIsExactAndNoiseHasTheModelledStatistics) {
  SceneGeometry g;
  g.materials = {Material{}};
  g.boxes = {Box({2.05, 0, 0}, {0.05, 50, 50}, 0)};  // Its near face is the plane x = 2 m.
  const Raycaster raycaster(g);
  const auto camera = Pinhole();
  const RenderedView view = Render(raycaster, *camera, LookAt({0, 0, 0}, {1, 0, 0}));
  for (int v = 0; v < view.depth_m.rows; ++v) {
    for (int u = 0; u < view.depth_m.cols; ++u) {
      ASSERT_NEAR(view.depth_m.at<float>(v, u), 2.0, 1e-6) << u << "," << v;
    }
  }
  // Range along the ray: 2 / cos(angle off the optical axis); at the corner pixel (0, 0):
  const double corner = std::hypot(319.5 / 400.0, 239.5 / 400.0);
  EXPECT_NEAR(view.range_m.at<float>(0, 0), 2.0 * std::sqrt(1.0 + corner * corner), 1e-5);

  const StereoDepthNoise noise;  // D435i defaults.
  const double scale_m = 1.0 / 5000.0;
  std::mt19937_64 rng(3);
  const cv::Mat noisy = ApplyDepthNoise(view.depth_m, noise, scale_m, rng);
  ASSERT_EQ(noisy.type(), CV_16UC1);
  double sum = 0.0, sum_sq = 0.0;
  int n = 0;
  for (int v = 0; v < noisy.rows; ++v) {
    for (int u = 0; u < noisy.cols; ++u) {
      const uint16_t raw = noisy.at<uint16_t>(v, u);
      if (raw == 0) continue;
      const double z = raw * scale_m;
      sum += z;
      sum_sq += z * z;
      ++n;
    }
  }
  const double sigma = noise.SigmaAt(2.0);  // 16.8 mm.
  const double mean = sum / n;
  const double std = std::sqrt(sum_sq / n - mean * mean);
  EXPECT_NEAR(mean, 2.0, 3.0 * sigma / std::sqrt(n));
  EXPECT_NEAR(std, sigma, 0.2 * sigma);
  // Random invalid pixels: 1% of 307200 (binomial std ~55 pixels).
  EXPECT_NEAR(1.0 - static_cast<double>(n) / noisy.total(), noise.invalid_fraction, 0.002);
}

TEST(SensorNoiseTest, RangeLimitsAndOcclusionShadows) {
  cv::Mat depth(40, 40, CV_32FC1, cv::Scalar(2.0));
  depth.colRange(0, 20).setTo(1.0);                                  // A near surface on the left.
  depth.at<float>(5, 30) = 0.1f;                                     // Too close.
  depth.at<float>(6, 30) = 7.0f;                                     // Too far.
  depth.at<float>(7, 30) = std::numeric_limits<float>::quiet_NaN();  // No hit.
  StereoDepthNoise noise;
  noise.invalid_fraction = 0.0;
  std::mt19937_64 rng(5);
  const cv::Mat out = ApplyDepthNoise(depth, noise, 0.001, rng);
  EXPECT_EQ(out.at<uint16_t>(5, 30), 0);
  EXPECT_EQ(out.at<uint16_t>(6, 30), 0);
  EXPECT_EQ(out.at<uint16_t>(7, 30), 0);
  for (int v = 10; v < 40; ++v) {
    for (int u = 0; u < 40; ++u) {
      // The far side within edge_dropout_px = 2 of the edge is shadowed; the rest is valid.
      const bool shadowed = u >= 20 && u < 22;
      EXPECT_EQ(out.at<uint16_t>(v, u) == 0, shadowed) << u << "," << v;
    }
  }
  EXPECT_NEAR(out.at<uint16_t>(20, 10) * 0.001, 1.0, 5.0 * noise.SigmaAt(1.0) + 0.001);
}

TEST(SensorNoiseTest, ImageNoiseHasTheRequestedSigma) {
  cv::Mat image(200, 200, CV_8UC1, cv::Scalar(128));
  std::mt19937_64 rng(11);
  AddImageNoise(image, 4.0, rng);
  cv::Scalar mean, std;
  cv::meanStdDev(image, mean, std);
  EXPECT_NEAR(mean[0], 128.0, 0.1);
  EXPECT_NEAR(std[0], 4.0, 0.1);  // Rounding adds 1/12 grey level^2 of variance.
}

// Checker corners on cubes seen by the fisheye, found by sub-pixel corner refinement in the
// rendered image, agree with core's projection of their known 3D positions.
TEST(RendererTest, FisheyeCheckerCornersMatchCoreProjection) {
  SceneGeometry g;
  g.materials = {MakeMaterial(Pattern::kChecker, {0.9f, 0.9f, 0.9f}, 1, 0.25f, 0.9f)};
  // Axis-aligned cubes with faces on multiples of the checker size: corners at known points.
  const std::vector<Eigen::Vector3d> centres = {
      {2.0, 0.0, 0.0}, {1.5, 2.0, 0.5}, {1.5, -2.25, -0.5}, {1.0, 0.25, 1.5}, {1.0, -0.75, -1.5}};
  for (const Eigen::Vector3d& c : centres) g.boxes.push_back(Box(c, {0.5, 0.5, 0.5}, 0));
  const Raycaster raycaster(g);
  const auto camera = Fisheye();
  const core::SE3 T_world_camera = LookAt({0, 0, 0}, {1, 0, 0});
  const RenderedView view = Render(raycaster, *camera, T_world_camera);
  const cv::Mat grey = ToGrey(view.color);
  const core::SE3 T_camera_world = T_world_camera.Inverse();

  std::vector<cv::Point2f> detected;
  std::vector<Eigen::Vector2d> expected;
  for (const Eigen::Vector3d& c : centres) {
    for (int axis = 0; axis < 3; ++axis) {
      for (const double side : {-1.0, 1.0}) {
        const Eigen::Vector3d normal = side * Eigen::Vector3d::Unit(axis);
        for (int i = -1; i <= 1; ++i) {
          for (int j = -1; j <= 1; ++j) {
            Eigen::Vector3d p = c + 0.5 * normal;
            p[(axis + 1) % 3] += 0.25 * i;
            p[(axis + 2) % 3] += 0.25 * j;
            const Eigen::Vector3d to_camera = -p;  // The camera is at the origin.
            if (normal.dot(to_camera.normalized()) < 0.35) continue;  // Back or grazing face.
            const std::optional<RayHit> hit = raycaster.Cast({0, 0, 0}, p.normalized());
            if (!hit || std::abs(hit->t_m - p.norm()) > 1e-6) continue;  // Occluded.
            Eigen::Vector2d uv;
            if (!camera->Project(T_camera_world * p, &uv) || !camera->IsInImage(uv, 12.0)) {
              continue;
            }
            expected.push_back(uv);
            // Start the refinement off the truth so that it has to find the corner.
            detected.emplace_back(static_cast<float>(uv.x() + 1.5),
                                  static_cast<float>(uv.y() - 1.0));
          }
        }
      }
    }
  }
  ASSERT_GE(expected.size(), 25u);
  cv::cornerSubPix(grey, detected, cv::Size(5, 5), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
  double sum = 0.0, worst = 0.0;
  for (size_t k = 0; k < expected.size(); ++k) {
    const double error =
        std::hypot(detected[k].x - expected[k].x(), detected[k].y - expected[k].y());
    sum += error;
    worst = std::max(worst, error);
  }
  // Measured: worst 0.17 px, mean 0.06 px over 45 corners; the bound is the simulator's brief.
  EXPECT_LT(worst, 1.5);
  EXPECT_LT(sum / expected.size(), 0.5);
}

TEST(RendererTest, TexturedRoomGivesOrbEnoughCorners) {
  const SceneGeometry g = TexturedRoom();
  const Raycaster raycaster(g);
  const auto camera = Pinhole();
  const cv::Ptr<cv::ORB> orb = cv::ORB::create(1000);
  std::vector<int> counts;
  for (const core::SE3& pose : RoomPoses(raycaster, 12)) {
    std::vector<cv::KeyPoint> keypoints;
    orb->detect(ToGrey(Render(raycaster, *camera, pose).color), keypoints);
    counts.push_back(static_cast<int>(keypoints.size()));
  }
  std::nth_element(counts.begin(), counts.begin() + counts.size() / 2, counts.end());
  // The simulator's brief asks >= 300 for VIO front ends; measured: 998-1000 (ORB's cap).
  EXPECT_GE(counts[counts.size() / 2], 300);
}

TEST(RendererTest, DeterministicAcrossRunsAndThreadCounts) {
  const SceneGeometry g = TexturedRoom();
  const Raycaster raycaster(g);
  const auto camera = Fisheye();
  const core::SE3 pose = RoomPoses(raycaster, 1)[0];
  RenderOptions one_thread;
  one_thread.threads = 1;
  const RenderedView a = Render(raycaster, *camera, pose);
  const RenderedView b = Render(raycaster, *camera, pose);
  const RenderedView c = Render(raycaster, *camera, pose, one_thread);
  for (const RenderedView* other : {&b, &c}) {
    EXPECT_EQ(std::memcmp(a.color.data, other->color.data, a.color.total() * 3), 0);
    EXPECT_EQ(std::memcmp(a.depth_m.data, other->depth_m.data, a.depth_m.total() * 4), 0);
    EXPECT_EQ(std::memcmp(a.range_m.data, other->range_m.data, a.range_m.total() * 4), 0);
  }
  // Every pixel of this fisheye unprojects and the room is closed: every pixel has a depth.
  EXPECT_EQ(cv::countNonZero(a.depth_m != a.depth_m), 0);
}

TEST(RendererTest, ExposureScalesBrightness) {
  const SceneGeometry g = TexturedRoom();
  const Raycaster raycaster(g);
  const auto camera = Pinhole();
  const core::SE3 pose = RoomPoses(raycaster, 1)[0];
  double previous = -1.0;
  for (const double exposure : {0.3, 1.0, 3.0}) {
    RenderOptions options;
    options.exposure = exposure;
    const double mean = cv::mean(ToGrey(Render(raycaster, *camera, pose, options).color))[0];
    EXPECT_GT(mean, previous + 20.0) << exposure;  // Measured means: 79, 139, 223.
    previous = mean;
  }
}

double LaplacianVariance(const cv::Mat& grey) {
  cv::Mat laplacian;
  cv::Laplacian(grey, laplacian, CV_64F);
  cv::Scalar mean, std;
  cv::meanStdDev(laplacian, mean, std);
  return std[0] * std[0];
}

TEST(RendererTest, MotionBlurSmoothsColourButNotDepth) {
  const SceneGeometry g = TexturedRoom();
  const Raycaster raycaster(g);
  const auto camera = Pinhole();
  const core::SE3 pose = RoomPoses(raycaster, 1)[0];
  RenderOptions blur;
  for (int k = -3; k <= 3; ++k) {  // 3 degrees of yaw over the exposure, the middle pose = pose.
    const Eigen::Vector3d phi(0.0, 0.0, 0.0087 * k);
    blur.blur_T_world_camera.push_back(core::SE3(core::ExpSO3(phi), Eigen::Vector3d::Zero()) *
                                       pose);
  }
  blur.blur_T_world_camera[3] = pose;
  const RenderedView sharp = Render(raycaster, *camera, pose);
  const RenderedView blurred = Render(raycaster, *camera, pose, blur);
  // Measured Laplacian variance: 18 blurred, 131 sharp.
  EXPECT_LT(LaplacianVariance(ToGrey(blurred.color)), 0.6 * LaplacianVariance(ToGrey(sharp.color)));
  EXPECT_EQ(std::memcmp(sharp.depth_m.data, blurred.depth_m.data, sharp.depth_m.total() * 4), 0);
}

TEST(TexturesTest, MaterialsLookDifferentAndPatternsAreDeterministic) {
  SceneGeometry g;
  g.boxes = {Box({2.05, 0, 0}, {0.05, 50, 50}, 0)};
  const Raycaster raycaster(g);
  const auto camera = Pinhole();
  const core::SE3 pose = LookAt({0, 0, 0}, {1, 0, 0});
  const auto render_with = [&](const Material& m) {
    g.materials = {m};
    return Render(raycaster, *camera, pose).color;
  };
  const cv::Mat red =
      render_with(MakeMaterial(Pattern::kNoise, {0.8f, 0.3f, 0.2f}, 1, 0.25f, 0.5f));
  const cv::Mat blue =
      render_with(MakeMaterial(Pattern::kNoise, {0.2f, 0.4f, 0.8f}, 1, 0.25f, 0.5f));
  const cv::Scalar red_mean = cv::mean(red), blue_mean = cv::mean(blue);  // BGR.
  EXPECT_GT(red_mean[2] - blue_mean[2], 40.0);
  EXPECT_GT(blue_mean[0] - red_mean[0], 40.0);
  // Same albedo, different patterns: clearly different images.
  const Eigen::Vector3f grey(0.6f, 0.6f, 0.6f);
  const std::vector<Pattern> patterns = {Pattern::kNoise, Pattern::kTiles, Pattern::kPlanks,
                                         Pattern::kPosters, Pattern::kChecker};
  std::vector<cv::Mat> images;
  for (const Pattern p : patterns)
    images.push_back(render_with(MakeMaterial(p, grey, 1, 0.25f, 0.6f)));
  for (size_t i = 0; i < images.size(); ++i) {
    for (size_t j = i + 1; j < images.size(); ++j) {
      cv::Mat diff;
      cv::absdiff(images[i], images[j], diff);
      EXPECT_GT(cv::mean(diff)[0], 10.0) << i << " vs " << j;  // Measured: 19-32 levels.
    }
  }
  // Deterministic in the seed; another seed gives another pattern.
  const Material a = MakeMaterial(Pattern::kPosters, grey, 9, 0.25f, 0.6f);
  Material b = a;
  b.seed = 10;
  double same = 0.0, other = 0.0;
  for (int k = 0; k < 1000; ++k) {
    const double u = 0.013 * k, v = 0.7 + 0.011 * k;
    same += (SurfaceColor(a, u, v, 3, 0.004) - SurfaceColor(a, u, v, 3, 0.004)).norm();
    other += (SurfaceColor(a, u, v, 3, 0.004) - SurfaceColor(b, u, v, 3, 0.004)).norm();
  }
  EXPECT_EQ(same, 0.0);
  EXPECT_GT(other / 1000, 0.05);
}

// Normalised cross-correlation of two equally sized 8-bit images' grey levels.
double Correlation(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat ga, gb;
  cv::cvtColor(a, ga, cv::COLOR_BGR2GRAY);
  cv::cvtColor(b, gb, cv::COLOR_BGR2GRAY);
  cv::Mat result;
  cv::matchTemplate(ga, gb, result, cv::TM_CCOEFF_NORMED);
  return result.at<float>(0, 0);
}

// Two walls of one material on parallel planes 5 m apart, each seen head on from 1.5 m: they
// must not be copies (the relocaliser fixed cameras 5 m off in front of such copies), while a
// wall split into two coplanar boxes looks exactly like the whole wall.
TEST(TexturesTest, ParallelFacesDoNotRepeatAndCoplanarFacesContinue) {
  const auto camera = Pinhole();
  const Material wall = MakeMaterial(Pattern::kNoise, {0.8f, 0.8f, 0.8f}, 5, 0.35f, 0.6f);
  SceneGeometry two;
  two.materials = {wall};
  two.boxes = {Box({2.05, 0, 0}, {0.05, 50, 50}, 0), Box({7.05, 0, 0}, {0.05, 50, 50}, 0)};
  const Raycaster two_walls(two);
  const cv::Mat near = Render(two_walls, *camera, LookAt({0.5, 0, 0}, {1, 0, 0})).color;
  const cv::Mat far = Render(two_walls, *camera, LookAt({5.5, 0, 0}, {6, 0, 0})).color;
  EXPECT_LT(std::abs(Correlation(near, far)), 0.2);  // Same plane coordinates (y, z): was 1.

  SceneGeometry split;
  split.materials = {wall};
  split.boxes = {Box({2.05, -25, 0}, {0.05, 25, 50}, 0), Box({2.05, 25, 0}, {0.05, 25, 50}, 0)};
  const Raycaster split_wall(split);
  const cv::Mat whole = Render(two_walls, *camera, LookAt({0.5, 0.3, 0}, {1, 0.3, 0})).color;
  const cv::Mat halves = Render(split_wall, *camera, LookAt({0.5, 0.3, 0}, {1, 0.3, 0})).color;
  EXPECT_GT(Correlation(whole, halves), 0.99);
}

// The fractal noise does not repeat: the former table was periodic over 8 lattice cells, so its
// flecks (4x finer) repeated every 2 cells of the blob lattice.
TEST(TexturesTest, FractalNoiseIsAperiodic) {
  const auto patch = [](double x0, double y0) {
    cv::Mat m(64, 64, CV_32F);
    for (int j = 0; j < 64; ++j) {
      for (int i = 0; i < 64; ++i)
        m.at<float>(j, i) = FractalNoise(7, x0 + 0.05 * i, y0 + 0.05 * j, 4, 4);
    }
    return m;
  };
  const cv::Mat base = patch(0.3, 0.6);
  for (const double shift : {2.0, 8.0, 16.0, 64.0, 128.0}) {
    cv::Mat result;
    cv::matchTemplate(base, patch(0.3 + shift, 0.6), result, cv::TM_CCOEFF_NORMED);
    EXPECT_LT(std::abs(result.at<float>(0, 0)), 0.3) << "shift " << shift;
  }
}

// The renderer looks patterns up a run of pixels at a time, with per-cell values carried along
// the run: the colours must be those of one lookup per point, whatever the order of the cells.
TEST(TexturesTest, ColorsOfARunEqualSingleLookups) {
  const Eigen::Vector3f grey(0.6f, 0.6f, 0.6f);
  for (const Pattern p :
       {Pattern::kNoise, Pattern::kTiles, Pattern::kPlanks, Pattern::kPosters, Pattern::kChecker}) {
    const SurfacePattern pattern(MakeMaterial(p, grey, 4, 0.2f, 0.6f), 2);
    // A wandering path across many cells, back and forth, at varied footprints (none included).
    std::vector<SurfaceSample> samples;
    for (int k = 0; k < 3000; ++k) {
      const double s = 0.002 * k;
      samples.push_back({-1.0 + 3.0 * std::sin(s), 0.5 + 2.0 * std::sin(2.3 * s),
                         k % 7 == 0 ? 0.0 : 50.0 + 40.0 * (k % 23)});
    }
    std::vector<Eigen::Vector3f> colors(samples.size());
    pattern.Colors(samples, colors.data());
    for (size_t k = 0; k < samples.size(); ++k) {
      const SurfaceSample& q = samples[k];
      const Eigen::Vector3f single =
          pattern.ColorWithInverseFootprint(q.u_m, q.v_m, q.inv_footprint);
      ASSERT_EQ(std::memcmp(colors[k].data(), single.data(), sizeof(single)), 0)
          << static_cast<int>(p) << " at " << k;
    }
  }
}

}  // namespace
}  // namespace exo::sim
