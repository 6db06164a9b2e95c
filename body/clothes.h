// Dressing a body with a MakeHuman clothes proxy. A garment vertex follows its three
// reference vertices of the base mesh: w0 v_a + w1 v_b + w2 v_c + offset (DATA.md).
// Metres; y up, the body faces +z.
#pragma once

#include "body/body.h"

namespace embody {

struct DressedGarment {
  Vertices rest_vertices;  // garment on the shaped body in its rest pose
  SkinWeights skin;        // blended from the reference vertices' skin weights
};

// Fits a garment to a shaped body (all 19158 rest vertices). Offsets are stored for the
// unshaped base mesh; like MakeHuman's x/y/z_scale they are scaled by the ratio of the
// shaped body's extent to the base body's along each axis, so a garment keeps its
// distance from a very large or small body.
DressedGarment fitGarment(const MakehumanData& data, const ClothesProxy& clothes,
                          const Vertices& shaped_rest_vertices);

// The garment in a pose: skinned with the weights of its reference vertices, so it moves
// with the body exactly as the skin under it.
void poseGarment(const DressedGarment& garment, const std::vector<Eigen::Isometry3d>& transforms,
                 Vertices& out);

}  // namespace embody
