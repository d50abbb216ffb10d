// Byte flips (issue 4): one flipped byte in a copy of a cleanly closed store -- in the 100-byte
// SQLite header, in table b-tree pages, inside blob payloads (on a leaf page and on an overflow
// page) -- must make OpenSqliteMapStore refuse the file naming it as corrupt, or Check(kFull)
// report it, or reading the damaged blob fail with DataLoss; a flip SQLite ignores must be
// harmless (everything reads back unchanged). Never a crash (ASan runs this too). Also runs
// `exosense db check` on damaged copies when the binary is built.
#include <sqlite3.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "storage/map_store.h"
#include "tests/store_reliability.h"
#include "tests/store_test_data.h"
#include "tests/subprocess.h"

namespace exo::testing {
namespace {

namespace fs = std::filesystem;
using storage::CheckLevel;
using storage::KeyframeRecord;
using storage::MapStore;
using storage::VersionRecord;

// What a pristine store holds, to tell a harmless flip from undetected damage.
struct StoreContent {
  int64_t map_id = 0;
  std::map<int64_t, std::string> versions;  // id -> fingerprint.
  std::map<int64_t, std::string> images;    // keyframe id -> colour bytes + depth bytes.
};

StatusOr<StoreContent> ReadContent(MapStore* store, const std::string& map_name) {
  StoreContent content;
  EXO_ASSIGN_OR_RETURN(storage::MapSummary map, store->FindMap(map_name));
  content.map_id = map.id;
  EXO_ASSIGN_OR_RETURN(std::vector<VersionRecord> versions, store->ListVersions(map.id));
  std::vector<KeyframeRecord> keyframes;  // Of every version (later sessions are pending).
  for (const VersionRecord& v : versions) {
    EXO_ASSIGN_OR_RETURN(content.versions[v.id], VersionFingerprint(store, map.id, v.id));
    EXO_ASSIGN_OR_RETURN(std::vector<KeyframeRecord> of_version,
                         store->ListKeyframes(map.id, v.id));
    keyframes.insert(keyframes.end(), of_version.begin(), of_version.end());
  }
  for (const KeyframeRecord& k : keyframes) {
    EXO_ASSIGN_OR_RETURN(core::EncodedImage color,
                         store->GetKeyframeImage(map.id, k.id, storage::ImageKind::kColor));
    EXO_ASSIGN_OR_RETURN(core::EncodedImage depth,
                         store->GetKeyframeImage(map.id, k.id, storage::ImageKind::kDepth));
    content.images[k.id] = color.bytes + "|" + depth.bytes;
  }
  return content;
}

bool SameContent(const StoreContent& a, const StoreContent& b) {
  return a.map_id == b.map_id && a.versions == b.versions && a.images == b.images;
}

// How a store copy with one flipped byte behaved.
enum class FlipOutcome {
  kRefusedCorrupt,  // OpenSqliteMapStore failed with DataLoss naming the file as corrupt.
  kRefusedOther,    // OpenSqliteMapStore failed otherwise, naming the file.
  kCheckReports,    // Opened; Check(kFull) reported problems.
  kReadFails,       // Opened and checked clean, but reading content failed with DataLoss.
  kHarmless,        // Opened, checked clean, and every version and image reads back unchanged.
  kUndetected,      // Opened, checked clean, but content differs: damage nobody reported.
  kBadError,        // A failure without the file's name or a clear code.
};

const char* FlipOutcomeName(FlipOutcome outcome) {
  switch (outcome) {
    case FlipOutcome::kRefusedCorrupt:
      return "refused-corrupt";
    case FlipOutcome::kRefusedOther:
      return "refused-other";
    case FlipOutcome::kCheckReports:
      return "check-reports";
    case FlipOutcome::kReadFails:
      return "read-fails";
    case FlipOutcome::kHarmless:
      return "harmless";
    case FlipOutcome::kUndetected:
      return "undetected";
    case FlipOutcome::kBadError:
      return "bad-error";
  }
  return "?";
}

class ByteFlipTest : public StoreReliabilityTest {
 protected:
  static constexpr char kMap[] = "flipped";

