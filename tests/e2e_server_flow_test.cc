// The product's server flow end to end through the real binary, on a simulated home: a session
// is mapped on the "device" (exosense map), uploaded through the device client (exosense push),
// committed on the server; frames are relocalised over HTTP through the device client (exosense
// relocalize --server); a clinician token reads the rooms and their terrain.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "core/status_testing.h"
#include "tests/subprocess.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo {
namespace {

namespace fs = std::filesystem;

const std::string kBinary = std::string(EXO_BINARY_DIR) + "/bin/exosense";

std::string LastLine(const std::string& text) {
  const std::string trimmed = text.substr(0, text.find_last_not_of('\n') + 1);
  return trimmed.substr(trimmed.rfind('\n') + 1);
}

TEST(ServerFlowTest, SimulatedSessionIsPushedRelocalisedAgainstAndBrowsed) {
  const fs::path dir = fs::temp_directory_path() / ("exo_server_flow_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto path = [&](const std::string& name) { return (dir / name).string(); };
  auto run = [&](std::vector<std::string> args, const std::string& log) {
    args.insert(args.begin(), kBinary);
    return testing::RunCommand(args, path(log));
  };
  // Session 0 walks the living room; session 1 starts in another part of the flat.
  ASSERT_EQ(run({"sim", "--scene", "flat-small", "--duration", "4", "--out", path("s0"),
                 "--no-point-cloud", "--quiet"},
                "sim0.log")
                .exit_code,
            0);
  ASSERT_EQ(run({"sim", "--scene", "flat-small", "--duration", "3", "--session", "1", "--out",
                 path("s1"), "--no-point-cloud", "--quiet"},
                "sim1.log")
                .exit_code,
            0);
  ASSERT_EQ(run({"map", "--dataset", path("s0"), "--db", path("device.db"), "--map", "flat",
                 "--rgbd-sensor", "rgbd_d435i", "--poses", "groundtruth", "--quiet"},
                "map.log")
                .exit_code,
            0);

  const std::string server_db = path("server.db");
  const testing::CommandResult device =
      run({"token", "create", "--db", server_db, "--kind", "device", "--map", "flat"}, "t1.log");
  const testing::CommandResult clinician =
      run({"token", "create", "--db", server_db, "--kind", "clinician", "--map", "flat"}, "t2.log");
  ASSERT_EQ(device.exit_code, 0);
  ASSERT_EQ(clinician.exit_code, 0);
  testing::ChildProcess server(
      {kBinary, "serve", "--db", server_db, "--port", "0", "--port-file", path("port")},
      path("serve.log"));
  int port = 0;
  for (int i = 0; i < 200 && port == 0; ++i) {
    std::ifstream in(path("port"));
    if (!(in >> port)) port = 0;
    if (port == 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_GT(port, 0);
  const std::string url = "http://127.0.0.1:" + std::to_string(port);

  // Upload, then the same command again: nothing is sent twice.
  std::vector<std::string> push = {"push",
                                   "--db",
                                   path("device.db"),
                                   "--map",
                                   "flat",
                                   "--server",
                                   url,
                                   "--token",
                                   LastLine(device.out),
                                   "--chunk-keyframes",
                                   "2",
                                   "--json"};
  const testing::CommandResult pushed = run(push, "push.log");
  ASSERT_EQ(pushed.exit_code, 0) << pushed.out;
  const nlohmann::json first = nlohmann::json::parse(pushed.out);
  EXPECT_GE(first["chunks_sent"].get<int>(), 3);
  const testing::CommandResult again = run(push, "push2.log");
  ASSERT_EQ(again.exit_code, 0);
  const nlohmann::json second = nlohmann::json::parse(again.out);
  EXPECT_TRUE(second["already_committed"].get<bool>());
  EXPECT_EQ(second["version_id"], first["version_id"]);

  // Relocalisation over HTTP: session 0's frames between keyframes are found (within 5 cm and
  // 3 degrees, the relocaliser's 7-Scenes figure); session 1, elsewhere in the flat, gets "not
  // localised" and never a wrong fix.
  auto relocalise = [&](const std::string& dataset, const std::string& log,
                        const std::string& send_depth = "1") {
    const testing::CommandResult r =
        run({"relocalize", "--server", url, "--token", LastLine(device.out), "--map", "flat",
             "--dataset", dataset, "--rgbd-sensor", "rgbd_d435i", "--every", "3", "--send-depth",
             send_depth, "--json", "--quiet"},
            log);
    EXPECT_EQ(r.exit_code, 0) << r.out;
    return nlohmann::json::parse(r.out)["summary"];
  };
  const nlohmann::json own = relocalise(path("s0"), "reloc0.log");
  EXPECT_GE(own["localised"].get<int>(), own["queried"].get<int>() * 8 / 10) << own.dump();
  EXPECT_EQ(own["within_5cm_3deg"], own["localised"]) << own.dump();
  // The same with the depth sent at half resolution (a quarter of the bytes): as many fixes
  // within one in ten, all of them within 5 cm and 3 degrees.
  const nlohmann::json half = relocalise(path("s0"), "reloc0-half.log", "2");
  EXPECT_GE(half["localised"].get<int>(), own["localised"].get<int>() * 9 / 10) << half.dump();
  EXPECT_EQ(half["within_5cm_3deg"], half["localised"]) << half.dump();
  const nlohmann::json other = relocalise(path("s1"), "reloc1.log");
  EXPECT_EQ(other.value("wrong_over_25cm_5deg", 0), 0) << other.dump();

  // The clinician reads the rooms and the terrain the device mapped.
  httplib::Client client("127.0.0.1", port);
  client.set_bearer_token_auth(LastLine(clinician.out).c_str());
  auto maps = client.Get("/v1/maps");
  ASSERT_TRUE(maps);
  api::v1::MapList list;
  EXO_ASSERT_OK(api::FromJson(maps->body, &list));
  ASSERT_EQ(list.maps_size(), 1);
  auto rooms = client.Get("/v1/maps/" + std::to_string(list.maps(0).id()) + "/rooms");
  ASSERT_TRUE(rooms);
  api::v1::RoomList room_list;
  EXO_ASSERT_OK(api::FromJson(rooms->body, &room_list)) << rooms->body;
  ASSERT_EQ(room_list.rooms_size(), 1);
  EXPECT_EQ(room_list.rooms(0).label(), "living_room");
  auto terrain = client.Get(room_list.rooms(0).terrain_url() + "&layer=traversability&step=0.1");
  ASSERT_TRUE(terrain);
  EXPECT_EQ(terrain->status, 200);
  EXPECT_EQ(terrain->get_header_value("Content-Type"), "image/png");
  // ... and may not upload.
  auto refused = client.Post("/v1/sessions", R"({"map_name":"flat"})", "application/json");
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 403);

  // A second unit pushes its own session 1, which the server stores as its session 2: the
  // commit's rooms and poses must name the server's session, not the unit's.
  ASSERT_EQ(run({"map", "--dataset", path("s1"), "--db", path("device2.db"), "--map", "flat",
                 "--rgbd-sensor", "rgbd_d435i", "--poses", "groundtruth", "--quiet"},
                "map2.log")
                .exit_code,
            0);
  std::vector<std::string> push_second = push;
  push_second[2] = path("device2.db");
  const testing::CommandResult pushed_second = run(push_second, "push3.log");
  ASSERT_EQ(pushed_second.exit_code, 0) << pushed_second.out;
  const nlohmann::json third = nlohmann::json::parse(pushed_second.out);
  EXPECT_NE(third["remote_session_id"], first["remote_session_id"]);
  EXPECT_GT(third["version_id"].get<int64_t>(), first["version_id"].get<int64_t>());

  EXPECT_EQ(server.StopWith(SIGTERM), 0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace exo
