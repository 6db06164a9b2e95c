#include "model/anchor_markers.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace embody {

ModelMarkers anchorMarkersOf(const Vertices& V) {
  ModelMarkers markers;
  const int nv = static_cast<int>(V.rows());
  if (nv == 0) return markers;
  const double ymin = V.col(1).minCoeff(), ymax = V.col(1).maxCoeff(), H = ymax - ymin;
  const double cx = V.col(0).mean();
  V.col(1).maxCoeff(&markers.head_top);
  V.col(0).maxCoeff(&markers.left_hand);
  V.col(0).minCoeff(&markers.right_hand);
  for (int side = 0; side < 2; ++side) {
    double low = std::numeric_limits<double>::infinity();
    for (int v = 0; v < nv; ++v) {
      if ((V(v, 0) > cx) == (side == 0)) low = std::min(low, V(v, 1));
    }
    int best = -1;
    for (int v = 0; v < nv; ++v) {
      if ((V(v, 0) > cx) != (side == 0) || V(v, 1) > low + 0.03) continue;
      if (best < 0 || V(v, 2) > V(best, 2)) best = v;
    }
    (side == 0 ? markers.left_foot : markers.right_foot) = best;
  }
  const double yp = ymin + 0.55 * H;
  for (int v = 0; v < nv; ++v) {
    if (std::abs(V(v, 0) - cx) > 0.02 || std::abs(V(v, 1) - yp) > 0.02) continue;
    if (markers.pelvis < 0 || V(v, 2) > V(markers.pelvis, 2)) markers.pelvis = v;
  }
  return markers;
}

}  // namespace embody
