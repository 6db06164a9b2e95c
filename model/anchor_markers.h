// The model's surface anchors (ModelMarkers, model/bilinear_model.h) found on a rest-pose
// (A-pose) body mesh: the model applies it to its template, the synthetic world to a
// subject's rest mesh. Metres; the body frame (y up, facing +z, the person's left +x).
#pragma once

#include "core/mesh.h"
#include "model/bilinear_model.h"

namespace embody {

// head_top: the highest vertex; left_hand / right_hand: the extreme vertices along +x / -x
// (fingertips in the A-pose); left_foot / right_foot: on each side, the most forward
// vertex within 3 cm of that side's lowest (toe tips); pelvis: the most forward vertex
// within 2 cm of the mid-plane at 55 % of the height (lower abdomen). An anchor not found
// is -1 (a mesh that is not a body).
ModelMarkers anchorMarkersOf(const Vertices& rest_vertices);

}  // namespace embody
