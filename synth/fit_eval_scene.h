// The scenes `embody eval fit` fits: a MakeHuman subject the model was never trained on
// (synth/population.h), dressed, with hair, posed, standing on a floor and seen by a pinhole
// camera over a backdrop; what the fitter gets (FitImage) and the exact truth it is scored
// against. Units: metres and pixels. The world is the floor frame: y up, the floor at y = 0,
// the subject's root joint (MakeHuman's "root" bone's head) above the origin, the subject
// facing +z and standing on the floor (the lowest point of the body and of what it wears,
// shoes say, at y = 0). Cameras in OpenCV's convention (core/camera.h).
//
// Drawing: the skin (a skin texture), then each garment, then the hair, all in the mask.
// Hair proxies are fitted and posed like garments (body/clothes.h). Some hair and clothes
// textures rely on alpha (strands drawn on transparent cards); the renderer has none, so
// such meshes are drawn solid, their transparent texels filled with the mean colour of the
// opaque ones: hair looks like a helmet of hair, slightly fuller than MakeHuman shows it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "body/makehuman.h"
#include "core/body_measurements.h"
#include "core/camera.h"
#include "core/mesh.h"
#include "model/bilinear_model.h"
#include "model/topology.h"
#include "synth/population.h"
#include "synth/render.h"
#include "tracker/fit_input.h"

namespace embody {

struct EvalSceneOptions {
  int width = 640, height = 480;  // pixels
  double focal_35mm = 50;         // lens, 35 mm equivalent: focal_px = focal_35mm / 36 * width
  // Horizontal, camera to the subject's root joint. 4.2 m frames a 2 m person whole with the
  // other defaults (the view spans -0.27 .. 2.02 m over the root); at 3.6 m it would cut the
  // heads of people taller than 1.85 m.
  double distance_m = 4.2;
  double camera_height_m = 1.3;   // the camera's centre above the floor
  double look_at_height_m = 0.9;  // the camera looks at this height above the floor, over the
                                  // root joint (so the tilt is atan((camera - look) / distance))
  double roll_deg = 0;            // about the optical axis; positive turns image x towards image y
  double azimuth_deg = 0;         // the camera around the vertical (0: in front, on +z; 90: on +x)
  std::string pose = "rest";      // a MakeHuman pose (MakehumanData::poses) or "rest"
  std::vector<std::string> clothes;  // MakeHuman clothes proxies, drawn in this order
  std::string hair;                  // a MakeHuman hair proxy (MakehumanData::hair_names); "" bald
  // Skin texture (MakehumanData::skin_names); "" picks young/middleage/old by the
  // subject's age, african/asian/caucasian by its largest ethnic weight, and its gender.
  std::string skin;
  // Index into the backdrops given to render(); without backdrops, the seed of
  // proceduralBackground (synth/sequence.h). The backdrop is an image, not a scene: a
  // rolled camera sees it turned by the roll (about the image centre, scaled to cover).
  int backdrop = 0;
  double marker_noise_px = 3.0;  // s.d. of the Gaussian noise on each marker coordinate
  // Probability that each marker is left out. At least kMinEvalMarkers of those that can
  // be given (inside the image and the valid region) are always kept.
  double marker_drop = 0.15;
  // The lower body occluded: valid_region is 255 only on the head's side of the line through
  // the hips' midpoint (COCO's left/right hip keypoints) perpendicular to the image of the
  // vertical there; markers whose true point is outside the valid region are not given.
  bool occlude_lower_body = false;
  RenderOptions render;  // light, shading, sensor noise (its noise_seed is derived from seed)
  uint64_t seed = 1;     // marker noise and drops, sensor noise
  void Check() const;    // throws embody::Error naming the first field out of range
};

inline constexpr int kMinEvalMarkers = 6;

struct EvalScene {
  // What the fitter gets: image, mask (body, clothes and hair), markers (confidence 1, each
  // the true projection plus noise, inside the image; points hidden behind the body are
  // still given, as a detector guesses them) and valid_region (empty unless
  // occlude_lower_body). K and floor are NOT set: the evaluation decides what to give.
  FitImage image;
  PinholeCamera camera;  // truth: cam_from_world from the floor frame
  FloorInCamera floor;   // truth: camera height, tilt and roll (tracker/fit_input.h)
  // The naked subject in the model's tracking topology: at rest in MakeHuman's body frame
  // (y up, facing +z, MakeHuman's placement), and posed in the camera frame. #V x 3, metres.
  Vertices rest_tracking;
  Vertices posed_tracking;
  // The naked body's measurements (body/measure.h measureBody on the full rest mesh): the
  // stature is to the scalp, not the hair's top.
  BodyMeasurements truth;
};

// The model's anchors (model/bilinear_model.h ModelMarkers: head top, fingertips, toe tips,
// lower abdomen), by ModelMarkers' own definition applied to a rest (A-pose) mesh of the
// tracking topology, e.g. topology.select(data.mesh.vertices) (the unshaped base mesh, a
// stand-in for the model's template, the training subjects' mean). Tracking vertex ids.
// Throws embody::Error on an empty mesh or one in which an anchor cannot be found.
ModelMarkers anchorsOfRestMesh(const Vertices& rest_tracking);

// Backdrops from the shared data's real footage, width x height (scaled to cover, then
// centre-cropped), CV_8UC3: [0] the hall of real/walk_hall.mp4 without its walker (the
// temporal median of its frames), [1] real/ryota.png with the person (ryota_mask.png,
// dilated) inpainted (cv::inpaint; that photo's background was removed, so this one is
// nearly black). Empty when the directory lacks those files; throws embody::Error when
// they are present but unreadable.
std::vector<cv::Mat> realBackdrops(const std::filesystem::path& shared_data_dir, int width,
                                   int height);

// Renders eval scenes. Heavy things are made once and kept: COCO keypoints, the anchors,
// loaded proxies and textures, the rasteriser's buffers. Not thread-safe (one per thread).
// `data` and `topology` (the model's: that of the database it was trained on) are borrowed
// and must outlive it.
class EvalSceneRenderer {
 public:
  // `anchors`: tracking vertex ids of the six anchor markers. Pass the fitted model's
  // markers() when it is at hand, so that the markers mean what the fitter thinks they do;
  // the default, anchorsOfRestMesh(topology.select(data.mesh.vertices)), picks the default
  // model's head top, hands and pelvis but toe tips 3 cm off its own. Throws embody::Error
  // when the topology is not of this body or an anchor is out of range.
  EvalSceneRenderer(const MakehumanData& data, const TrackingTopology& topology,
                    const std::optional<ModelMarkers>& anchors = std::nullopt);
  ~EvalSceneRenderer();
  EvalSceneRenderer(const EvalSceneRenderer&) = delete;
  EvalSceneRenderer& operator=(const EvalSceneRenderer&) = delete;

  const ModelMarkers& anchors() const;

  // One scene of `subject` (its shape; its measurements are recomputed). Deterministic:
  // equal inputs give identical scenes. Throws embody::Error on bad options (naming the
  // field), an unknown pose, garment, hair or skin, or a backdrop index outside `backdrops`.
  EvalScene render(const Subject& subject, const EvalSceneOptions& options,
                   const std::vector<cv::Mat>& backdrops = {});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace embody