  void SetUp() override {
    StoreReliabilityTest::SetUp();
    pristine_ = Path("pristine.db");
    {
      StatusOr<std::unique_ptr<MapStore>> store = storage::OpenSqliteMapStore(pristine_);
      EXO_ASSERT_OK(store);
      // Two sessions of small keyframes (blobs inside b-tree leaf pages) and one keyframe whose
      // 9 KB colour image spills into overflow pages.
      for (int i = 0; i < 2; ++i) {
        StatusOr<std::pair<int64_t, int64_t>> written =
            WriteSession(store->get(), kMap, 2, ChunkShape{});
        EXO_ASSERT_OK(written);
        small_sessions_.push_back(written->first);
      }
      StatusOr<std::pair<int64_t, int64_t>> big = WriteSession(
          store->get(), kMap, 1,
          ChunkShape{.keyframes_per_chunk = 1, .color_bytes = 9000, .depth_bytes = 1024});
      EXO_ASSERT_OK(big);
      big_session_ = big->first;
      StatusOr<StoreContent> content = ReadContent(store->get(), kMap);
      EXO_ASSERT_OK(content);
      content_ = *std::move(content);
    }
    // Closing the last connection checkpoints the WAL into the file and deletes it. If a -wal
    // file remained (another process holding the store, a persistent-WAL setting), a copy of the
    // main file alone would miss the newest transactions: fold it in explicitly then.
    const std::string wal = pristine_ + "-wal";
    if (fs::exists(wal) && fs::file_size(wal) > 0) {
      sqlite3* db = nullptr;
      ASSERT_EQ(sqlite3_open_v2(pristine_.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
      const int rc =
          sqlite3_wal_checkpoint_v2(db, "main", SQLITE_CHECKPOINT_TRUNCATE, nullptr, nullptr);
      sqlite3_close(db);
      ASSERT_EQ(rc, SQLITE_OK);
    }
    ASSERT_TRUE(!fs::exists(wal) || fs::file_size(wal) == 0) << "the WAL was not folded in";
    pristine_bytes_ = ReadFile(pristine_);
    // Page size: header bytes 16-17, big-endian (1 means 65536).
    ASSERT_GE(pristine_bytes_.size(), 100u);
    page_size_ = (static_cast<uint8_t>(pristine_bytes_[16]) << 8) |
                 static_cast<uint8_t>(pristine_bytes_[17]);
    if (page_size_ == 1) page_size_ = 65536;
    ASSERT_EQ(pristine_bytes_.size() % page_size_, 0u);
  }

  // A copy of the pristine file with byte `offset` XORed with `mask`.
  std::string FlippedCopy(const std::string& name, size_t offset, uint8_t mask = 0xFF) {
    std::string bytes = pristine_bytes_;
    bytes[offset] = static_cast<char>(static_cast<uint8_t>(bytes[offset]) ^ mask);
    const std::string path = Path(name);
    fs::remove(path + "-wal");
    fs::remove(path + "-shm");
    WriteFile(path, bytes);
    return path;
  }

  // Opens the copy read-write as a server would and classifies what happens. Never crashes is
  // the implicit assertion (ASan runs this too).
  FlipOutcome Classify(const std::string& path, std::string* detail) {
    StatusOr<std::unique_ptr<MapStore>> opened = storage::OpenSqliteMapStore(path);
    if (!opened.ok()) {
      *detail = opened.status().ToString();
      if (opened.status().message().find(path) == std::string::npos) return FlipOutcome::kBadError;
      if (opened.status().code() == StatusCode::kDataLoss &&
          opened.status().message().find("corrupt") != std::string::npos) {
        return FlipOutcome::kRefusedCorrupt;
      }
      return FlipOutcome::kRefusedOther;
    }
    const std::vector<std::string> problems = CheckProblems(opened->get(), CheckLevel::kFull);
    if (!problems.empty()) {
      *detail = problems.front();
      return FlipOutcome::kCheckReports;
    }
    StatusOr<StoreContent> content = ReadContent(opened->get(), kMap);
    if (!content.ok()) {
      *detail = content.status().ToString();
      return content.status().code() == StatusCode::kDataLoss ? FlipOutcome::kReadFails
                                                              : FlipOutcome::kBadError;
    }
    return SameContent(*content, content_) ? FlipOutcome::kHarmless : FlipOutcome::kUndetected;
  }

  // Pages of the b-tree `name` (a table or index) in the pristine file, by dbstat.
  std::vector<int64_t> PagesOf(const std::string& name, const std::string& page_type) {
    std::vector<int64_t> pages;
    sqlite3* db = nullptr;
    EXPECT_EQ(sqlite3_open_v2(pristine_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(
                  db, "SELECT pageno FROM dbstat WHERE name = ? AND pagetype = ? ORDER BY pageno",
                  -1, &stmt, nullptr),
              SQLITE_OK)
        << sqlite3_errmsg(db);
    sqlite3_bind_text(stmt, 1, name.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(stmt, 2, page_type.c_str(), -1, SQLITE_TRANSIENT);
    while (sqlite3_step(stmt) == SQLITE_ROW) pages.push_back(sqlite3_column_int64(stmt, 0));
    sqlite3_finalize(stmt);
    sqlite3_close(db);
    return pages;
  }

  // The store's id of keyframe (session_id, seq), found by its colour image's marker; -1 if none.
  int64_t KeyframeWithColor(int64_t session_id, int32_t seq) const {
    const std::string marker = testing::PayloadBytes("color", session_id, seq, 0);
    for (const auto& [id, bytes] : content_.images) {
      if (bytes.compare(0, marker.size(), marker) == 0) return id;
    }
    return -1;
  }

  std::string pristine_;
  std::string pristine_bytes_;
  size_t page_size_ = 4096;
  StoreContent content_;
  std::vector<int64_t> small_sessions_;
  int64_t big_session_ = 0;
};

TEST_F(ByteFlipTest, PristineCopyIsSound) {
  // The baseline the other tests rely on: an unflipped copy opens (also read-only, as
  // `exosense db check` does, without a -wal file present) and checks clean.
  const std::string path = FlippedCopy("copy.db", 0, 0x00);
  std::string detail;
  EXPECT_EQ(Classify(path, &detail), FlipOutcome::kHarmless) << detail;
  storage::SqliteMapStoreOptions read_only;
  read_only.read_only = true;
  const std::string again = FlippedCopy("copy-ro.db", 0, 0x00);
  StatusOr<std::unique_ptr<MapStore>> store = storage::OpenSqliteMapStore(again, read_only);
  EXO_ASSERT_OK(store);
  const std::vector<std::string> problems = CheckProblems(store->get(), CheckLevel::kFull);
  EXPECT_TRUE(problems.empty()) << Join(problems);
}

TEST_F(ByteFlipTest, DamagedMagicIsRefusedAsCorrupt) {
  // "SQLite format 3\0": any change makes the file "not a database" (SQLITE_NOTADB).
  for (size_t offset : {0, 6, 14, 15}) {
    SCOPED_TRACE("offset " + std::to_string(offset));
    const std::string path = FlippedCopy("magic.db", offset);
    for (bool read_only : {false, true}) {
      storage::SqliteMapStoreOptions options;
      options.read_only = read_only;
      StatusOr<std::unique_ptr<MapStore>> store = storage::OpenSqliteMapStore(path, options);
      ASSERT_FALSE(store.ok()) << "opened a file without the SQLite magic";
      EXPECT_EQ(store.status().code(), StatusCode::kDataLoss) << store.status().ToString();
      EXPECT_NE(store.status().message().find("corrupt"), std::string::npos)
          << store.status().ToString();
      EXPECT_NE(store.status().message().find(path), std::string::npos)
          << store.status().ToString();
    }
  }
}

// Header flips that SQLite reports as internal errors rather than corruption: the schema format
// number (byte 47: "unsupported file format") and impossible schema versions in user_version
// (bytes 60-63: negative, 0 or 1 while the tables are at the current version). The store turns
// them into a "corrupt" error naming the file; SchemaHeaderDamageIsRefusedNamingTheFile checks
// that, so the sweep below leaves them out.
struct HeaderFlip {
  size_t offset;
  uint8_t mask;
};
// The user_version flips turn the current schema version (4) into 0 and 1.
const HeaderFlip kKnownBadHeaderFlips[] = {{47, 0xFF}, {60, 0xFF}, {63, 0x04}, {63, 0x05}};

TEST_F(ByteFlipTest, HeaderFieldFlipsAreRefusedReportedOrHarmless) {
  // Bytes 16-99 of the header: page size, format versions, counters, schema cookie, encoding,
  // user_version (the schema version), application_id (marks a map store), reserved space.
  // SQLite ignores some of them by design (e.g. the "version-valid-for" number), so a flip may be
  // harmless -- but then every version and image must read back unchanged.
  std::map<std::string, int> outcomes;
  for (size_t offset = 16; offset < 100; ++offset) {
    if (offset == 47 || offset == 60) continue;  // kKnownBadHeaderFlips.
    SCOPED_TRACE("header offset " + std::to_string(offset));
    std::string detail;
    const FlipOutcome outcome = Classify(FlippedCopy("header.db", offset), &detail);
    ++outcomes[FlipOutcomeName(outcome)];
    EXPECT_TRUE(outcome != FlipOutcome::kUndetected && outcome != FlipOutcome::kBadError)
        << FlipOutcomeName(outcome) << ": " << detail;
  }
  std::string summary;
  for (const auto& [name, count] : outcomes) summary += " " + name + "=" + std::to_string(count);
  std::printf("[header flips]%s\n", summary.c_str());
}

TEST_F(ByteFlipTest, SchemaHeaderDamageIsRefusedNamingTheFile) {
  for (const HeaderFlip& flip : kKnownBadHeaderFlips) {
    SCOPED_TRACE("header offset " + std::to_string(flip.offset) + " mask " +
                 std::to_string(flip.mask));
    std::string detail;
    const FlipOutcome outcome = Classify(FlippedCopy("header.db", flip.offset, flip.mask), &detail);
    EXPECT_EQ(outcome, FlipOutcome::kRefusedCorrupt) << FlipOutcomeName(outcome) << ": " << detail;
    std::printf("[schema header flip %zu^0x%02x] %s: %s\n", flip.offset, flip.mask,
                FlipOutcomeName(outcome), detail.c_str());
  }
}

TEST_F(ByteFlipTest, TablePageHeaderFlipsAreDetected) {
  // The b-tree page header of a table leaf: page type (offset 0), cell count (3-4) and start of
  // the cell content area (5-6). SQLite's quick_check on open, or integrity_check, must see it.
  int flips = 0;
  for (const char* table : {"keyframes", "versions", "version_keyframes", "blobs", "sessions"}) {
    const std::vector<int64_t> pages = PagesOf(table, "leaf");
    ASSERT_FALSE(pages.empty()) << table << " has no leaf page (dbstat missing?)";
    const int64_t page = pages.front();
    ASSERT_GT(page, 1);  // Page 1 has the file header before its b-tree header.
    for (size_t header_offset : {0, 3, 4, 5}) {
      SCOPED_TRACE(std::string(table) + " page " + std::to_string(page) + " header byte " +
                   std::to_string(header_offset));
      const size_t offset = static_cast<size_t>(page - 1) * page_size_ + header_offset;
      std::string detail;
      const FlipOutcome outcome = Classify(FlippedCopy("page.db", offset), &detail);
      EXPECT_TRUE(outcome == FlipOutcome::kRefusedCorrupt || outcome == FlipOutcome::kCheckReports)
          << FlipOutcomeName(outcome) << ": " << detail;
      ++flips;
    }
  }
  EXPECT_EQ(flips, 20);
}

TEST_F(ByteFlipTest, RandomFlipsInTablePagesNeverCrash) {
  // Bytes anywhere in the tables' pages (cells, pointers, free space). Damage inside a row's
  // plain columns (a pose, a timestamp) cannot be detected by any check -- rows carry no
  // checksums -- so "undetected" is allowed here; what is asserted is that every outcome is a
  // Status (no crash, no sanitizer report) and errors name the file.
  std::vector<int64_t> pages;
  for (const char* table : {"keyframes", "versions", "version_keyframes", "version_parents",
                            "sessions", "session_chunks", "sqlite_schema", "blobs"}) {
    for (const char* type : {"leaf", "internal"}) {
      for (int64_t page : PagesOf(table, type)) pages.push_back(page);
    }
  }
  ASSERT_GE(pages.size(), 8u);
  std::mt19937 rng(7);
  std::uniform_int_distribution<size_t> pick_page(0, pages.size() - 1);
  std::uniform_int_distribution<size_t> pick_byte(0, 65535);
  std::uniform_int_distribution<int> pick_bit(0, 7);
  std::map<std::string, int> outcomes;
  for (int i = 0; i < 40; ++i) {
    const int64_t page = pages[pick_page(rng)];
    const size_t offset = static_cast<size_t>(page - 1) * page_size_ + pick_byte(rng) % page_size_;
    SCOPED_TRACE("offset " + std::to_string(offset) + " (page " + std::to_string(page) + ")");
    std::string detail;
    const FlipOutcome outcome = Classify(
        FlippedCopy("random.db", offset, static_cast<uint8_t>(1u << pick_bit(rng))), &detail);
    ++outcomes[FlipOutcomeName(outcome)];
    EXPECT_NE(outcome, FlipOutcome::kBadError) << detail;
  }
  std::string summary;
  for (const auto& [name, count] : outcomes) summary += " " + name + "=" + std::to_string(count);
  std::printf("[random page flips]%s\n", summary.c_str());
}

TEST_F(ByteFlipTest, FlippedBlobPayloadIsDataLossOnRead) {
  // A blob's bytes are opaque to SQLite's checks; only the store's content hash sees the flip.
  // One colour image inside a leaf page, and one in an overflow page of the 9 KB image.
  struct Case {
    int64_t session;
    int32_t seq;
    size_t into_payload;  // Bytes after the payload's first byte.
  };
  const std::vector<Case> cases = {{small_sessions_[1], 4, 700}, {big_session_, 0, 6500}};
  for (const Case& c : cases) {
    SCOPED_TRACE("session " + std::to_string(c.session) + " seq " + std::to_string(c.seq));
    const std::string marker = testing::PayloadBytes("color", c.session, c.seq, 0);
    const size_t at = pristine_bytes_.find(marker);
    ASSERT_NE(at, std::string::npos) << "payload marker not in the file";
    ASSERT_EQ(pristine_bytes_.find(marker, at + 1), std::string::npos) << "marker twice";
    const int64_t keyframe = KeyframeWithColor(c.session, c.seq);
    ASSERT_GT(keyframe, 0);
    // Where byte `into_payload` of the image sits: the 9 KB one continues on overflow pages, so
    // find it by content (16 bytes from there on are unique noise).
    const std::string tail = testing::PayloadBytes("color", c.session, c.seq, c.into_payload + 16)
                                 .substr(c.into_payload);
    const size_t offset = pristine_bytes_.find(tail);
    ASSERT_NE(offset, std::string::npos) << "payload byte not found in the file";
    if (c.into_payload > page_size_) {
      EXPECT_NE(offset / page_size_, at / page_size_) << "expected the byte on an overflow page";
    }
    const std::string path = FlippedCopy("blob.db", offset, 0x10);

    StatusOr<std::unique_ptr<MapStore>> opened = storage::OpenSqliteMapStore(path);
    EXO_ASSERT_OK(opened);  // The structure is intact.
    MapStore* store = opened->get();
    const std::vector<std::string> problems = CheckProblems(store, CheckLevel::kFull);
    ASSERT_EQ(problems.size(), 1u) << Join(problems);
    EXPECT_NE(problems[0].find("does not match its hash"), std::string::npos) << problems[0];

    StatusOr<core::EncodedImage> image =
        store->GetKeyframeImage(content_.map_id, keyframe, storage::ImageKind::kColor);
    ASSERT_FALSE(image.ok()) << "served a damaged image";
    EXPECT_EQ(image.status().code(), StatusCode::kDataLoss) << image.status().ToString();
    EXPECT_NE(image.status().message().find("corrupt"), std::string::npos);
    // Nothing else is affected: the depth image of that keyframe and every other image read.
    EXPECT_TRUE(
        store->GetKeyframeImage(content_.map_id, keyframe, storage::ImageKind::kDepth).ok());
    for (const auto& [id, bytes] : content_.images) {
      if (id == keyframe) continue;
      StatusOr<core::EncodedImage> other =
          store->GetKeyframeImage(content_.map_id, id, storage::ImageKind::kColor);
      EXO_ASSERT_OK(other) << "keyframe " << id << ": " << other.status().ToString();
      EXPECT_EQ(other->bytes + "|", bytes.substr(0, other->bytes.size() + 1));
    }
    // The versions themselves are unchanged.
    for (const auto& [id, fingerprint] : content_.versions) {
      StatusOr<std::string> now = VersionFingerprint(store, content_.map_id, id);
      EXO_ASSERT_OK(now);
      EXPECT_EQ(*now, fingerprint);
    }
  }
}

// Broken indexes: the b-trees stay well formed, so SQLite's quick_check passes them, but an index
// no longer matches its table (queries through it return wrong or missing rows). The default check
// (integrity_check) finds them, and `serve` refuses the store.
TEST_F(ByteFlipTest, BrokenIndexesAreFoundByTheDefaultCheckAndServeRefusesTheStore) {
  // Each index with entries, and its first leaf page that holds some.
  std::vector<std::pair<std::string, int64_t>> indexes;
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open_v2(pristine_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
    sqlite3_stmt* stmt = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db,
                                 "SELECT name, min(pageno) FROM dbstat WHERE pagetype = 'leaf' AND "
                                 "ncell > 0 AND name IN (SELECT name FROM sqlite_master WHERE "
                                 "type = 'index') GROUP BY name ORDER BY name",
                                 -1, &stmt, nullptr),
              SQLITE_OK)
        << sqlite3_errmsg(db);
    while (sqlite3_step(stmt) == SQLITE_ROW) {
      indexes.emplace_back(reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0)),
                           sqlite3_column_int64(stmt, 1));
    }
    sqlite3_finalize(stmt);
    sqlite3_close(db);
  }
  std::string quick_blind;  // A copy whose damage quick_check does not see.
  int flips = 0;
  for (const auto& [index, page] : indexes) {
    // The page's last byte: the end of its first cell, the row id its key points to.
    const size_t offset = static_cast<size_t>(page) * page_size_ - 1;
    const std::string path = FlippedCopy("index-" + std::to_string(flips++) + ".db", offset, 0x01);
    StatusOr<std::unique_ptr<MapStore>> store = storage::OpenSqliteMapStore(path);
    if (!store.ok()) continue;  // Refused on open: as good.
    const std::vector<std::string> problems = CheckProblems(store->get(), CheckLevel::kIntegrity);
    EXPECT_FALSE(problems.empty()) << index << ": the default check passed a broken index";
    if (CheckProblems(store->get(), CheckLevel::kQuick).empty() && quick_blind.empty()) {
      quick_blind = path;
    }
  }
  EXPECT_GE(flips, 5);
  ASSERT_FALSE(quick_blind.empty()) << "no index damage that quick_check misses (the point)";

