#include "core/grid_map.h"

#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::core {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

TEST(GridMapTest, CreateRejectsBadGeometry) {
  const Eigen::Vector2d origin(0, 0);
  struct Case {
    double resolution;
    int size_x, size_y;
    const char* what;
  };
  const Case cases[] = {
      {0.0, 10, 10, "resolution_m"},
      {-0.1, 10, 10, "resolution_m"},
      {std::nan(""), 10, 10, "resolution_m"},
      {std::numeric_limits<double>::infinity(), 10, 10, "resolution_m"},
      {0.1, 0, 10, "size"},
      {0.1, 10, -3, "size"},
      {0.1, 20000, 20000, "exceeds"},  // 4e8 cells.
      {0.1, 100000001, 1, "exceeds"},
  };
  for (const Case& c : cases) {
    const StatusOr<GridMap> map = GridMap::Create(c.resolution, c.size_x, c.size_y, origin);
    ASSERT_FALSE(map.ok()) << c.resolution << " " << c.size_x << " " << c.size_y;
    EXPECT_EQ(map.status().code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(map.status().message(), HasSubstr(c.what));
  }
  EXPECT_FALSE(GridMap::Create(0.1, 10, 10, Eigen::Vector2d(std::nan(""), 0)).ok());
  // Exactly at the limit is allowed (no layer is allocated yet).
  EXO_EXPECT_OK(GridMap::Create(0.1, 10000, 10000, origin));
}

TEST(GridMapTest, CreateKeepsGeometry) {
  const StatusOr<GridMap> map = GridMap::Create(0.05, 40, 20, Eigen::Vector2d(-1.0, 2.0));
  EXO_ASSERT_OK(map);
  EXPECT_EQ(map->size_x(), 40);
  EXPECT_EQ(map->size_y(), 20);
  EXPECT_DOUBLE_EQ(map->resolution_m(), 0.05);
  EXPECT_TRUE(map->origin_m().isApprox(Eigen::Vector2d(-1.0, 2.0)));
  EXPECT_TRUE(map->LengthM().isApprox(Eigen::Vector2d(2.0, 1.0)));
  EXPECT_TRUE(map->LayerNames().empty());
}

TEST(GridMapTest, CellAtFollowsHalfOpenCells) {
  const GridMap map(0.5, 4, 3, Eigen::Vector2d(-1.0, 2.0));  // x in [-1, 1), y in [2, 3.5).
  EXPECT_EQ(map.CellAt({-1.0, 2.0}), Eigen::Vector2i(0, 0));
  EXPECT_EQ(map.CellAt({-0.51, 2.49}), Eigen::Vector2i(0, 0));
  EXPECT_EQ(map.CellAt({-0.5, 2.5}), Eigen::Vector2i(1, 1));
  EXPECT_EQ(map.CellAt({0.75, 3.4}), Eigen::Vector2i(3, 2));
  EXPECT_FALSE(map.CellAt({1.0, 2.0}).has_value());  // Upper edge belongs to no cell.
  EXPECT_FALSE(map.CellAt({0.0, 3.5}).has_value());
  EXPECT_FALSE(map.CellAt({-1.0001, 2.0}).has_value());
  EXPECT_FALSE(map.CellAt({0.0, 1.99}).has_value());
  EXPECT_FALSE(map.CellAt({std::nan(""), 2.5}).has_value());
  EXPECT_FALSE(map.CellAt({1e300, -1e300}).has_value());
}

TEST(GridMapTest, CellCenterIsInverseOfCellAt) {
  const GridMap map(0.1, 30, 20, Eigen::Vector2d(5.0, -3.0));
  EXPECT_TRUE(map.CellCenter({0, 0}).isApprox(Eigen::Vector2d(5.05, -2.95), 1e-15));
  EXPECT_TRUE(map.CellCenter({29, 19}).isApprox(Eigen::Vector2d(7.95, -1.05), 1e-15));
  EXPECT_TRUE(map.CellCenter({-1, 0}).isApprox(Eigen::Vector2d(4.95, -2.95), 1e-15));
  for (int i = 0; i < map.size_x(); ++i) {
    for (int j = 0; j < map.size_y(); ++j) {
      EXPECT_EQ(map.CellAt(map.CellCenter({i, j})), Eigen::Vector2i(i, j));
    }
  }
  EXPECT_TRUE(map.IsInside({29, 19}));
  EXPECT_FALSE(map.IsInside({30, 0}));
  EXPECT_FALSE(map.IsInside({0, -1}));
}

TEST(GridMapTest, LayersStoreValuesAndUnknowns) {
  GridMap map(0.5, 4, 3, Eigen::Vector2d(0.0, 0.0));
  map.AddLayer("elevation");
  map.AddLayer("variance", 0.25f);
  EXPECT_TRUE(map.HasLayer("elevation"));
  EXPECT_FALSE(map.HasLayer("traversability"));
  EXPECT_THAT(map.LayerNames(), ElementsAre("elevation", "variance"));
  EXPECT_EQ(map.layer("elevation").rows(), 4);
  EXPECT_EQ(map.layer("elevation").cols(), 3);
  EXPECT_EQ(map.CountKnown("elevation"), 0);
  EXPECT_EQ(map.CountKnown("variance"), 12);

  map.layer("elevation")(2, 1) = 1.5f;
  map.layer("elevation")(3, 2) = -0.25f;
  EXPECT_EQ(map.CountKnown("elevation"), 2);
  EXPECT_FLOAT_EQ(map.ValueAt("elevation", {1.2, 0.7}), 1.5f);    // Cell (2, 1).
  EXPECT_FLOAT_EQ(map.ValueAt("elevation", {1.9, 1.4}), -0.25f);  // Cell (3, 2).
  EXPECT_TRUE(std::isnan(map.ValueAt("elevation", {0.1, 0.1})));  // Unknown.
  EXPECT_TRUE(std::isnan(map.ValueAt("elevation", {2.1, 0.1})));  // Outside.
  EXPECT_FLOAT_EQ(map.ValueAt("variance", {0.1, 0.1}), 0.25f);

  map.layer("elevation")(0, 0) = std::numeric_limits<float>::infinity();
  EXPECT_EQ(map.CountKnown("elevation"), 2);  // Inf is not a known height.

  // Adding an existing layer replaces it.
  map.AddLayer("elevation", 3.0f);
  EXPECT_EQ(map.CountKnown("elevation"), 12);
  EXPECT_FLOAT_EQ(map.ValueAt("elevation", {1.2, 0.7}), 3.0f);
}

TEST(GridMapTest, SetLayerChecksShape) {
  GridMap map(1.0, 4, 3, Eigen::Vector2d(0.0, 0.0));
  const Status wrong = map.SetLayer("elevation", GridMap::Layer::Zero(3, 4));
  EXPECT_EQ(wrong.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(wrong.message(), HasSubstr("3 x 4"));
  EXPECT_THAT(wrong.message(), HasSubstr("expected 4 x 3"));
  EXPECT_FALSE(map.HasLayer("elevation"));

  GridMap::Layer values = GridMap::Layer::Constant(4, 3, kNaN);
  values(1, 2) = 7.0f;
  EXO_ASSERT_OK(map.SetLayer("elevation", values));
  EXPECT_EQ(map.CountKnown("elevation"), 1);
  EXPECT_FLOAT_EQ(map.ValueAt("elevation", {1.5, 2.5}), 7.0f);
}

}  // namespace
}  // namespace exo::core
