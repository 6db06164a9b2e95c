// Measurements of a body in its rest pose: stature, volume, weight and the three
// girths of the ANSUR II survey (chest, waist, buttock), plus the mesh geometry they are
// built from (hole capping, enclosed volume, horizontal sections, convex-hull perimeter).
// Free functions over plain Eigen matrices. Units: metres, m^3, kg. Axes as in
// model/mesh.h: y up, the person faces +z, the person's left is +x.
#pragma once

#include <Eigen/Core>

#include <vector>

#include "model/makehuman.h"
#include "model/mesh.h"

namespace embody {

// Mean density of a whole living adult *including the air in the lungs*, because the
// volume measured is the one inside the skin surface. Tissue alone is ~1040-1060 kg/m^3
// (Siri's two-compartment rule D = 495 / (%fat + 450): 1053 at 20 % fat, 1042 at 25 %,
// 1031 at 30 %). Air at mid-breath (functional residual capacity ~2.5-3 L, plus ~0.1 L of
// gut gas) is ~4 % of a 70 L body, which brings the whole body to ~985-1010 kg/m^3 (people
// float after breathing in and sink after breathing out). 1000 kg/m^3 is the value for an
// average adult (~25 % fat) at rest breathing, and the centre of that range; it also gives
// the well-known rule that a body's volume in litres equals its mass in kg.
inline constexpr double kBodyDensityKgPerM3 = 1000.0;

// Landmark vertices of the registered MakeHuman body (mesh "hm08"). Every body shaped
// from the package shares these ids, and a target moves a landmark with its surroundings.
// Nipples: the rig's breast bones end exactly at these single vertices (`breast.L____tail`
// / `breast.R____tail` in rigs/default.json); x = +-0.079 m, y = 0.382 m, z = 0.159 m on
// the base mesh. On big breasts they stay within ~1 cm of the most anterior point (the
// bust point).
inline constexpr int kNippleVertexLeft = 8451;
inline constexpr int kNippleVertexRight = 1779;
// Navel (omphalion): found on the base mesh by scanning the front midline vertices (x = 0)
// between the crotch and the chest for the dip in z. The umbilical depression spans the
// midline vertices 4115 (below) .. 4106 (above), its deepest point 3-7 mm below a quadratic
// fit of the belly 2.5-5 cm around it; 4121 is its central vertex (y = 0.184 m,
// z = 0.136 m on the base mesh), within 1 cm of the deepest point on the default, male,
// female, heavy and thin shapes.
inline constexpr int kNavelVertex = 4121;
// Vertices 0..kMakehumanBodyVertexCount-1 are the body in the base mesh.
inline constexpr int kMakehumanBodyVertexCount = 13380;

struct BodyMeasurements {
  double height_m = 0;       // stature: crown to sole
  double volume_m3 = 0;      // inside the (capped) skin surface
  double weight_kg = 0;      // kBodyDensityKgPerM3 x volume
  double chest_girth_m = 0;  // ANSUR chestcircumference, at the nipples
  double waist_girth_m = 0;  // ANSUR waistcircumference, at the navel
  double hip_girth_m = 0;    // ANSUR buttockcircumference, at the buttocks' protrusion
  // The heights (y, body frame) of the horizontal planes the girths were taken in.
  double chest_level_y_m = 0;
  double waist_level_y_m = 0;
  double hip_level_y_m = 0;
};

// The caps that close the holes of an open triangle mesh: each boundary loop (edges used
// by one triangle only) gets a new vertex at the loop's centroid and a fan of triangles
// from it to the loop's edges, oriented like the mesh. Appending `vertices` to the mesh's
// vertices (loop k's centroid becomes vertex #V + k) and `triangles` to its triangles
// gives a closed mesh. A closed mesh gets empty caps. (The MakeHuman body as exported in
// the package is already closed: its eye sockets and mouth are modelled through.)
struct HoleCaps {
  Vertices vertices;    // #loops x 3, metres: loop centroids
  Triangles triangles;  // #added x 3, indexing the input vertices and #V + k
};
// `vertices`: #V x 3; `triangles`: #F x 3 with indices in [0, #V). Throws embody::Error on
// an index out of range.
HoleCaps capHoles(const Vertices& vertices, const Triangles& triangles);
// The mesh with its holes capped: the input followed by capHoles()'s vertices and triangles.
Mesh closeHoles(const Vertices& vertices, const Triangles& triangles);

// (Named closedMeshVolume, not enclosedVolume: model/mesh_quality.h has an enclosedVolume
// that caps holes itself and never throws.)
// Volume inside a closed, consistently oriented triangle mesh (divergence theorem: the sum
// of signed tetrahedra from a reference point to each triangle), m^3. Positive for outward
// (counter-clockwise seen from outside) triangles, negative for inward ones; where the
// surface passes through itself the overlap counts once per layer (the integral of the
// winding number). Throws embody::Error on an empty mesh, an index out of range, or a
// mesh that is not closed (an edge not shared by exactly two triangles, one in each
// direction).
double closedMeshVolume(const Vertices& vertices, const Triangles& closed_triangles);

// Closed polylines where the plane y = `y` cuts the mesh. Each loop is the list of points
// (x, z), metres, where consecutive loop edges cross the plane, in order around the loop;
// the last point connects back to the first. For a closed outward-oriented mesh, outer
// boundaries run counter-clockwise in the (x, z) plane (positive signed area
// 1/2 sum x_i z_i+1 - x_i+1 z_i) and holes clockwise. Vertices exactly on the plane count
// as above it, so every crossing is well defined. Chains that do not close (where the
// plane meets a hole of an open mesh) are left out. Throws embody::Error on an index out
// of range.
std::vector<std::vector<Eigen::Vector2d>> horizontalSection(const Vertices& vertices,
                                                            const Triangles& triangles,
                                                            double y);

// Stature of a rest-pose body: highest minus lowest y of the vertices the triangles use
// (crown to sole; helper geometry outside the triangles is ignored). 0 for no triangles.
double usedHeight(const Vertices& vertices, const Triangles& triangles);

// Perimeter of the convex hull of 2-D points, metres: the length of a tape measure pulled
// tight around a section (it bridges concavities such as the cleavage or the small of the
// back). 0 for fewer than two distinct points; twice the distance for two.
double convexHullPerimeter(const std::vector<Eigen::Vector2d>& points);

// Measurements of a shaped MakeHuman body in its rest pose (A-pose, MakeHuman's placement).
// `body_vertices`: #V x 3, metres, with #V >= kMakehumanBodyVertexCount; rows 0..13379 are
// the body (extra rows, e.g. the helper geometry, are ignored unless triangles use them).
// `body_triangles`: #F x 3, the body's triangles (BaseMesh::body_triangles).
// `skeleton` / `joint_rest`: the rig and its #nodes x 3 rest positions fitted to this body
// (ShapedBody::joint_rest). Definitions, after ANSUR II (Gordon et al. 2014):
//  - height: highest minus lowest y of the vertices the triangles use (crown to sole; the
//    rest pose stands upright with flat feet).
//  - volume / weight: closedMeshVolume() of the capped body, times kBodyDensityKgPerM3.
//  - chest: the convex hull of the torso's section at the nipples' height (mean y of
//    kNippleVertexLeft/Right; ANSUR measures men at the nipples and women at the bust
//    points, which the nipple vertices are on MakeHuman's breasts). The torso's loop is
//    the one around the spine's axis; the arms' loops are left out.
//  - waist: the torso's hull at the navel's height (kNavelVertex; ANSUR's
//    waistcircumference is taken at the omphalion).
//  - hip: ANSUR's buttockcircumference, at the height of the buttocks' most posterior point
//    (lowest z of the body between the knees and the navel, within the hip joints' width),
//    around the hips: the hull of every section loop of the torso and both legs together;
//    loops of the arms and hands are left out.
// Each section loop belongs to the limb whose skeleton chain passes nearest its centroid:
// spine (hip joints' midpoint up to the head), left/right leg (hip, knee, ankle, toes),
// left/right arm (top of the shoulder, shoulder joint, elbow, wrist, middle fingertip). When a section would run through
// an armpit (a loop around the spine that also encloses an arm's axis, which only happens
// for shapes whose nipples sit higher than the armpits), the chest plane is lowered in
// 5 mm steps until the arm separates (by at most 10 cm).
// Throws embody::Error on an empty mesh, an index out of range, too few vertices, a
// joint_rest of the wrong size, a skeleton lacking the spine/limb joints used, or an open
// mesh.
BodyMeasurements measureBody(const Vertices& body_vertices, const Triangles& body_triangles,
                             const Skeleton& skeleton, const Vertices& joint_rest);

}  // namespace embody
