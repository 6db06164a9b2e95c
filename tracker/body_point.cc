#include "tracker/body_point.h"

namespace embody {

Eigen::Vector3d BodyPoint::evaluate(const Vertices& mesh) const {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < vertices.size(); ++i) p += weights[i] * mesh.row(vertices[i]).transpose();
  return p;
}

BodyPoint bodyPoint(const BilinearModel& model, Marker marker) {
  const ModelMarkers& anchors = model.markers();
  int vertex = -1;
  switch (marker) {
    case Marker::kHeadTop:
      vertex = anchors.head_top;
      break;
    case Marker::kLeftHand:
      vertex = anchors.left_hand;
      break;
    case Marker::kRightHand:
      vertex = anchors.right_hand;
      break;
    case Marker::kLeftFoot:
      vertex = anchors.left_foot;
      break;
    case Marker::kRightFoot:
      vertex = anchors.right_foot;
      break;
    case Marker::kPelvis:
      vertex = anchors.pelvis;
      break;
    default:
      break;
  }
  BodyPoint point;
  if (vertex >= 0) {
    point.vertices = {vertex};
    point.weights = {1.0};
    return point;
  }
  // COCO's keypoints: the model's regressor, a fixed weighted mean of vertices.
  const int k =
      model.hasKeypointRegressor() ? model.keypointIndex(std::string(markerName(marker))) : -1;
  if (k < 0) return point;
  for (const auto& [v, w] : model.keypointWeights(k)) {
    point.vertices.push_back(v);
    point.weights.push_back(w);
  }
  return point;
}

}  // namespace embody
