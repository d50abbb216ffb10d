// `exosense db` on real store files: each operation's output and exit code.
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include <sqlite3.h>

#include <gtest/gtest.h>

#include "clients/cli/commands.h"
#include "core/status_testing.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;

class DbCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("exo_db_cli_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    db_ = (dir_ / "map.db").string();
    auto store = storage::OpenSqliteMapStore(db_);
    EXO_ASSERT_OK(store);
    for (int s = 0; s < 2; ++s) {
      auto session = (*store)->BeginSession("home", {});
      core::SessionChunk chunk{.chunk_id = "c"};
      for (int i = 0; i < 3; ++i) {
        core::KeyframeData kf;
        kf.seq = i;
        kf.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(i, 0, 0));
        kf.intrinsics = core::CameraIntrinsics::Pinhole(64, 48, 50, 50, 32, 24);
        kf.color = {"jpeg", "colour-" + std::to_string(s) + std::to_string(i), 64, 48};
        chunk.keyframes.push_back(kf);
      }
      EXO_ASSERT_OK((*store)->AppendChunk(*session, chunk));
      if (s == 0) {
        EXO_ASSERT_OK((*store)->CommitSession(*session, {}));
      } else {
        EXO_ASSERT_OK((*store)->AbortSession(*session));
      }
    }
  }
  void TearDown() override { fs::remove_all(dir_); }

  int Run(std::vector<std::string> args) {
    out_.str("");
    err_.str("");
    return RunDbCommand(args, out_, err_);
  }

  fs::path dir_;
  std::string db_;
  std::ostringstream out_, err_;
};

TEST_F(DbCommandTest, CheckPassesOnASoundStoreAndFailsOnDamage) {
  ASSERT_EQ(Run({"check", "--db", db_, "--full"}), 0) << err_.str();
  EXPECT_NE(out_.str().find("ok (full check, 6 blobs hashed)"), std::string::npos) << out_.str();
  // Flip bytes of the keyframes table's root page (a b-tree page whatever else the schema adds).
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open_v2(db_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
    sqlite3_stmt* stmt = nullptr;
    sqlite3_prepare_v2(db, "SELECT rootpage FROM sqlite_master WHERE name = 'keyframes'", -1, &stmt,
                       nullptr);
    ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
    const std::streamoff page = sqlite3_column_int64(stmt, 0);
    sqlite3_finalize(stmt);
    sqlite3_close(db);
    std::fstream file(db_, std::ios::in | std::ios::out | std::ios::binary);
    const std::streamoff start = (page - 1) * 4096;
    for (std::streamoff offset = start; offset < start + 4096; offset += 97) {
      file.seekp(offset);
      file.put('\x5a');
    }
  }
  EXPECT_EQ(Run({"check", "--db", db_, "--full", "--json"}), 1) << out_.str() << err_.str();
  const std::string text = out_.str() + err_.str();
  EXPECT_NE(text.find("corrupt"), std::string::npos) << text;
}

TEST_F(DbCommandTest, GcPurgesTheAbortedSessionAndStatsReportBytesPerMetre) {
  ASSERT_EQ(Run({"gc", "--db", db_, "--json"}), 0) << err_.str();
  const auto gc = nlohmann::json::parse(out_.str());
  EXPECT_EQ(gc["sessions_purged"], 1);
  EXPECT_EQ(gc["blobs_removed"], 3);
  ASSERT_EQ(Run({"stats", "--db", db_, "--json"}), 0) << err_.str();
  const auto stats = nlohmann::json::parse(out_.str());
  ASSERT_EQ(stats["maps"].size(), 1u);
  EXPECT_DOUBLE_EQ(stats["maps"][0]["walked_m"].get<double>(), 2.0);
  EXPECT_EQ(stats["blob_count"], 3);
  ASSERT_EQ(Run({"stats", "--db", db_}), 0);
  EXPECT_NE(out_.str().find("MB/m"), std::string::npos) << out_.str();
}

TEST_F(DbCommandTest, BackupWritesAVerifiedCopyAndNeverOverwrites) {
  const std::string copy = (dir_ / "copy.db").string();
  ASSERT_EQ(Run({"backup", "--db", db_, copy}), 0) << err_.str();
  EXPECT_NE(out_.str().find("verified"), std::string::npos);
  ASSERT_EQ(Run({"check", "--db", copy}), 0) << out_.str() << err_.str();
  EXPECT_EQ(Run({"backup", "--db", db_, "--to", copy}), 1);
  EXPECT_NE(err_.str().find("already exists"), std::string::npos) << err_.str();
}

TEST_F(DbCommandTest, UsageErrorsNameTheProblem) {
  EXPECT_EQ(Run({}), 2);
  EXPECT_EQ(Run({"shrink", "--db", db_}), 2);
  EXPECT_NE(err_.str().find("unknown operation 'shrink'"), std::string::npos);
  EXPECT_EQ(Run({"backup", "--db", db_}), 2);
  EXPECT_EQ(Run({"check"}), 2);
  EXPECT_EQ(Run({"check", "--db", (dir_ / "missing.db").string()}), 1);
  EXPECT_NE(err_.str().find("does not exist"), std::string::npos) << err_.str();
}

}  // namespace
}  // namespace exo::cli
