// Load on the map server over HTTP/protobuf (issue 8 targets), with its own load generator:
//   A. relocalisation, 640x480 7-Scenes queries, map of 1,000 keyframes, 8 device clients:
//      closed loop (each sends the next query when the last is answered) and open loop (each at
//      --rate Hz), then open loop with the depth at half resolution; p50/p99 latency, throughput;
//   B. map summary (GET /v1/maps/{id}, 1,000 keyframes) and a room's terrain PNG: p50, one client;
//   C. mixed, --mixed-s seconds: 8 devices relocalising (open loop), 2 clinicians browsing, 1
//      device uploading a session; every error counted.
// The map: 7-Scenes RedKitchen frames 0-700, every 10th a keyframe at its ground-truth pose with
// its ORB features, padded to 1,000 with copies 20 m apart whose descriptors have 40 of 256 bits
// flipped (as bench/reloc_bench.cc); queries: frames 922-966, the revisit.
//   build/bench/exo_server_load [--mixed-s 300] [--phase-s 30] [--rate 2] [--reloc-slots CORES]
//                               [--json FILE]
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/place/features.h"
#include "pipeline/place/vocabulary.h"
#include "server/auth.h"
#include "server/map_server.h"
#include "storage/map_store.h"

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
const std::string kKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";
constexpr char kPb[] = "application/x-protobuf";

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

constexpr char kUsage[] =
    "usage: exo_server_load [--mixed-s 300] [--phase-s 30] [--rate 2] [--reloc-slots CORES] "
    "[--json FILE]";

[[noreturn]] void Die(const std::string& what) {
  std::fprintf(stderr, "exo_server_load: %s\n", what.c_str());
  std::exit(1);
}

// Latencies of one kind of request [ms], and its errors.
struct Series {
  std::mutex mutex;
  std::vector<double> ms;
  int64_t errors = 0;
  std::map<int, int64_t> statuses;
  void Add(double v, int status, bool ok) {
    std::lock_guard<std::mutex> lock(mutex);
    ms.push_back(v);
    ++statuses[status];
    if (!ok) ++errors;
  }
  nlohmann::json Summary(double seconds) {
    std::lock_guard<std::mutex> lock(mutex);
    std::vector<double> sorted = ms;
    std::sort(sorted.begin(), sorted.end());
    auto pct = [&](double p) {
      return sorted.empty() ? 0.0 : sorted[std::min(sorted.size() - 1, size_t(p * sorted.size()))];
    };
    nlohmann::json codes;
    for (const auto& [code, n] : statuses) codes[std::to_string(code)] = n;
    return {{"requests", sorted.size()},
            {"errors", errors},
            {"p50_ms", pct(0.50)},
            {"p90_ms", pct(0.90)},
            {"p99_ms", pct(0.99)},
            {"max_ms", sorted.empty() ? 0 : sorted.back()},
            {"per_s", sorted.size() / seconds},
            {"statuses", codes}};
  }
};

struct Fixture {
  fs::path dir;
  std::unique_ptr<storage::MapStore> store;
  int64_t map_id = 0, version_id = 0, keyframe_id = 0;
  std::vector<std::string> queries;       // RelocaliseRequest bytes.
  std::vector<std::string> half_queries;  // The same with the depth at half resolution.
  std::vector<std::string> devices, clinicians;
  std::string uploader, upload_jpeg;
};

