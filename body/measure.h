// Measurements of a shaped MakeHuman body in its rest pose: stature, volume, weight and the
// three girths of the ANSUR II survey (chest, waist, buttock), read at the MakeHuman mesh's
// landmarks and skeleton. The geometry they are built from is core/mesh_geometry.h.
// Units: metres, m^3, kg. Axes as in core/mesh.h: y up, the person faces +z, the person's
// left is +x.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "body/makehuman.h"
#include "core/body_measurements.h"
#include "core/mesh.h"
#include "core/mesh_geometry.h"

namespace embody {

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
// left/right arm (top of the shoulder, shoulder joint, elbow, wrist, middle fingertip). When a
// section would run through an armpit (a loop around the spine that also encloses an arm's axis,
// which only happens for shapes whose nipples sit higher than the armpits), the chest plane is
// lowered in 5 mm steps until the arm separates (by at most 10 cm). Throws embody::Error on an
// empty mesh, an index out of range, too few vertices, a joint_rest of the wrong size, a skeleton
// lacking the spine/limb joints used, or an open mesh.
BodyMeasurements measureBody(const Vertices& body_vertices, const Triangles& body_triangles,
                             const Skeleton& skeleton, const Vertices& joint_rest);

}  // namespace embody