  const std::string binary = std::string(EXO_BINARY_DIR) + "/bin/exosense";
  if (!fs::exists(binary)) GTEST_SKIP() << binary << " is not built";
  const std::string log = Path("index-cli.log");
  const testing::CommandResult check =
      testing::RunCommand({binary, "db", "check", "--db", quick_blind}, log);
  EXPECT_EQ(check.exit_code, 1) << check.out;
  EXPECT_NE(check.out.find("integrity_check"), std::string::npos) << check.out;
  // The faster mode is there, and says it is blind to this.
  EXPECT_EQ(
      testing::RunCommand({binary, "db", "check", "--quick", "--db", quick_blind}, log).exit_code,
      0);
  fs::remove(log);
  const testing::CommandResult serve =
      testing::RunCommand({binary, "serve", "--db", quick_blind, "--port", "0"}, log);
  EXPECT_EQ(serve.exit_code, 1) << serve.out;
  const std::string err = ReadFile(log);
  EXPECT_NE(err.find("is damaged, not serving it"), std::string::npos) << err;
  EXPECT_NE(err.find("exosense db check"), std::string::npos) << err;
}

TEST_F(ByteFlipTest, DbCheckCliReportsDamage) {
  const std::string binary = std::string(EXO_BINARY_DIR) + "/bin/exosense";
  if (!fs::exists(binary)) GTEST_SKIP() << binary << " is not built";
  const std::string log = Path("cli.log");
  const std::string pristine = FlippedCopy("cli-pristine.db", 0, 0x00);
  const testing::CommandResult clean =
      testing::RunCommand({binary, "db", "check", "--db", pristine, "--full"}, log);
  if (clean.exit_code == 2) GTEST_SKIP() << "this exosense has no `db check`: " << ReadFile(log);
  ASSERT_EQ(clean.exit_code, 0) << clean.out << ReadFile(log);

  // A flipped blob: the store opens, the full check reports it, exit code 1.
  const std::string marker = testing::PayloadBytes("color", small_sessions_[0], 1, 0);
  const size_t at = pristine_bytes_.find(marker);
  ASSERT_NE(at, std::string::npos);
  const std::string blob = FlippedCopy("cli-blob.db", at + 300, 0x01);
  const testing::CommandResult blob_check =
      testing::RunCommand({binary, "db", "check", "--db", blob, "--full"}, log);
  EXPECT_EQ(blob_check.exit_code, 1) << blob_check.out;
  EXPECT_NE(blob_check.out.find("corrupt"), std::string::npos) << blob_check.out;
  EXPECT_NE(blob_check.out.find("does not match its hash"), std::string::npos) << blob_check.out;

  // A damaged header: the store cannot be opened at all; the error says so on stderr.
  fs::remove(log);
  const std::string magic = FlippedCopy("cli-magic.db", 3);
  const testing::CommandResult magic_check =
      testing::RunCommand({binary, "db", "check", "--db", magic}, log);
  EXPECT_EQ(magic_check.exit_code, 1) << magic_check.out;
  const std::string err = ReadFile(log);
  EXPECT_NE((magic_check.out + err).find("corrupt"), std::string::npos) << magic_check.out << err;
}

}  // namespace
}  // namespace exo::testing