// Builds the 1,000-keyframe map in a fresh store file.
void Build(Fixture* f, size_t keyframes) {
  f->dir = fs::temp_directory_path() / ("exo_server_load_" + std::to_string(::getpid()));
  fs::remove_all(f->dir);
  fs::create_directories(f->dir);
  auto store = storage::OpenSqliteMapStore((f->dir / "map.db").string());
  if (!store.ok()) Die(store.status().ToString());
  f->store = std::move(*store);
  StatusOr<pipeline::place::Vocabulary> vocabulary =
      pipeline::place::Vocabulary::Load(pipeline::place::DefaultVocabularyPath());
  pipeline::SequenceOptions so;
  so.tum_depth_scale_m = 1e-3;
  so.tum_intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 525, 525, 320, 240);
  StatusOr<pipeline::Sequence> sequence = pipeline::OpenSequence(kKitchen, so);
  if (!vocabulary.ok() || !sequence.ok()) Die("7-Scenes RedKitchen or the vocabulary is missing");
  const pipeline::SensorStream& stream = sequence->streams.front();
  auto camera = core::CreateCameraModel(*so.tum_intrinsics);
  struct Base {
    core::SE3 pose;
    std::vector<pipeline::place::Feature> features;
    std::string jpeg;
  };
  std::vector<Base> base;
  for (size_t i = 0; i <= 700; i += 10) {
    StatusOr<core::RgbdFrame> frame = pipeline::LoadRgbdFrame(stream, i);
    StatusOr<core::SE3> pose = core::InterpolatePose(sequence->groundtruth, frame->timestamp_s);
    auto features = pipeline::place::ExtractFeatures(frame->color, frame->depth,
                                                     frame->depth_scale_m, **camera, {});
    if (!frame.ok() || !pose.ok() || !features.ok()) Die("cannot read frame " + std::to_string(i));
    char name[64];
    std::snprintf(name, sizeof(name), "/rgb/frame-%06zu.color.jpg", i);
    base.push_back({*pose, std::move(*features), ReadFile(kKitchen + name)});
  }
  StatusOr<int64_t> session = f->store->BeginSession("home", {.device = "bench"});
  if (!session.ok()) Die(session.status().ToString());
  std::mt19937_64 rng(5);
  core::SessionChunk chunk;
  for (size_t k = 0; k < keyframes; ++k) {
    const Base& b = base[k % base.size()];
    const size_t copy = k / base.size();
    core::KeyframeData kf;
    kf.seq = static_cast<int32_t>(k);
    kf.timestamp_s = static_cast<double>(k);
    kf.T_world_body =
        core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(20.0 * copy, 0, 0)) * b.pose;
    kf.intrinsics = *so.tum_intrinsics;
    kf.color = {"jpeg", b.jpeg, 640, 480};
    std::vector<pipeline::place::Feature> features = b.features;
    if (copy > 0) {
      for (auto& feature : features) {
        for (int bit = 0; bit < 40; ++bit) {
          const int at = static_cast<int>(rng() % 256);
          feature.descriptor[at / 64] ^= 1ull << (at % 64);
        }
      }
    }
    kf.features = pipeline::place::EncodeFeatures(features);
    chunk.keyframes.push_back(std::move(kf));
    if (chunk.keyframes.size() == 50 || k + 1 == keyframes) {
      chunk.chunk_id = "c" + std::to_string(k);
      if (Status s = f->store->AppendChunk(*session, chunk); !s.ok()) Die(s.ToString());
      chunk = {};
    }
  }
  // One room with a 4 m x 4 m terrain grid at 2 cm (a step of 15 cm across the middle).
  core::GridMap grid(0.02, 200, 200, Eigen::Vector2d(-2, -2));
  grid.AddLayer("elevation", 0.0f);
  grid.AddLayer("variance", 1e-4f);
  for (int i = 100; i < 200; ++i) {
    for (int j = 0; j < 200; ++j) grid.layer("elevation")(i, j) = 0.15f;
  }
  core::RoomData room{.room_id = 0, .label = "kitchen", .floor = 0, .terrain = std::move(grid)};
  for (int32_t seq = 0; seq < 71; ++seq) room.keyframes.push_back({*session, seq});
  StatusOr<int64_t> version = f->store->CommitSession(*session, {.rooms = {room}});
  if (!version.ok()) Die(version.status().ToString());
  f->version_id = *version;
  f->map_id = f->store->FindMap("home")->id;
  f->keyframe_id = f->store->ListKeyframes(f->map_id, *version)->front().id;
  for (size_t i = 922; i <= 966; i += 4) {
    api::v1::RelocaliseRequest q;
    char name[64];
    std::snprintf(name, sizeof(name), "/rgb/frame-%06zu.color.jpg", i);
    q.set_color(ReadFile(kKitchen + name));
    std::snprintf(name, sizeof(name), "/depth/frame-%06zu.depth.png", i);
    q.set_depth(ReadFile(kKitchen + name));
    q.set_depth_scale_m(1e-3);
    *q.mutable_intrinsics() = api::ToProto(*so.tum_intrinsics);
    f->queries.push_back(api::ToBinary(q));
    const cv::Mat depth = cv::imread(kKitchen + name, cv::IMREAD_UNCHANGED);
    cv::Mat half;
    cv::resize(depth, half, depth.size() / 2, 0, 0, cv::INTER_NEAREST);
    std::vector<uint8_t> png;
    if (!cv::imencode(".png", half, png)) Die("cannot encode a half-resolution depth image");
    q.set_depth(std::string(png.begin(), png.end()));
    f->half_queries.push_back(api::ToBinary(q));
  }
  f->upload_jpeg = base.front().jpeg;
  auto token = [&](storage::TokenKind kind, const std::string& name) {
    const std::string t = server::GenerateToken();
    std::vector<std::string> homes;
    if (kind != storage::TokenKind::kAdmin) homes = {"home"};
    if (!f->store->CreateToken({name, kind, homes, server::HashToken(t)}).ok()) Die("token");
    return t;
  };
  for (int d = 0; d < 8; ++d) f->devices.push_back(token(storage::TokenKind::kDevice, "dev"));
  for (int c = 0; c < 2; ++c) f->clinicians.push_back(token(storage::TokenKind::kClinician, "cl"));
  f->uploader = token(storage::TokenKind::kDevice, "uploader");
}

