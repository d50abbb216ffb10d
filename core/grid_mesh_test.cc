#include "core/grid_mesh.h"

#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::core {
namespace {

using ::testing::HasSubstr;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// z component of a triangle's normal (positive = counter-clockwise seen from above).
float NormalZ(const TriangleMesh& mesh, const Eigen::Vector3i& t) {
  const Eigen::Vector3f a = mesh.vertices[t.x()], b = mesh.vertices[t.y()],
                        c = mesh.vertices[t.z()];
  return (b - a).cross(c - a).z();
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("exo_grid_mesh_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

TEST(GridMeshTest, FullGridHasVertexPerCellCentreAndTwoTrianglesPerBlock) {
  GridMap grid(0.1, 3, 2, Eigen::Vector2d(1.0, -2.0));
  grid.AddLayer("elevation", 0.5f);
  grid.layer("elevation")(2, 1) = 0.7f;
  const TriangleMesh mesh = GridToMesh(grid, "elevation");
  ASSERT_EQ(mesh.vertices.size(), 6u);
  ASSERT_EQ(mesh.triangles.size(), 4u);  // (3-1) x (2-1) blocks.
  // Ordered by i then j: vertex 1 is cell (0, 1), centre (1.05, -1.85); vertex 5 is cell (2, 1).
  EXPECT_NEAR(mesh.vertices[1].x(), 1.05f, 1e-6);
  EXPECT_NEAR(mesh.vertices[1].y(), -1.85f, 1e-6);
  EXPECT_FLOAT_EQ(mesh.vertices[1].z(), 0.5f);
  EXPECT_NEAR(mesh.vertices[5].x(), 1.25f, 1e-6);
  EXPECT_FLOAT_EQ(mesh.vertices[5].z(), 0.7f);
  for (const Eigen::Vector3i& t : mesh.triangles) EXPECT_GT(NormalZ(mesh, t), 0.0f);
  // Total projected area: the convex hull of the centres, 0.2 m x 0.1 m.
  double area = 0;
  for (const Eigen::Vector3i& t : mesh.triangles) area += 0.5 * NormalZ(mesh, t);
  EXPECT_NEAR(area, 0.02, 1e-7);
}

TEST(GridMeshTest, ThreeKnownCellsGiveOneCounterClockwiseTriangle) {
  for (int missing = 0; missing < 4; ++missing) {
    GridMap grid(1.0, 2, 2, Eigen::Vector2d::Zero());
    grid.AddLayer("h", 0.0f);
    grid.layer("h")(missing / 2, missing % 2) = kNaN;
    const TriangleMesh mesh = GridToMesh(grid, "h");
    ASSERT_EQ(mesh.vertices.size(), 3u) << missing;
    ASSERT_EQ(mesh.triangles.size(), 1u) << missing;
    EXPECT_NEAR(NormalZ(mesh, mesh.triangles[0]), 1.0f, 1e-6) << missing;  // 2 x area 0.5.
  }
  GridMap two(1.0, 2, 2, Eigen::Vector2d::Zero());
  two.AddLayer("h", 0.0f);
  two.layer("h")(0, 0) = two.layer("h")(1, 1) = kNaN;
  EXPECT_EQ(GridToMesh(two, "h").vertices.size(), 2u);
  EXPECT_TRUE(GridToMesh(two, "h").triangles.empty());
}

TEST(GridMeshTest, BlockSplitsAlongTheDiagonalWithTheSmallerStep) {
  GridMap grid(1.0, 2, 2, Eigen::Vector2d::Zero());
  grid.AddLayer("h", 0.0f);
  // Cell (1,1) is a 1 m step: the (0,0)-(1,1) diagonal would cross it, so the block is split along
  // (1,0)-(0,1) and the flat triangle (a, b, c) stays flat.
  grid.layer("h")(1, 1) = 1.0f;
  const TriangleMesh mesh = GridToMesh(grid, "h");
  ASSERT_EQ(mesh.triangles.size(), 2u);
  // Vertices: 0 = (0,0), 1 = (0,1), 2 = (1,0), 3 = (1,1).
  EXPECT_EQ(mesh.triangles[0], Eigen::Vector3i(0, 2, 1));
  EXPECT_EQ(mesh.triangles[1], Eigen::Vector3i(2, 3, 1));
  grid.layer("h")(1, 1) = 0.0f;
  grid.layer("h")(1, 0) = 1.0f;  // Now the other diagonal has the step.
  const TriangleMesh other = GridToMesh(grid, "h");
  EXPECT_EQ(other.triangles[0], Eigen::Vector3i(0, 2, 3));
  EXPECT_EQ(other.triangles[1], Eigen::Vector3i(0, 3, 1));
}

TEST(GridMeshTest, CropKeepsCellsWhoseCentreIsInTheBox) {
  GridMap grid(0.1, 4, 4, Eigen::Vector2d::Zero());
  grid.AddLayer("h", 0.0f);
  // Centres 0.05, 0.15, 0.25, 0.35: the box [0.1, 0.3] x [0, 0.2] keeps i = 1, 2 and j = 0, 1.
  const TriangleMesh mesh = GridToMesh(
      grid, "h", Eigen::AlignedBox2d(Eigen::Vector2d(0.1, 0.0), Eigen::Vector2d(0.3, 0.2)));
  EXPECT_EQ(mesh.vertices.size(), 4u);
  EXPECT_EQ(mesh.triangles.size(), 2u);
  for (const Eigen::Vector3f& v : mesh.vertices) {
    EXPECT_GT(v.x(), 0.1f);
    EXPECT_LT(v.x(), 0.3f);
    EXPECT_LT(v.y(), 0.2f);
  }
}

TEST(GridMeshTest, PlyEncodingHasHeaderThenLittleEndianRecords) {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0.5f}, {0, 1, -2}};
  mesh.triangles = {{0, 1, 2}};
  const std::string ply = EncodeMeshPly(mesh);
  const std::string header_end = "end_header\n";
  const size_t body = ply.find(header_end) + header_end.size();
  const std::string header = ply.substr(0, body);
  EXPECT_THAT(header, HasSubstr("format binary_little_endian 1.0\n"));
  EXPECT_THAT(header, HasSubstr("element vertex 3\nproperty float x\nproperty float y\n"
                                "property float z\nelement face 1\n"
                                "property list uchar int vertex_indices\n"));
  ASSERT_EQ(ply.size(), body + 3 * 12 + 1 + 3 * 4);
  float z1;
  std::memcpy(&z1, ply.data() + body + 12 + 8, 4);
  EXPECT_EQ(z1, 0.5f);
  EXPECT_EQ(static_cast<unsigned char>(ply[body + 36]), 3);
  const unsigned char last[4] = {2, 0, 0, 0};  // Index 2 as little-endian int32.
  EXPECT_EQ(std::memcmp(ply.data() + body + 37 + 8, last, 4), 0);
}

TEST(GridMeshTest, WrittenPlyReadsBackItsVertices) {
  TriangleMesh mesh;
  mesh.vertices = {{0.25f, -1, 3}, {1, 2, 0.5f}};
  const std::string path = TempPath("roundtrip.ply");
  EXO_ASSERT_OK(WriteMeshPly(path, mesh));
  const StatusOr<std::vector<Eigen::Vector3f>> points = ReadPlyVertices(path);
  EXO_ASSERT_OK(points);
  ASSERT_EQ(points->size(), 2u);
  EXPECT_EQ((*points)[0], mesh.vertices[0]);
  EXPECT_EQ((*points)[1], mesh.vertices[1]);
  std::filesystem::remove(path);
}

TEST(GridMeshTest, ReadsAsciiPlyWithExtraPropertiesAndRejectsBrokenFiles) {
  const std::string path = TempPath("ascii.ply");
  {
    std::ofstream out(path);
    out << "ply\nformat ascii 1.0\nelement vertex 2\nproperty uchar red\nproperty double x\n"
           "property double y\nproperty double z\nend_header\n7 1 2 3\n8 4 5 6\n";
  }
  StatusOr<std::vector<Eigen::Vector3f>> points = ReadPlyVertices(path);
  EXO_ASSERT_OK(points);
  ASSERT_EQ(points->size(), 2u);
  EXPECT_EQ((*points)[1], Eigen::Vector3f(4, 5, 6));
  {
    std::ofstream out(path, std::ios::binary);
    out << "ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\n"
           "property float y\nproperty float z\nend_header\n"
        << std::string(13, '\0');
  }
  points = ReadPlyVertices(path);
  ASSERT_FALSE(points.ok());
  EXPECT_EQ(points.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(points.status().message(), HasSubstr("1 of 5"));
  {
    std::ofstream out(path);
    out << "ply\nformat binary_big_endian 1.0\nelement vertex 0\nend_header\n";
  }
  points = ReadPlyVertices(path);
  ASSERT_FALSE(points.ok());
  EXPECT_THAT(points.status().message(), HasSubstr("binary_big_endian"));
  EXPECT_THAT(ReadPlyVertices(TempPath("missing.ply")).status().message(),
              HasSubstr("missing.ply"));
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace exo::core
