// Per-triangle affine maps of a mesh against a template, and their split into rotation and
// deformation: the representation of the bilinear model (Hasler et al., CVPR 2010, Sec. 2,
// the per-triangle transformation M = P S T of a canonical template triangle T into the
// mesh). Free functions over Eigen types; metres, radians.
//
// Frames. A triangle with corners (v1, v2, v3) has the frame F = [e1, e2, n] (3x3,
// columns), e1 = v2 - v1, e2 = v3 - v1, n = (e1 x e2) / sqrt(|e1 x e2|): the normal
// scaled so that it has the units, and the scaling, of an edge (|n|^2 = |e1 x e2| = twice
// the area).
//
// Canonical triangle. Each template triangle k is placed in the xy-plane: corner 1 at the
// origin, corner 2 on the +x axis at (|e1|, 0, 0), corner 3 at (e1.e2/|e1|,
// |e1 x e2|/|e1|, 0) (upper half-plane, so the normal is +z). Its frame is
//   T_k = [[|e1|, e1.e2/|e1|, 0], [0, |e1 x e2|/|e1|, 0], [0, 0, sqrt(|e1 x e2|)]]
// (upper triangular). The placement is the template triangle seen in the orthonormal
// frame Q_k = [u1, u2, u3], u1 = e1/|e1|, u3 = (e1 x e2)/|e1 x e2|, u2 = u3 x u1: the
// template triangle itself is Q_k times its canonical triangle.
//
// Map. For a mesh of the template's topology, A_k = F_k T_k^-1 (3x3) takes the canonical
// triangle to triangle k of the mesh: A_k [c2 - c1, c3 - c1] = [v2 - v1, v3 - v1], and the
// canonical normal +z to the mesh normal. For the template itself A_k = Q_k.
//
// Rotation and deformation. A_k = R_k D_k (rotation.h: proper polar decomposition).
// Because both frames have their normal perpendicular to their plane, A_k maps the
// canonical plane (xy) into the mesh triangle's plane and z onto its normal, so in the
// canonical frame
//   D_k = [[S_k, 0], [0, sqrt(det S_k)]],  S_k = [[a, b], [b, c]] symmetric positive
//   definite (the in-plane stretch),
// exactly: A_k^T A_k is block diagonal, its xz and yz entries vanish, and its zz entry is
// |n|^2 / |n_T|^2 = (mesh area / template area) = det S_k. So D_k (6 entries in general)
// has 3 free parameters, the DEFORMATION (a, b, c) = (D_xx, D_xy, D_yy) of the template
// triangle's canonical frame (x along its first edge v1 -> v2, y in-plane towards v3);
// D_xz = D_yz = 0 and D_zz = sqrt(ac - b^2) follow. The identity deformation is
// (1, 0, 1). det A_k = (area ratio)^(3/2) > 0, so R_k is proper without any flip.
// The ROTATION R_k is stored as its log-quaternion (rotation.h: half the rotation
// vector). R_k includes the canonical-to-template rotation Q_k; to keep logs small (the
// log is ill-conditioned near pi) express it relative to the template, R_k Q_k^T (world
// axes) or Q_k^T R_k (the template triangle's axes): TriangleTemplate::template_rotation.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/mesh.h"

namespace embody {

// #F x 3, one row per triangle: log-quaternions (radians) or deformations (a, b, c).
using TriangleParameters = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

// The template's per-triangle canonical frames, built once from a template mesh.
struct TriangleTemplate {
  TriangleTemplate() = default;
  // Throws embody::Error on an index out of range, a non-finite coordinate, or a
  // degenerate triangle (a repeated corner, or area <= 1e-6 * (longest edge)^2, as
  // model/mesh_quality.h counts them), naming the first such triangle.
  TriangleTemplate(const Vertices& vertices, const Triangles& triangles);

  int vertexCount() const { return vertex_count; }
  int triangleCount() const { return static_cast<int>(triangles.rows()); }

  int vertex_count = 0;
  Vertices vertices;                               // #V x 3, the template, metres
  Triangles triangles;                             // #F x 3, as given
  std::vector<Eigen::Matrix3d> frame_inverse;      // #F: T_k^-1 (upper triangular), 1/m
  std::vector<Eigen::Matrix3d> template_rotation;  // #F: Q_k, canonical -> template
  std::vector<double> area;                        // #F: template triangle areas, m^2
};

// A[k] = F_k T_k^-1 for every triangle of `vertices` (#V x 3, the template's vertex
// count; any shape or pose). A is resized only when its size is wrong. A zero-area mesh
// triangle gives a singular map (no throw). Throws embody::Error on a wrong row count.
void triangleMaps(const TriangleTemplate& tmpl, const Vertices& vertices,
                  std::vector<Eigen::Matrix3d>& A);

// Splits maps of the form triangleMaps and composeMaps make into rotations (#F x 3
// log-quaternions) and deformations (#F x 3, (a, b, c) above); outputs resized as needed.
// Reads only the first two columns of each A (the third follows from them): the in-plane
// part [a1 a2] = [u1 u2] B in the orthonormal basis u1 = a1/|a1|, u3 = a1 x a2 / |.|,
// u2 = u3 x u1 (B 2x2 upper triangular, det B > 0) is split by the closed-form 2x2 polar
// decomposition B = R2 S; then R = [u1 u2 u3] diag(R2, 1), the same R and D as
// polarDecomposition of the full map. A map whose first two columns are (nearly) parallel
// (a collapsed mesh triangle) falls back to polarDecomposition (rotation.h).
void decompose(const std::vector<Eigen::Matrix3d>& A, TriangleParameters& rotations,
               TriangleParameters& deformations);

// The inverse: A[k] = exp(rotations.row(k)) [[S_k, 0], [0, sqrt(max(0, det S_k))]].
// A is resized only when its size is wrong. Throws embody::Error when the row counts
// differ. (det S_k <= 0 can only come from a model's extrapolation; the Poisson rebuild
// reads only the in-plane columns, so such a triangle still rebuilds, flipped.)
void composeMaps(const TriangleParameters& rotations, const TriangleParameters& deformations,
                 std::vector<Eigen::Matrix3d>& A);

// The 3x3 deformation D of parameters (a, b, c): [[a, b, 0], [b, c, 0], [0, 0,
// sqrt(max(0, ac - b^2))]].
Eigen::Matrix3d deformationMatrix(const Eigen::Vector3d& abc);

}  // namespace embody