std::unique_ptr<httplib::Client> Client(int port, const std::string& token) {
  auto c = std::make_unique<httplib::Client>("127.0.0.1", port);
  c->set_bearer_token_auth(token.c_str());
  c->set_read_timeout(30, 0);
  c->set_keep_alive(true);
  c->set_tcp_nodelay(true);
  return c;
}

double Since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Where a query's time goes on the server [ms], summed over queries.
struct ServerSide {
  std::mutex mutex;
  double elapsed = 0, wait = 0, decode = 0, localise = 0;
  int64_t n = 0;
  void Add(const api::v1::RelocaliseResult& r) {
    std::lock_guard<std::mutex> lock(mutex);
    elapsed += r.elapsed_ms();
    wait += r.wait_ms();
    decode += r.decode_ms();
    localise += r.localise_ms();
    ++n;
  }
  nlohmann::json Mean() {
    std::lock_guard<std::mutex> lock(mutex);
    const double k = n > 0 ? 1.0 / n : 0.0;
    return {{"elapsed_ms", elapsed * k},
            {"wait_ms", wait * k},
            {"decode_ms", decode * k},
            {"localise_ms", localise * k}};
  }
};

// One relocalisation; ok = 200 and localised on the true copy (the first 71 keyframes' area).
void Relocalise(httplib::Client* c, const Fixture& f, const std::vector<std::string>& queries,
                size_t q, Series* series, std::atomic<int64_t>* localised,
                ServerSide* server_side) {
  const auto t0 = Clock::now();
  auto r = c->Post("/v1/maps/" + std::to_string(f.map_id) + "/relocalise", {{"Accept", kPb}},
                   queries[q % queries.size()], kPb);
  const double ms = Since(t0);
  const bool ok = r && r->status == 200;
  if (ok) {
    api::v1::RelocaliseResult result;
    if (api::FromBinary(r->body, &result).ok()) {
      server_side->Add(result);
      if (result.localised() && result.t_world_body().tx() < 10.0) ++*localised;
    }
  }
  series->Add(ms, r ? r->status : 0, ok);
}

// Devices relocalising for `seconds`: closed loop (rate 0) or each at `rate` Hz.
nlohmann::json RelocalisationLoad(const Fixture& f, int port, double seconds, double rate,
                                  Series* series, const std::vector<std::string>& queries) {
  std::atomic<int64_t> localised{0};
  ServerSide server_side;
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  std::vector<std::thread> threads;
  for (size_t d = 0; d < f.devices.size(); ++d) {
    threads.emplace_back([&, d] {
      auto c = Client(port, f.devices[d]);
      std::mt19937 rng(static_cast<unsigned>(d));
      std::uniform_real_distribution<double> jitter(0.8, 1.2);
      auto next = Clock::now() + std::chrono::milliseconds(37 * d);
      for (size_t q = d; Clock::now() < end; ++q) {
        if (rate > 0) std::this_thread::sleep_until(next);
        Relocalise(c.get(), f, queries, q, series, &localised, &server_side);
        next += std::chrono::duration_cast<Clock::duration>(
            std::chrono::duration<double>(jitter(rng) / std::max(rate, 1e-9)));
      }
    });
  }
  for (auto& t : threads) t.join();
  nlohmann::json out = series->Summary(seconds);
  out["server_mean"] = server_side.Mean();
  out["localised_fraction"] =
      out["requests"].get<double>() > 0 ? localised / out["requests"].get<double>() : 0.0;
  return out;
}

}  // namespace
}  // namespace exo

