// A recording's ground truth in the model's rig terms, for what scores the tracker
// (evaluations, tests, benchmarks), never for the tracker itself: the subject's rest
// mesh on the model's vertices, and a frame's true pose as a RigPose
// (model/skeleton_rig.h). Metres, the recording's floor frame.
#pragma once

#include "capture/recording.h"
#include "model/bilinear_model.h"

namespace embody {

// The recording's rest mesh (subject.rest_mesh, the full MakeHuman body) at the model's
// vertices (BilinearModel::fullVertex). Throws embody::Error naming the recording when it
// has no rest mesh, or one of another topology.
Vertices recordedRestMesh(const BilinearModel& model, const Recording& recording);

// `truth`'s bone rotations on the model's rig (bones it does not name stay at rest), and
// the root offset that puts the rig's root node where truth.root_position_m says, given
// the rest nodes (BilinearModel::rigNodeRest of the rest mesh). Throws embody::Error
// without a rig, a root position or with node_rest of the wrong size.
RigPose recordedRigPose(const BilinearModel& model, const FrameTruth& truth,
                        const Vertices& node_rest);

}  // namespace embody
