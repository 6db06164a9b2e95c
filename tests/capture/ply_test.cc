#include "capture/ply.h"

#include <gtest/gtest.h>

#include <cstring>

#include "core/error.h"
#include "tests/capture/clip.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

// A closed, irregular mesh: an octahedron with awkward coordinates.
Mesh octahedron() {
  Mesh mesh;
  mesh.vertices.resize(6, 3);
  mesh.vertices << 0.1234567, 0, 0, -0.3, 1e-7, 0, 0, 1.7654321, 0, 0, -0.25, 0, 0, 0, 0.333, 0, 0,
      -1.0 / 3;
  mesh.triangles.resize(8, 3);
  mesh.triangles << 0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5;
  return mesh;
}

std::string errorOf(const std::filesystem::path& file) {
  try {
    readPly(file);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(Ply, RoundTripsToFloatPrecision) {
  const auto file = testing::scratchDir() / "mesh.ply";
  const Mesh in = octahedron();
  writePly(file, in.vertices, in.triangles);
  EXPECT_EQ(std::filesystem::file_size(file),
            testing::readText(file).find("end_header\n") + 11 + 6 * 12 + 8 * 13);
  const Mesh out = readPly(file);
  ASSERT_EQ(out.vertices.rows(), 6);
  ASSERT_EQ(out.triangles.rows(), 8);
  EXPECT_EQ(out.vertices, in.vertices.cast<float>().cast<double>());
  EXPECT_LT((out.vertices - in.vertices).cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_EQ(out.triangles, in.triangles);
}

TEST(Ply, EmptyMeshRoundTrips) {
  const auto file = testing::scratchDir() / "empty.ply";
  writePly(file, Vertices(0, 3), Triangles(0, 3));
  const Mesh out = readPly(file);
  EXPECT_EQ(out.vertices.rows(), 0);
  EXPECT_EQ(out.triangles.rows(), 0);
}

TEST(Ply, TruncatedFileIsAnErrorAtEveryCut) {
  const auto dir = testing::scratchDir();
  const Mesh mesh = octahedron();
  writePly(dir / "whole.ply", mesh.vertices, mesh.triangles);
  const std::string whole = testing::readText(dir / "whole.ply");
  const size_t body = whole.find("end_header\n") + 11;
  // Half the file, inside the vertices, inside the faces, one byte short, inside the header.
  for (size_t size :
       {whole.size() / 2, body + 20, body + 6 * 12 + 30, whole.size() - 1, body - 30, size_t{2}}) {
    SCOPED_TRACE("cut at " + std::to_string(size) + " of " + std::to_string(whole.size()));
    const auto file = dir / "cut.ply";
    testing::writeText(file, whole.substr(0, size));
    const std::string error = errorOf(file);
    EXPECT_TRUE(contains(error, file.string())) << error;
    EXPECT_TRUE(contains(error, size >= body ? "truncated" : "header")) << error;
  }
}

TEST(Ply, GarbledFilesAreErrors) {
  const auto dir = testing::scratchDir();
  const Mesh mesh = octahedron();
  writePly(dir / "whole.ply", mesh.vertices, mesh.triangles);
  const std::string whole = testing::readText(dir / "whole.ply");
  const size_t body = whole.find("end_header\n") + 11;
  const auto file = dir / "bad.ply";

  testing::writeText(file, "PK\x03\x04 this is a zip file");
  EXPECT_TRUE(contains(errorOf(file), "does not start with")) << errorOf(file);

  testing::writeText(file, "ply\nformat ascii 1.0\nelement vertex 0\nend_header\n");
  EXPECT_TRUE(contains(errorOf(file), "ascii is not supported")) << errorOf(file);

  std::string s = whole;
  s.replace(s.find("property float y"), 16, "property flaot y");
  testing::writeText(file, s);
  EXPECT_TRUE(contains(errorOf(file), "unknown property type")) << errorOf(file);

  testing::writeText(file, whole + "extra");
  EXPECT_TRUE(contains(errorOf(file), "5 bytes after the data")) << errorOf(file);

  // The first face's first index (after its uchar count) pointing past the vertices.
  s = whole;
  const int32_t bad_index = 6;
  std::memcpy(&s[body + 6 * 12 + 1], &bad_index, 4);
  testing::writeText(file, s);
  EXPECT_TRUE(contains(errorOf(file), "refers to vertex 6")) << errorOf(file);

  // A face count byte of 2.
  s = whole;
  s[body + 6 * 12] = 2;
  testing::writeText(file, s);
  EXPECT_FALSE(errorOf(file).empty());

  // A huge vertex count must fail fast, not allocate.
  s = whole;
  s.replace(s.find("element vertex 6"), 16, "element vertex 900000000000");
  testing::writeText(file, s);
  EXPECT_TRUE(contains(errorOf(file), "truncated")) << errorOf(file);

  EXPECT_TRUE(contains(errorOf(dir / "missing.ply"), "cannot open"))
      << errorOf(dir / "missing.ply");
}

// Other writers add normals, use doubles and quads: still readable.
TEST(Ply, ReadsExtraPropertiesAndQuads) {
  const auto file = testing::scratchDir() / "quad.ply";
  std::string text =
      "ply\r\nformat binary_little_endian 1.0\r\ncomment from elsewhere\r\n"
      "element vertex 4\r\nproperty double x\r\nproperty double y\r\nproperty double z\r\n"
      "property float nx\r\nelement face 1\r\nproperty list uint8 uint32 vertex_index\r\n"
      "property uchar flags\r\nend_header\r\n";
  const double xyz[4][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0.1}, {0, 1, 0}};
  for (const auto& v : xyz) {
    text.append(reinterpret_cast<const char*>(v), sizeof v);
    const float n = 0.5f;
    text.append(reinterpret_cast<const char*>(&n), sizeof n);
  }
  text.push_back(4);
  const uint32_t quad[4] = {0, 1, 2, 3};
  text.append(reinterpret_cast<const char*>(quad), sizeof quad);
  text.push_back(7);
  testing::writeText(file, text);

  const Mesh mesh = readPly(file);
  ASSERT_EQ(mesh.vertices.rows(), 4);
  EXPECT_EQ(mesh.vertices(2, 2), 0.1) << "doubles are kept as doubles";
  ASSERT_EQ(mesh.triangles.rows(), 2);
  EXPECT_EQ(mesh.triangles.row(0), Eigen::RowVector3i(0, 1, 2));
  EXPECT_EQ(mesh.triangles.row(1), Eigen::RowVector3i(0, 2, 3));
}

TEST(Ply, WriteRejectsBadIndices) {
  const auto file = testing::scratchDir() / "bad.ply";
  Mesh mesh = octahedron();
  mesh.triangles(3, 1) = 6;
  EXPECT_THROW(writePly(file, mesh.vertices, mesh.triangles), Error);
}

}  // namespace
}  // namespace embody
