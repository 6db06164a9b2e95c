// The model's silhouette in one image: the projected mesh's footprint as a mask, and the
// rim (contour generator) vertices that lie on that footprint's outline, each with its
// outward 2-D normal. The fitter pairs these with the image silhouette (ICP; Hasler et al.,
// CVPR 2010, Sec. 3, Eq. 8: tracker/silhouette_correspondences.h) and scores the fit by the
// masks' overlap. Pixels follow OpenCV (x right, y down, pixel centres at integer
// coordinates); metres for every length; mesh vertices in the world frame.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "core/mesh.h"
#include "tracker/image_camera.h"

namespace embody {

struct ModelSilhouetteOptions {
  // The mask is rendered at 1 / mask_downscale of the image's resolution (each mask pixel
  // stands for a mask_downscale^2 block of image pixels, as cv::resize INTER_AREA would
  // make it): ceil(width / n) x ceil(height / n). 1 = the image's size.
  int mask_downscale = 1;
  // A rim vertex is on the outline when a background pixel centre of the mask lies within
  // this many image pixels of its projection (at least one mask pixel when downscaled).
  // Rim vertices farther inside are hidden behind the body, or fold back inside it.
  double outline_tolerance_px = 1.5;
  // Perspective: a triangle with a vertex nearer than this in front of the camera (camera
  // z, metres) is neither rendered nor used for the rim (no near-plane clipping).
  double min_depth_m = 1e-3;
  // Render only the triangles facing the camera: for a closed mesh the footprint is the
  // same (every ray into it enters through a front face) at half the cost. Leave it off
  // for a mesh with holes, whose back faces show through them.
  bool front_faces_only = false;

  // Throws embody::Error naming the first field out of range.
  void Check() const;
};

// A rim vertex whose projection is on the model's outline.
struct OutlineVertex {
  int vertex = 0;                                     // row in the mesh's vertices
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();    // its projection, image pixels
  Eigen::Vector2d normal = Eigen::Vector2d::UnitX();  // unit, out of the footprint
};

// The footprint of the triangles (filled, pixel centres inside or on a triangle) into
// `mask` (CV_8UC1, 255 inside, 0 outside) of the image's size over
// options.mask_downscale, reusing its buffer. Perspective: triangles with a vertex nearer
// than options.min_depth_m are skipped. Throws embody::Error on an empty mesh, a triangle
// index out of range, a camera of non-positive size or bad options.
void renderModelMask(const Vertices& vertices, const Triangles& triangles,
                     const ImageCamera& camera, const ModelSilhouetteOptions& options,
                     cv::Mat& mask);

// Intersection over union of the nonzero pixels of two masks (CV_8UC1, same size),
// counting only pixels where `valid_region` (CV_8UC1 of the same size, nonzero = known)
// is nonzero; an empty valid_region counts every pixel. 1 when both masks are empty
// there (they agree). Throws embody::Error on a wrong type or size.
double silhouetteIoU(const cv::Mat& mask_a, const cv::Mat& mask_b,
                     const cv::Mat& valid_region = cv::Mat());

// The workspace and result of one model silhouette; compute() every frame, reusing every
// buffer (no allocation once the sizes are stable).
class ModelSilhouette {
 public:
  // `vertices`: #V x 3, metres, world; `triangles`: #F x 3, counter-clockwise seen from
  // outside. Renders the mask, classifies each triangle as facing the camera or not
  // (normal . camera.viewDirection(centroid) < 0), marks rim vertices (used by a front-
  // and a back-facing triangle) and keeps those on the mask's outline. A vertex's normal is
  // the area-weighted mean of its triangles' normals; its 2-D normal is the normal of the
  // image of the plane through its viewing ray with that normal (the 3-D normal with its
  // component along the view direction removed), which is the outline's normal at a true
  // limb point under either projection. Throws embody::Error like renderModelMask and on
  // bad options.
  void compute(const Vertices& vertices, const Triangles& triangles, const ImageCamera& camera,
               const ModelSilhouetteOptions& options = {});

  // CV_8UC1, 255 inside the footprint; the image's size over options.mask_downscale.
  const cv::Mat& mask() const { return mask_; }
  // The rim vertices on the outline, in vertex order.
  const std::vector<OutlineVertex>& outline() const { return outline_; }
  // #V x 3, unit, area-weighted (zero for a vertex of no triangle or degenerate ones).
  const Vertices& vertexNormals() const { return vertex_normals_; }
  // Rim vertices before the outline test (hidden ones included).
  int rimVertexCount() const { return rim_count_; }

 private:
  cv::Mat mask_;
  std::vector<OutlineVertex> outline_;
  Vertices vertex_normals_;
  std::vector<Eigen::Vector2d> pixels_;       // projections, image pixels
  std::vector<Eigen::Vector2d> mask_pixels_;  // the same in mask pixels (downscaled)
  std::vector<uint8_t> usable_;               // perspective: in front of min_depth_m
  std::vector<uint8_t> facing_;               // per vertex: bit 0 front, bit 1 back triangle
  int rim_count_ = 0;
};

}  // namespace embody
