#include "clients/cli/flags.h"

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::cli {
namespace {

struct Fixture {
  std::string db;
  double distance = 0.3;
  int port = 8080;
  bool json = false;
  FlagSet flags{"map", "summary"};
  Fixture() {
    flags.AddString("db", &db, "store", true);
    flags.AddDouble("distance", &distance, "metres");
    flags.AddInt("port", &port, "port");
    flags.AddBool("json", &json, "json");
  }
};

TEST(FlagSetTest, ParsesBothSpellingsAndBools) {
  Fixture f;
  EXO_ASSERT_OK(f.flags.Parse({"--db", "a.db", "--distance=0.5", "--port", "0", "--json"}));
  EXPECT_EQ(f.db, "a.db");
  EXPECT_DOUBLE_EQ(f.distance, 0.5);
  EXPECT_EQ(f.port, 0);
  EXPECT_TRUE(f.json);
}

TEST(FlagSetTest, ErrorsNameTheFlag) {
  {
    Fixture f;
    const Status s = f.flags.Parse({"--db", "x", "--bogus", "1"});
    EXPECT_NE(s.message().find("--bogus"), std::string::npos) << s.message();
  }
  {
    Fixture f;
    const Status s = f.flags.Parse({"--distance", "0.5"});
    EXPECT_NE(s.message().find("--db"), std::string::npos) << s.message();
  }
  {
    Fixture f;
    const Status s = f.flags.Parse({"--db", "x", "--distance", "far"});
    EXPECT_NE(s.message().find("--distance"), std::string::npos) << s.message();
  }
  {
    Fixture f;
    const Status s = f.flags.Parse({"--db", "x", "--port", "80.5"});
    EXPECT_FALSE(s.ok());
  }
  {
    Fixture f;
    EXPECT_FALSE(f.flags.Parse({"--db"}).ok());
    EXPECT_FALSE(f.flags.Parse({"positional"}).ok());
  }
}

TEST(FlagSetTest, HelpListsFlagsWithDefaults) {
  Fixture f;
  EXO_ASSERT_OK(f.flags.Parse({"--help"}));
  EXPECT_TRUE(f.flags.help_requested());
  const std::string usage = f.flags.Usage();
  EXPECT_NE(usage.find("--db VALUE"), std::string::npos);
  EXPECT_NE(usage.find("(required)"), std::string::npos);
  EXPECT_NE(usage.find("(default: 8080)"), std::string::npos);
}

TEST(ParseIdTest, TheWholeTextIsAPositiveIdOrTheKeyword) {
  const StatusOr<std::optional<int64_t>> id = ParseId("version", "12", "latest");
  EXO_ASSERT_OK(id);
  EXPECT_EQ(**id, 12);
  const StatusOr<std::optional<int64_t>> latest = ParseId("version", "latest", "latest");
  EXO_ASSERT_OK(latest);
  EXPECT_FALSE(latest->has_value());
  for (const char* bad :
       {"12abc", " 12", "+12", "0", "-1", "1 OR 1=1", "", "0x10", "1e3", "99999999999999999999"}) {
    const StatusOr<std::optional<int64_t>> parsed = ParseId("version", bad, "latest");
    ASSERT_FALSE(parsed.ok()) << "'" << bad << "' was taken as " << parsed->value_or(-1);
    EXPECT_NE(parsed.status().message().find("--version"), std::string::npos);
  }
}

}  // namespace
}  // namespace exo::cli
