#include "core/grid_mesh.h"

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>

namespace exo::core {
namespace {

static_assert(std::endian::native == std::endian::little,
              "PLY encoding below writes host floats as little-endian");

template <typename T>
void Append(std::string* out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out->append(bytes, sizeof(T));
}

// Size in bytes of a PLY scalar type name, 0 when unknown.
int PlyTypeSize(const std::string& type) {
  if (type == "char" || type == "uchar" || type == "int8" || type == "uint8") return 1;
  if (type == "short" || type == "ushort" || type == "int16" || type == "uint16") return 2;
  if (type == "int" || type == "uint" || type == "int32" || type == "uint32" || type == "float" ||
      type == "float32") {
    return 4;
  }
  if (type == "double" || type == "float64") return 8;
  return 0;
}

}  // namespace

TriangleMesh GridToMesh(const GridMap& grid, const std::string& layer,
                        const std::optional<Eigen::AlignedBox2d>& crop_m) {
  const GridMap::Layer& values = grid.layer(layer);
  const int nx = grid.size_x(), ny = grid.size_y();
  TriangleMesh mesh;
  // Vertex index per cell; -1 = unknown or cropped away.
  Eigen::MatrixXi index = Eigen::MatrixXi::Constant(nx, ny, -1);
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      const float z = values(i, j);
      if (!std::isfinite(z)) continue;
      const Eigen::Vector2d c = grid.CellCenter({i, j});
      if (crop_m && !crop_m->contains(c)) continue;
      index(i, j) = static_cast<int>(mesh.vertices.size());
      mesh.vertices.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()), z);
    }
  }
  for (int i = 0; i + 1 < nx; ++i) {
    for (int j = 0; j + 1 < ny; ++j) {
      // a b d c is the block's counter-clockwise cycle seen from above (x right, y up).
      const int a = index(i, j), b = index(i + 1, j), c = index(i, j + 1), d = index(i + 1, j + 1);
      const int known = (a >= 0) + (b >= 0) + (c >= 0) + (d >= 0);
      if (known == 4) {
        const float ad = std::abs(values(i, j) - values(i + 1, j + 1));
        const float bc = std::abs(values(i + 1, j) - values(i, j + 1));
        if (ad <= bc) {
          mesh.triangles.emplace_back(a, b, d);
          mesh.triangles.emplace_back(a, d, c);
        } else {
          mesh.triangles.emplace_back(a, b, c);
          mesh.triangles.emplace_back(b, d, c);
        }
      } else if (known == 3) {
        // The three known corners keep their order along the cycle.
        Eigen::Vector3i t;
        int n = 0;
        for (int v : {a, b, d, c}) {
          if (v >= 0) t[n++] = v;
        }
        mesh.triangles.push_back(t);
      }
    }
  }
  return mesh;
}

std::string EncodeMeshPly(const TriangleMesh& mesh) {
  std::string out =
      "ply\nformat binary_little_endian 1.0\ncomment exosense grid mesh\nelement vertex " +
      std::to_string(mesh.vertices.size()) +
      "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
      std::to_string(mesh.triangles.size()) +
      "\nproperty list uchar int vertex_indices\nend_header\n";
  out.reserve(out.size() + mesh.vertices.size() * 12 + mesh.triangles.size() * 13);
  for (const Eigen::Vector3f& v : mesh.vertices) {
    Append(&out, v.x());
    Append(&out, v.y());
    Append(&out, v.z());
  }
  for (const Eigen::Vector3i& t : mesh.triangles) {
    Append(&out, static_cast<uint8_t>(3));
    Append(&out, static_cast<int32_t>(t.x()));
    Append(&out, static_cast<int32_t>(t.y()));
    Append(&out, static_cast<int32_t>(t.z()));
  }
  return out;
}

Status WriteMeshPly(const std::string& path, const TriangleMesh& mesh) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return InvalidArgumentError("cannot write '" + path + "'");
  const std::string bytes = EncodeMeshPly(mesh);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) return DataLossError("error writing '" + path + "'");
  return Status::Ok();
}

StatusOr<std::vector<Eigen::Vector3f>> ReadPlyVertices(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return InvalidArgumentError("cannot open '" + path + "'");
  const auto bad = [&path](const std::string& why) {
    return InvalidArgumentError("'" + path + "' is not a supported PLY file: " + why);
  };
  std::string line;
  if (!std::getline(in, line) || line != "ply") return bad("no 'ply' magic line");
  bool binary = false, have_format = false, in_vertex = false, seen_element = false;
  int64_t count = -1;
  int stride = 0;
  // Offset and size of x, y, z within a binary vertex record; for ascii, their column.
  int offset[3] = {-1, -1, -1}, size[3] = {0, 0, 0}, column[3] = {-1, -1, -1}, columns = 0;
  while (true) {
    if (!std::getline(in, line)) return bad("header ends without end_header");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string word;
    words >> word;
    if (word == "end_header") break;
    if (word == "format") {
      std::string format;
      words >> format;
      if (format == "binary_little_endian") {
        binary = true;
      } else if (format != "ascii") {
        return bad("format '" + format + "' (binary_little_endian or ascii expected)");
      }
      have_format = true;
    } else if (word == "element") {
      std::string name;
      int64_t n = -1;
      words >> name >> n;
      if (!seen_element && name != "vertex") return bad("the first element is not 'vertex'");
      in_vertex = !seen_element;
      if (in_vertex) count = n;
      seen_element = true;
    } else if (word == "property" && in_vertex) {
      std::string type, name;
      words >> type >> name;
      if (type == "list") return bad("list property in vertex element");
      const int bytes = PlyTypeSize(type);
      if (bytes == 0) return bad("unknown property type '" + type + "'");
      const int axis = name == "x" ? 0 : name == "y" ? 1 : name == "z" ? 2 : -1;
      if (axis >= 0) {
        if (type != "float" && type != "float32" && type != "double" && type != "float64") {
          return bad("vertex " + name + " is not float or double");
        }
        offset[axis] = stride;
        size[axis] = bytes;
        column[axis] = columns;
      }
      stride += bytes;
      ++columns;
    }
  }
  if (!have_format) return bad("no format line");
  if (count < 0) return bad("no vertex count");
  if (offset[0] < 0 || offset[1] < 0 || offset[2] < 0) return bad("vertex lacks x, y or z");
  std::vector<Eigen::Vector3f> points;
  points.reserve(static_cast<size_t>(count));
  if (binary) {
    std::string record(static_cast<size_t>(stride), '\0');
    for (int64_t k = 0; k < count; ++k) {
      if (!in.read(record.data(), stride)) {
        return DataLossError("'" + path + "' is truncated: " + std::to_string(k) + " of " +
                             std::to_string(count) + " vertices");
      }
      Eigen::Vector3f p;
      for (int a = 0; a < 3; ++a) {
        if (size[a] == 4) {
          float f;
          std::memcpy(&f, record.data() + offset[a], 4);
          p[a] = f;
        } else {
          double d;
          std::memcpy(&d, record.data() + offset[a], 8);
          p[a] = static_cast<float>(d);
        }
      }
      points.push_back(p);
    }
  } else {
    std::vector<double> row(static_cast<size_t>(columns));
    for (int64_t k = 0; k < count; ++k) {
      for (double& v : row) {
        if (!(in >> v)) {
          return DataLossError("'" + path + "' is truncated: " + std::to_string(k) + " of " +
                               std::to_string(count) + " vertices");
        }
      }
      points.emplace_back(row[column[0]], row[column[1]], row[column[2]]);
    }
  }
  return points;
}

}  // namespace exo::core
