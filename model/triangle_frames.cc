#include "model/triangle_frames.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "core/error.h"
#include "model/rotation.h"

namespace embody {
namespace {

// As model/mesh_quality.cc: thinner than a millionth of the longest edge is degenerate.
constexpr double kDegenerateAreaRatio = 1e-6;

Eigen::Vector3d corner(const Vertices& v, int i) { return v.row(i).transpose(); }

std::string triangleName(const Triangles& f, int k) {
  std::ostringstream s;
  s << "triangle " << k << " (vertices " << f(k, 0) << ", " << f(k, 1) << ", " << f(k, 2) << ")";
  return s.str();
}

}  // namespace

TriangleTemplate::TriangleTemplate(const Vertices& template_vertices, const Triangles& tris)
    : vertex_count(static_cast<int>(template_vertices.rows())),
      vertices(template_vertices),
      triangles(tris) {
  const int F = static_cast<int>(tris.rows());
  if (!vertices.allFinite()) throw Error("triangle template: a vertex coordinate is not finite");
  frame_inverse.resize(F);
  template_rotation.resize(F);
  area.resize(F);
  for (int k = 0; k < F; ++k) {
    for (int c = 0; c < 3; ++c) {
      if (tris(k, c) < 0 || tris(k, c) >= vertex_count) {
        throw Error("triangle template: " + triangleName(tris, k) + " has an index out of range (" +
                    std::to_string(vertex_count) + " vertices)");
      }
    }
    const Eigen::Vector3d v1 = corner(vertices, tris(k, 0)), v2 = corner(vertices, tris(k, 1)),
                          v3 = corner(vertices, tris(k, 2));
    const Eigen::Vector3d e1 = v2 - v1, e2 = v3 - v1;
    const Eigen::Vector3d cross = e1.cross(e2);
    const double twice_area = cross.norm();
    const double longest2 = std::max({e1.squaredNorm(), e2.squaredNorm(), (v3 - v2).squaredNorm()});
    if (tris(k, 0) == tris(k, 1) || tris(k, 1) == tris(k, 2) || tris(k, 0) == tris(k, 2) ||
        !(twice_area > 2 * kDegenerateAreaRatio * longest2)) {
      std::ostringstream s;
      s << "triangle template: " << triangleName(tris, k) << " is degenerate (area "
        << 0.5 * twice_area << " m^2, longest edge " << std::sqrt(longest2) << " m)";
      throw Error(s.str());
    }
    const double len1 = e1.norm();
    const Eigen::Vector3d u1 = e1 / len1, u3 = cross / twice_area, u2 = u3.cross(u1);
    Eigen::Matrix3d Q;
    Q << u1, u2, u3;
    template_rotation[k] = Q;
    // Canonical frame T = [[|e1|, u1.e2, 0], [0, u2.e2, 0], [0, 0, sqrt(|e1 x e2|)]],
    // u2.e2 = |e1 x e2| / |e1|; its inverse in closed form (upper triangular).
    const double t00 = len1, t01 = u1.dot(e2), t11 = twice_area / len1;
    Eigen::Matrix3d Tinv = Eigen::Matrix3d::Zero();
    Tinv(0, 0) = 1 / t00;
    Tinv(0, 1) = -t01 / (t00 * t11);
    Tinv(1, 1) = 1 / t11;
    Tinv(2, 2) = 1 / std::sqrt(twice_area);
    frame_inverse[k] = Tinv;
    area[k] = 0.5 * twice_area;
  }
}

void triangleMaps(const TriangleTemplate& tmpl, const Vertices& vertices,
                  std::vector<Eigen::Matrix3d>& A) {
  if (vertices.rows() != tmpl.vertex_count) {
    throw Error("triangleMaps: mesh has " + std::to_string(vertices.rows()) +
                " vertices, the template " + std::to_string(tmpl.vertex_count));
  }
  const Triangles& f = tmpl.triangles;
  const int F = tmpl.triangleCount();
  if (static_cast<int>(A.size()) != F) A.resize(F);
  for (int k = 0; k < F; ++k) {
    const Eigen::Vector3d v1 = corner(vertices, f(k, 0));
    const Eigen::Vector3d e1 = corner(vertices, f(k, 1)) - v1, e2 = corner(vertices, f(k, 2)) - v1;
    const Eigen::Vector3d cross = e1.cross(e2);
    const double len = cross.norm();
    Eigen::Matrix3d frame;
    frame.col(0) = e1;
    frame.col(1) = e2;
    frame.col(2) = len > 0 ? Eigen::Vector3d(cross / std::sqrt(len)) : Eigen::Vector3d::Zero();
    // frame * T^-1 with T^-1 upper triangular: columns a1 = e1 t00, a2 = e1 t01 + e2 t11,
    // a3 = n t22.
    const Eigen::Matrix3d& Ti = tmpl.frame_inverse[k];
    Eigen::Matrix3d& a = A[k];
    a.col(0) = frame.col(0) * Ti(0, 0);
    a.col(1) = frame.col(0) * Ti(0, 1) + frame.col(1) * Ti(1, 1);
    a.col(2) = frame.col(2) * Ti(2, 2);
  }
}

void decompose(const std::vector<Eigen::Matrix3d>& A, TriangleParameters& rotations,
               TriangleParameters& deformations) {
  const int F = static_cast<int>(A.size());
  if (rotations.rows() != F) rotations.resize(F, 3);
  if (deformations.rows() != F) deformations.resize(F, 3);
  for (int k = 0; k < F; ++k) {
    const Eigen::Vector3d a1 = A[k].col(0), a2 = A[k].col(1);
    const Eigen::Vector3d cross = a1.cross(a2);
    const double cross_norm = cross.norm();
    const double len1 = a1.norm();
    if (!(cross_norm > 1e-12 * (a1.squaredNorm() + a2.squaredNorm()))) {
      // Collapsed (or non-finite) in-plane part: the general decomposition.
      Eigen::Matrix3d R, D;
      polarDecomposition(A[k], R, D);
      rotations.row(k) = rotationLog(R).transpose();
      deformations.row(k) << D(0, 0), D(0, 1), D(1, 1);
      continue;
    }
    const Eigen::Vector3d u1 = a1 / len1, u3 = cross / cross_norm, u2 = u3.cross(u1);
    // [a1 a2] = [u1 u2] B, B = [[b00, b01], [0, b11]], b11 = |a1 x a2| / |a1| > 0.
    const double b00 = len1, b01 = u1.dot(a2), b11 = cross_norm / len1;
    // B = R2 S with R2 the rotation by theta, tan theta = (b10 - b01) / (b00 + b11):
    // the angle making R2^T B symmetric, with trace(S) = |(b00 + b11, -b01)| > 0 and
    // det S = det B > 0, so S is positive definite.
    const double h = std::hypot(b00 + b11, b01);
    const double c = (b00 + b11) / h, s = -b01 / h;
    const double s00 = c * b00, s01 = 0.5 * ((c * b01 + s * b11) + (-s * b00)),
                 s11 = -s * b01 + c * b11;
    Eigen::Matrix3d R;
    R.col(0) = c * u1 + s * u2;
    R.col(1) = -s * u1 + c * u2;
    R.col(2) = u3;
    rotations.row(k) = rotationLog(R).transpose();
    deformations.row(k) << s00, s01, s11;
  }
}

Eigen::Matrix3d deformationMatrix(const Eigen::Vector3d& abc) {
  Eigen::Matrix3d D = Eigen::Matrix3d::Zero();
  D(0, 0) = abc(0);
  D(0, 1) = D(1, 0) = abc(1);
  D(1, 1) = abc(2);
  D(2, 2) = std::sqrt(std::max(0.0, abc(0) * abc(2) - abc(1) * abc(1)));
  return D;
}

void composeMaps(const TriangleParameters& rotations, const TriangleParameters& deformations,
                 std::vector<Eigen::Matrix3d>& A) {
  if (rotations.rows() != deformations.rows()) {
    throw Error("composeMaps: " + std::to_string(rotations.rows()) + " rotations but " +
                std::to_string(deformations.rows()) + " deformations");
  }
  const int F = static_cast<int>(rotations.rows());
  if (static_cast<int>(A.size()) != F) A.resize(F);
  for (int k = 0; k < F; ++k) {
    const Eigen::Matrix3d R = rotationExp(rotations.row(k).transpose());
    const double a = deformations(k, 0), b = deformations(k, 1), c = deformations(k, 2);
    const double z = std::sqrt(std::max(0.0, a * c - b * b));
    // R * [[a, b, 0], [b, c, 0], [0, 0, z]] column by column.
    A[k].col(0) = a * R.col(0) + b * R.col(1);
    A[k].col(1) = b * R.col(0) + c * R.col(1);
    A[k].col(2) = z * R.col(2);
  }
}

}  // namespace embody
