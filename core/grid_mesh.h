// Triangle meshes of a 2.5D grid layer, as the paper's Exp D meshes the fused elevation map before
// comparing it with the ground-truth scan, and PLY encoding of meshes and point clouds.
//
// Mesh of a grid (GridToMesh): one vertex per known (finite) cell at its centre
// (x, y, value) [m]; each 2x2 block of cells with all four known gives two triangles, a block with
// exactly three known gives one; blocks with fewer give none. Triangles are counter-clockwise seen
// from above (normal towards +z on flat ground).
#ifndef EXO_CORE_GRID_MESH_H_
#define EXO_CORE_GRID_MESH_H_

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/grid_map.h"
#include "core/status.h"

namespace exo::core {

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;   // [m], in the grid's frame.
  std::vector<Eigen::Vector3i> triangles;  // Indices into vertices, counter-clockwise from above.
};

// Meshes `layer` of `grid` (the layer must exist: programmer error otherwise; see HasLayer).
// `crop_m`, when given, keeps only cells whose centre lies in the closed x-y box [m]. A 2x2 block
// with all four known is split along the diagonal with the smaller height difference, so a step
// edge crossing the block diagonally is not bridged by a long sliver (ties: the (i,j)-(i+1,j+1)
// diagonal). Vertices are ordered by cell index i, then j.
TriangleMesh GridToMesh(const GridMap& grid, const std::string& layer,
                        const std::optional<Eigen::AlignedBox2d>& crop_m = std::nullopt);

// Binary little-endian PLY: element vertex with float x, y, z; element face with
// `property list uchar int vertex_indices` (3 per face). An empty mesh gives a valid file with
// zero elements.
std::string EncodeMeshPly(const TriangleMesh& mesh);

// Writes EncodeMeshPly(mesh) to `path` (created or truncated). InvalidArgument naming the path
// when it cannot be opened, DataLoss when writing fails part-way.
Status WriteMeshPly(const std::string& path, const TriangleMesh& mesh);

// Reads the vertices (float or double x, y, z; other vertex properties skipped) of a PLY file,
// binary little-endian or ascii, e.g. the simulator's groundtruth/surfaces.ply. Faces and other
// elements after the vertices are ignored. InvalidArgument naming the path when it cannot be
// opened or is not such a PLY; DataLoss when it is truncated.
StatusOr<std::vector<Eigen::Vector3f>> ReadPlyVertices(const std::string& path);

}  // namespace exo::core

#endif  // EXO_CORE_GRID_MESH_H_