int main(int argc, char** argv) {
  using namespace exo;
  double mixed_s = 300, phase_s = 30, rate = 2.0;
  int reloc_slots = server::DefaultConcurrency();
  std::string json_path;
  const auto number = [](const std::string& flag, const char* text) {
    char* end = nullptr;
    const double value = std::strtod(text, &end);
    if (end == text || *end != '\0' || !std::isfinite(value) || value < 0)
      Die(flag + " needs a non-negative number, not '" + text + "'");
    return value;
  };
  for (int i = 1; i < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--help") {
      std::printf("%s\n", kUsage);
      return 0;
    }
    if (i + 1 == argc) Die(flag + " needs a value\n" + kUsage);
    if (flag == "--mixed-s")
      mixed_s = number(flag, argv[i + 1]);
    else if (flag == "--phase-s")
      phase_s = number(flag, argv[i + 1]);
    else if (flag == "--rate")
      rate = number(flag, argv[i + 1]);
    else if (flag == "--reloc-slots")
      reloc_slots = std::max(1, static_cast<int>(number(flag, argv[i + 1])));
    else if (flag == "--json")
      json_path = argv[i + 1];
    else
      Die("unknown flag " + flag + "\n" + kUsage);
  }
  if (rate <= 0) Die("--rate must be above 0 Hz");
  Fixture f;
  const auto t_build = Clock::now();
  Build(&f, 1000);
  std::fprintf(stderr, "map of 1000 keyframes built in %.1f s\n", Since(t_build) / 1000);
  server::ServerOptions options;
  options.port = 0;
  options.rate_limit_per_s = 1e6;  // Phase B sends 1,000 requests/s from one clinician.
  options.max_concurrent_relocalisations = reloc_slots;
  server::MapServer server(f.store.get(), options);
  if (Status s = server.Start(); !s.ok()) Die(s.ToString());
  const int port = server.port();
  nlohmann::json report;
  report["hardware_threads"] = std::thread::hardware_concurrency();
  report["map_keyframes"] = 1000;
  report["relocalisation_slots"] = reloc_slots;
  {  // Warm: the first query loads the index.
    auto c = Client(port, f.devices[0]);
    const auto t0 = Clock::now();
    auto r = c->Post("/v1/maps/" + std::to_string(f.map_id) + "/relocalise", f.queries[0], kPb);
    if (!r || r->status != 200) Die("warm-up query failed");
    report["index_load_ms"] = Since(t0);
  }
  {
    Series s;
    report["A_closed_loop"] = RelocalisationLoad(f, port, phase_s, 0.0, &s, f.queries);
    std::fprintf(stderr, "A closed loop: %s\n", report["A_closed_loop"].dump().c_str());
  }
  {
    Series s;
    report["A_open_loop"] = RelocalisationLoad(f, port, phase_s, rate, &s, f.queries);
    report["A_open_loop"]["rate_hz_per_device"] = rate;
    std::fprintf(stderr, "A open loop: %s\n", report["A_open_loop"].dump().c_str());
  }
  {
    Series s;
    report["A_open_loop_half_depth"] =
        RelocalisationLoad(f, port, phase_s, rate, &s, f.half_queries);
    std::fprintf(stderr, "A open loop, depth at half resolution: %s\n",
                 report["A_open_loop_half_depth"].dump().c_str());
  }
  {
    auto c = Client(port, f.clinicians[0]);
    const std::string map = "/v1/maps/" + std::to_string(f.map_id);
    for (const auto& [name, path] : std::vector<std::pair<std::string, std::string>>{
             {"B_map_list", "/v1/maps"},
             {"B_map_detail_1000_keyframes", map},
             {"B_rooms", map + "/rooms"},
             {"B_terrain_png", map + "/rooms/0/terrain"},
             {"B_traversability_png", map + "/rooms/0/terrain?layer=traversability&step=0.1"}}) {
      Series s;
      const auto t0 = Clock::now();
      for (int i = 0; i < 200; ++i) {
        const auto t = Clock::now();
        auto r = c->Get(path, {{"Accept", kPb}});
        s.Add(Since(t), r ? r->status : 0, r && r->status == 200);
      }
      report[name] = s.Summary(Since(t0) / 1000);
      std::fprintf(stderr, "%s: %s\n", name.c_str(), report[name].dump().c_str());
    }
  }
  if (mixed_s > 0) {
    Series devices, browsing, upload;
    std::thread reloc([&] {
      report["C_mixed"]["relocalise"] =
          RelocalisationLoad(f, port, mixed_s, rate, &devices, f.queries);
    });
    std::vector<std::thread> clinicians;
    for (size_t k = 0; k < f.clinicians.size(); ++k) {
      clinicians.emplace_back([&, k] {
        auto c = Client(port, f.clinicians[k]);
        const std::string map = "/v1/maps/" + std::to_string(f.map_id);
        const std::vector<std::string> pages = {
            map,
            map + "/rooms",
            map + "/rooms/0/terrain",
            map + "/rooms/0/terrain?layer=traversability&step=0.12",
            map + "/versions",
            map + "/keyframes/" + std::to_string(f.keyframe_id) + "/image",
            map + "/versions/latest/trajectory"};
        const auto end = Clock::now() + std::chrono::duration<double>(mixed_s);
        for (size_t p = k; Clock::now() < end; ++p) {
          const auto t = Clock::now();
          auto r = c->Get(pages[p % pages.size()], {{"Accept", kPb}});
          browsing.Add(Since(t), r ? r->status : 0, r && r->status == 200);
          std::this_thread::sleep_for(std::chrono::milliseconds(500));
        }
      });
    }
    std::thread uploader([&] {
      auto c = Client(port, f.uploader);
      const auto end = Clock::now() + std::chrono::duration<double>(mixed_s);
      int sessions = 0;
      while (Clock::now() < end) {  // Sessions of 30 chunks x 10 keyframes, one chunk a second.
        api::v1::SessionCreate create;
        create.set_map_name("home");
        auto t = Clock::now();
        auto r = c->Post("/v1/sessions", {{"Accept", kPb}}, api::ToBinary(create), kPb);
        upload.Add(Since(t), r ? r->status : 0, r && r->status == 201);
        api::v1::Session session;
        if (!r || !api::FromBinary(r->body, &session).ok()) continue;
        for (int chunk = 0; chunk < 30 && Clock::now() < end; ++chunk) {
          api::v1::SessionChunk body;
          for (int k = 0; k < 10; ++k) {
            api::v1::KeyframeUpload* kf = body.add_keyframes();
            kf->set_seq(chunk * 10 + k);
            kf->set_timestamp_s(chunk + 0.1 * k);
            *kf->mutable_t_world_body() = api::ToProto(core::SE3());
            *kf->mutable_intrinsics() =
                api::ToProto(core::CameraIntrinsics::Pinhole(640, 480, 525, 525, 320, 240));
            kf->set_depth_scale_m(1e-3);
            kf->mutable_color()->set_codec("jpeg");
            kf->mutable_color()->set_data(f.upload_jpeg +
                                          std::to_string(sessions * 1000 + chunk * 10 + k));
          }
          t = Clock::now();
          auto a = c->Put(
              "/v1/sessions/" + std::to_string(session.id()) + "/chunks/c" + std::to_string(chunk),
              {{"Accept", kPb}}, api::ToBinary(body), kPb);
          upload.Add(Since(t), a ? a->status : 0, a && a->status == 200);
          std::this_thread::sleep_for(std::chrono::seconds(1));
        }
        t = Clock::now();
        auto done = c->Post("/v1/sessions/" + std::to_string(session.id()) + "/commit",
                            {{"Accept", kPb}}, api::ToBinary(api::v1::CommitRequest()), kPb);
        upload.Add(Since(t), done ? done->status : 0, done && done->status == 200);
        ++sessions;
      }
      report["C_mixed"]["upload_sessions_committed"] = sessions;
    });
    reloc.join();
    for (auto& t : clinicians) t.join();
    uploader.join();
    report["C_mixed"]["seconds"] = mixed_s;
    report["C_mixed"]["browse"] = browsing.Summary(mixed_s);
    report["C_mixed"]["upload"] = upload.Summary(mixed_s);
    report["C_mixed"]["errors"] = devices.errors + browsing.errors + upload.errors;
    std::fprintf(stderr, "C mixed: %s\n", report["C_mixed"].dump().c_str());
  }
  server.Stop();
  f.store.reset();
  fs::remove_all(f.dir);
  std::printf("%s\n", report.dump(2).c_str());
  if (!json_path.empty()) std::ofstream(json_path) << report.dump(2) << "\n";
  return 0;
}
