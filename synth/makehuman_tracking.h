// The tracking topology and its measurement landmarks for MakeHuman's body: what ties the
// bilinear model's topology (model/topology.h, model/biometrics.h) to the MakeHuman assets
// (body/). Units: metres; MakeHuman's body axes (core/mesh.h).
#pragma once

#include <vector>

#include "body/makehuman.h"
#include "core/mesh.h"
#include "model/biometrics.h"
#include "model/topology.h"

namespace embody {

// The examples buildBodyTrackingTopology keeps the triangles well-shaped on: the body
// rows of extreme adult shapes, a tall thin man (1.95 m) and a short heavy woman
// (1.44 m), each at rest and in poses that stretch and crush the skin most (run01,
// sit01, genuflect01, fight01). Throws if the data lacks one of these poses.
std::vector<Vertices> trackingTopologyExamples(const MakehumanData& data);
// The tracking topology of the MakeHuman body: buildTrackingTopology of the unshaped
// rest body (vertices 0..body_vertex_count-1, body_triangles) with those examples.
// Deterministic.
TrackingTopology buildBodyTrackingTopology(const MakehumanData& data,
                                           const TrackingTopologyOptions& options = {});

// The landmarks of a tracking topology (full_vertex[v] = the full-body vertex of tracking
// vertex v, TrackingTopology::full_vertex): each full-body landmark located on the
// unshaped base mesh (data.mesh.vertices), then the tracking vertex nearest to it there.
// The decimation need not keep a landmark (then its stand-in is a nearby tracking
// vertex), and the stand-in moves with its surroundings under every shape, as the
// landmark does.
// Throws embody::Error on an empty full_vertex or an id outside the body.
TrackingLandmarks trackingLandmarks(const MakehumanData& data, const std::vector<int>& full_vertex);

}  // namespace embody
