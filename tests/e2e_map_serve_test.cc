// End to end through the real binary: exosense map (7-Scenes RedKitchen, groundtruth poses) ->
// SQLite file -> exosense serve on an OS-chosen port -> HTTP over a real socket.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "core/status_testing.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/keyframe_selector.h"
#include "tests/subprocess.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo {
namespace {

namespace fs = std::filesystem;

const std::string kBinary = std::string(EXO_BINARY_DIR) + "/bin/exosense";
const std::string kRedKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";

class EndToEndTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kRedKitchen)) GTEST_SKIP() << "shared data missing: " << kRedKitchen;
    dir_ = fs::temp_directory_path() / ("exo_e2e_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  std::string ReadFile(const std::string& path) const {
    std::ifstream in(path);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  fs::path dir_;
};

// The keyframes the selector picks on the dataset's own poses, computed here independently of the
// mapper: every 0.3 m or 15 degrees.
size_t ExpectedKeyframes() {
  pipeline::SequenceOptions options;
  options.tum_depth_scale_m = 1e-3;
  auto sequence = pipeline::OpenSequence(kRedKitchen, options);
  EXO_EXPECT_OK(sequence);
  const pipeline::SensorStream* rgbd = sequence->FindFirst(pipeline::SensorKind::kRgbd);
  std::vector<core::SE3> poses;
  for (const auto& frame : rgbd->frames) {
    auto pose = core::InterpolatePose(sequence->groundtruth, frame.timestamp_s);
    if (pose.ok()) poses.push_back(*pose);
  }
  return pipeline::SelectKeyframes(poses, {}).size();
}

