// A rendered image to fit, with exact ground truth: a body of the model (random shape
// within the prior, a given pose) seen through a pinhole camera by the synthetic camera
// (synth/render.h), its mask, and markers at the anchors' true projections plus noise.
// For the image fit's tests, benchmarks and evaluation. Metres, OpenCV's camera convention.
#pragma once

#include <cstdint>

#include "core/camera.h"
#include "core/mesh.h"
#include "model/bilinear_model.h"
#include "tracker/fit_input.h"

namespace embody {

struct FitSceneOptions {
  int width = 640, height = 480;  // pixels
  double focal_35mm = 50.0;       // the lens, 35 mm equivalent
  double distance_m = 4.5;        // camera to the body's centre (horizontally), looking at it
  // The camera's height above the floor (the body's soles); 0: level with the body's
  // centre. The camera looks at the centre either way (tilted when not level).
  double camera_height_m = 0.0;
  double yaw_rad = 0.0;   // the body turned about the vertical (0: facing the camera)
  double shape_sd = 0.6;  // the first shape_components coefficients ~ N(0, sd^2 var)
  int shape_components = 8;
  double marker_noise_px = 2.0;  // s.d. of the Gaussian noise on each marker coordinate
  uint64_t seed = 1;
};

struct FitScene {
  ShapeCoefficients x;
  PoseCoefficients y;
  Vertices mesh;         // world frame
  PinholeCamera camera;  // the truth the fitter must not see
  FloorInCamera floor;   // the truth of the floor (the soles' plane), tilt and roll included
  FitImage image;        // image, mask and markers: what the fitter gets
};

// `pose` empty: the model's rest pose. Throws embody::Error on bad options.
FitScene renderFitScene(const BilinearModel& model, const FitSceneOptions& options,
                        const PoseCoefficients& pose = {});

}  // namespace embody
