#include "storage/internal/schema.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::storage::internal {
namespace {

namespace fs = std::filesystem;

std::string TempDb(const std::string& name) {
  const fs::path path =
      fs::temp_directory_path() / ("exo_schema_" + std::to_string(::getpid()) + name);
  fs::remove(path);
  return path.string();
}

TEST(SchemaTest, NewDatabaseReachesLatestVersion) {
  const std::string path = TempDb("new.db");
  auto db = Connection::Open(path, {});
  EXO_ASSERT_OK(db);
  EXO_ASSERT_OK(Migrate(&*db));
  EXPECT_EQ(*db->PragmaInt("user_version"), LatestSchemaVersion());
  EXPECT_EQ(*db->PragmaInt("application_id"), 0x45584F53);
  // Idempotent.
  EXO_ASSERT_OK(Migrate(&*db));
  EXPECT_EQ(*db->PragmaInt("user_version"), LatestSchemaVersion());
  fs::remove(path);
}

TEST(SchemaTest, LaterMigrationUpgradesAndKeepsData) {
  const std::string path = TempDb("upgrade.db");
  auto db = Connection::Open(path, {});
  EXO_ASSERT_OK(Migrate(&*db));
  EXO_ASSERT_OK(db->Exec("INSERT INTO maps (name, created_at) VALUES ('home', 1.0)"));
  std::vector<Migration> migrations = SchemaMigrations();
  const int next = LatestSchemaVersion() + 1;
  migrations.push_back({next, "add a column", "ALTER TABLE maps ADD COLUMN note TEXT DEFAULT 'x'"});
  EXO_ASSERT_OK(Migrate(&*db, migrations));
  EXPECT_EQ(*db->PragmaInt("user_version"), next);
  auto stmt = db->Prepare("SELECT name, note FROM maps");
  EXO_ASSERT_OK(stmt);
  ASSERT_TRUE(*stmt->Step());
  EXPECT_EQ(stmt->ColumnText(0), "home");
  EXPECT_EQ(stmt->ColumnText(1), "x");
  fs::remove(path);
}

TEST(SchemaTest, FailingMigrationRollsBack) {
  const std::string path = TempDb("fail.db");
  auto db = Connection::Open(path, {});
  EXO_ASSERT_OK(Migrate(&*db));
  std::vector<Migration> migrations = SchemaMigrations();
  migrations.push_back({LatestSchemaVersion() + 1, "broken",
                        "CREATE TABLE extra(x); INSERT INTO no_such_table VALUES (1)"});
  const Status status = Migrate(&*db, migrations);
  EXPECT_FALSE(status.ok());
  EXPECT_NE(status.message().find("broken"), std::string::npos) << status.message();
  EXPECT_EQ(*db->PragmaInt("user_version"), LatestSchemaVersion());
  auto stmt = db->Prepare("SELECT count(*) FROM sqlite_schema WHERE name = 'extra'");
  ASSERT_TRUE(*stmt->Step());
  EXPECT_EQ(stmt->ColumnInt(0), 0);
  fs::remove(path);
}

TEST(SchemaTest, NewerDatabaseIsRefusedUntouched) {
  const std::string path = TempDb("newer.db");
  auto db = Connection::Open(path, {});
  EXO_ASSERT_OK(db->Exec("PRAGMA user_version = 99"));
  const Status status = Migrate(&*db);
  EXPECT_EQ(status.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(status.message().find("99"), std::string::npos);
  EXPECT_EQ(*db->PragmaInt("user_version"), 99);
  fs::remove(path);
}

}  // namespace
}  // namespace exo::storage::internal