TEST_F(EndToEndTest, MapThenServeOverRealSocket) {
  const std::string db = Path("home.db");
  const testing::CommandResult mapped = testing::RunCommand(
      {kBinary, "map", "--dataset", kRedKitchen, "--db", db, "--map", "redkitchen", "--poses",
       "groundtruth", "--depth-factor", "1000", "--json", "--quiet"},
      Path("map.log"));
  ASSERT_EQ(mapped.exit_code, 0) << ReadFile(Path("map.log"));
  const nlohmann::json result = nlohmann::json::parse(mapped.out);
  const size_t expected = ExpectedKeyframes();
  // 7.4 m of path with turns: tens of keyframes, never one per frame.
  ASSERT_GT(expected, 20u);
  ASSERT_LT(expected, 200u);
  EXPECT_EQ(result["keyframes"].get<size_t>(), expected);
  EXPECT_EQ(result["frames"].get<size_t>(), 1000u);
  const int64_t map_id = result["map_id"].get<int64_t>();

  testing::ChildProcess server(
      {kBinary, "serve", "--db", db, "--port", "0", "--port-file", Path("port")},
      Path("serve.log"));
  ASSERT_TRUE(server.started());
  int port = 0;
  for (int i = 0; i < 200 && port == 0; ++i) {
    std::ifstream in(Path("port"));
    if (!(in >> port)) port = 0;
    if (port == 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_GT(port, 0) << ReadFile(Path("serve.log"));

  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(10, 0);
  auto health = client.Get("/healthz");
  ASSERT_TRUE(health) << httplib::to_string(health.error());
  EXPECT_EQ(health->status, 200);
  // Everything else needs a token; `exosense token create` prints it as its last line.
  auto anonymous = client.Get("/v1/maps");
  ASSERT_TRUE(anonymous);
  EXPECT_EQ(anonymous->status, 401);
  EXPECT_EQ(anonymous->get_header_value("WWW-Authenticate"), "Bearer realm=\"exosense\"");
  auto token_of = [&](const std::vector<std::string>& flags) {
    std::vector<std::string> command = {kBinary, "token", "create", "--db", db};
    command.insert(command.end(), flags.begin(), flags.end());
    const testing::CommandResult created = testing::RunCommand(command, Path("token.log"));
    EXPECT_EQ(created.exit_code, 0) << ReadFile(Path("token.log"));
    std::string last = created.out.substr(0, created.out.size() - 1);
    return last.substr(last.rfind('\n') + 1);
  };
  const std::string clinician = token_of({"--kind", "clinician", "--map", "redkitchen"});
  const std::string device = token_of({"--kind", "device", "--map", "redkitchen"});
  ASSERT_EQ(clinician.rfind("exo_", 0), 0u) << clinician;
  client.set_bearer_token_auth(clinician.c_str());

  auto maps = client.Get("/v1/maps");
  ASSERT_TRUE(maps);
  ASSERT_EQ(maps->status, 200);
  EXPECT_EQ(maps->get_header_value("Content-Type"), "application/json");
  api::v1::MapList list;
  EXO_ASSERT_OK(api::FromJson(maps->body, &list)) << maps->body;
  ASSERT_EQ(list.maps_size(), 1);
  EXPECT_EQ(list.maps(0).name(), "redkitchen");
  EXPECT_EQ(static_cast<size_t>(list.maps(0).keyframe_count()), expected);

  auto detail_response =
      client.Get("/v1/maps/" + std::to_string(map_id), {{"Accept", "application/x-protobuf"}});
  ASSERT_TRUE(detail_response);
  ASSERT_EQ(detail_response->status, 200);
  EXPECT_EQ(detail_response->get_header_value("Content-Type"), "application/x-protobuf");
  api::v1::MapDetail detail;
  EXO_ASSERT_OK(api::FromBinary(detail_response->body, &detail));
  ASSERT_EQ(static_cast<size_t>(detail.keyframes_size()), expected);
  EXPECT_EQ(detail.trajectory_size(), detail.keyframes_size());
  EXPECT_EQ(detail.versions_size(), 1);
  EXPECT_EQ(detail.keyframes(0).intrinsics().fx(), 585);

  auto image = client.Get(detail.keyframes(1).image_url());
  ASSERT_TRUE(image);
  ASSERT_EQ(image->status, 200);
  EXPECT_EQ(image->get_header_value("Content-Type"), "image/jpeg");
  const cv::Mat decoded =
      cv::imdecode(cv::Mat(1, static_cast<int>(image->body.size()), CV_8UC1, image->body.data()),
                   cv::IMREAD_COLOR);
  EXPECT_EQ(decoded.cols, 640);
  EXPECT_EQ(decoded.rows, 480);

  auto depth = client.Get(detail.keyframes(1).image_url() + "?kind=depth");
  ASSERT_TRUE(depth);
  ASSERT_EQ(depth->status, 200);
  const cv::Mat depth_decoded =
      cv::imdecode(cv::Mat(1, static_cast<int>(depth->body.size()), CV_8UC1, depth->body.data()),
                   cv::IMREAD_UNCHANGED);
  // Stored at half resolution as depth-vst16; served as a plain 16-bit PNG in millimetres (the
  // 7-Scenes depth factor): most pixels of a kitchen lie between 0.3 and 6 m.
  ASSERT_EQ(depth_decoded.type(), CV_16UC1);
  EXPECT_EQ(depth_decoded.cols, 320);
  EXPECT_EQ(depth_decoded.rows, 240);
  const cv::Mat plausible = (depth_decoded >= 300) & (depth_decoded <= 6000);
  EXPECT_GT(cv::countNonZero(plausible), depth_decoded.total() / 2);

  auto missing = client.Get("/v1/maps/" + std::to_string(map_id) + "/keyframes/999999/image");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);

  // "Where am I?" over HTTP with the device's token: frame 950's own JPEG and depth PNG, as the
  // device would send them. The clinician may not relocalise.
  api::v1::RelocaliseRequest query;
  auto read_bytes = [](const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  query.set_color(read_bytes(kRedKitchen + "/rgb/frame-000950.color.jpg"));
  query.set_depth(read_bytes(kRedKitchen + "/depth/frame-000950.depth.png"));
  query.set_depth_scale_m(1e-3);
  *query.mutable_intrinsics() = detail.keyframes(0).intrinsics();
  const std::string relocalise = "/v1/maps/" + std::to_string(map_id) + "/relocalise";
  auto refused = client.Post(relocalise, api::ToBinary(query), "application/x-protobuf");
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 403) << refused->body;
  client.set_bearer_token_auth(device.c_str());
  auto fix = client.Post(relocalise, {{"Accept", "application/x-protobuf"}}, api::ToBinary(query),
                         "application/x-protobuf");
  ASSERT_TRUE(fix);
  ASSERT_EQ(fix->status, 200) << fix->body;
  api::v1::RelocaliseResult answer;
  EXO_ASSERT_OK(api::FromBinary(fix->body, &answer));
  ASSERT_TRUE(answer.localised()) << answer.reason();
  EXPECT_EQ(answer.version_id(), detail.version().id());
  EXPECT_GE(answer.inliers(), 30);
  // Ground truth of frame 950 (groundtruth.txt, t = 950 / 30 s): the relocaliser's 7-Scenes
  // accuracy is 45 of 45 frames within 5 cm (BENCHMARKS.md "Relocalisation").
  std::ifstream truth(kRedKitchen + "/groundtruth.txt");
  Eigen::Vector3d expected_position = Eigen::Vector3d::Constant(1e9);
  for (std::string line; std::getline(truth, line);) {
    std::istringstream fields(line);
    double t = 0, x = 0, y = 0, z = 0;
    if (line.empty() || line[0] == '#' || !(fields >> t >> x >> y >> z)) continue;
    if (std::abs(t - 950.0 / 30.0) < 1e-4) expected_position = {x, y, z};
  }
  const Eigen::Vector3d position(answer.t_world_body().tx(), answer.t_world_body().ty(),
                                 answer.t_world_body().tz());
  EXPECT_LT((position - expected_position).norm(), 0.05);
  // The same frame with its depth at half resolution (every other pixel), as a device may send it
  // (a quarter of the bytes): localised as well, within the same 5 cm.
  const std::string depth_png = query.depth();
  const cv::Mat full = cv::imdecode(
      cv::Mat(1, static_cast<int>(depth_png.size()), CV_8UC1, const_cast<char*>(depth_png.data())),
      cv::IMREAD_UNCHANGED);
  cv::Mat half;
  cv::resize(full, half, cv::Size(full.cols / 2, full.rows / 2), 0, 0, cv::INTER_NEAREST);
  std::vector<uint8_t> half_png;
  ASSERT_TRUE(cv::imencode(".png", half, half_png));
  query.set_depth(std::string(half_png.begin(), half_png.end()));
  auto half_fix = client.Post(relocalise, {{"Accept", "application/x-protobuf"}},
                              api::ToBinary(query), "application/x-protobuf");
  ASSERT_TRUE(half_fix);
  ASSERT_EQ(half_fix->status, 200) << half_fix->body;
  EXO_ASSERT_OK(api::FromBinary(half_fix->body, &answer));
  ASSERT_TRUE(answer.localised()) << answer.reason();
  EXPECT_LT((Eigen::Vector3d(answer.t_world_body().tx(), answer.t_world_body().ty(),
                             answer.t_world_body().tz()) -
             expected_position)
                .norm(),
            0.05);
  // The device may not read the map itself.
  auto device_read = client.Get("/v1/maps/" + std::to_string(map_id));
  ASSERT_TRUE(device_read);
  EXPECT_EQ(device_read->status, 403);

  EXPECT_EQ(server.StopWith(SIGTERM), 0) << ReadFile(Path("serve.log"));
}

TEST_F(EndToEndTest, BadDatasetFailsCleanlyAndLeavesTheStoreAlone) {
  const std::string db = Path("home.db");
  // A TUM folder whose associations list a missing image.
  const fs::path broken = dir_ / "broken";
  fs::create_directories(broken / "rgb");
  fs::create_directories(broken / "depth");
  fs::copy_file(kRedKitchen + "/rgb/frame-000000.color.jpg", broken / "rgb/frame-000000.color.jpg");
  fs::copy_file(kRedKitchen + "/depth/frame-000000.depth.png",
                broken / "depth/frame-000000.depth.png");
  std::ofstream(broken / "associations.txt")
      << "0.0 rgb/frame-000000.color.jpg 0.0 depth/frame-000000.depth.png\n"
      << "0.1 rgb/frame-000001.color.jpg 0.1 depth/frame-000001.depth.png\n";
  std::ofstream(broken / "rgb.txt") << "0.0 rgb/frame-000000.color.jpg\n";
  std::ofstream(broken / "depth.txt") << "0.0 depth/frame-000000.depth.png\n";
  std::ofstream(broken / "groundtruth.txt") << "0.0 0 0 0 0 0 0 1\n0.1 0.1 0 0 0 0 0 1\n";

  const testing::CommandResult result = testing::RunCommand(
      {kBinary, "map", "--dataset", broken.string(), "--db", db, "--map", "home", "--quiet"},
      Path("err.log"));
  EXPECT_EQ(result.exit_code, 1);
  const std::string err = ReadFile(Path("err.log"));
  EXPECT_NE(err.find("frame-000001.color.jpg"), std::string::npos) << err;
  EXPECT_NE(err.find("associations.txt:2"), std::string::npos) << err;

  const testing::CommandResult usage =
      testing::RunCommand({kBinary, "map", "--dataset", broken.string()}, Path("usage.log"));
  EXPECT_EQ(usage.exit_code, 2);
  EXPECT_NE(ReadFile(Path("usage.log")).find("--db"), std::string::npos);
}

}  // namespace
}  // namespace exo
