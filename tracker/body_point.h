// Body points: what a marker names on the model's mesh, as a fixed weighted mean of its
// vertices, so that it moves with any pose and shape. Metres, in the mesh's frame.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/mesh.h"
#include "model/bilinear_model.h"
#include "tracker/markers.h"

namespace embody {

// The body point a marker names, as a weighted mean of mesh vertices: the model's anchor
// vertex (model/bilinear_model.h ModelMarkers) for head_top, hands, feet and pelvis; the
// model's keypoint regressor for COCO's keypoints. Empty when the model cannot place it
// (a model file without a regressor).
struct BodyPoint {
  std::vector<int> vertices;
  std::vector<double> weights;  // >= 0, sum 1
  bool empty() const { return vertices.empty(); }
  Eigen::Vector3d evaluate(const Vertices& mesh) const;
};
BodyPoint bodyPoint(const BilinearModel& model, Marker marker);

}  // namespace embody
