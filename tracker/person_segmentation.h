// Automatic person segmentation seeded by the fitted model (Hasler et al., CVPR 2010,
// Sec. 4.2, Fig. 5): the model fitted to a few markers is projected into the image, and its
// footprint initialises GrabCut (Rother et al., SIGGRAPH 2004; OpenCV's cv::grabCut,
// GC_INIT_WITH_MASK), whose output is the silhouette of the next fit. Pixels follow OpenCV
// (x right, y down, (0,0) the top-left pixel's centre); images BGR.
//
// Seeds, by the distance to the footprint's outline (lengths are fractions of the
// footprint's extent L = the longer side of its bounding box, so they scale with the
// person's size in the image):
//   inside, deeper than sure_foreground_erosion L     sure foreground (the torso's core)
//   marker-to-marker segments (limbs), inside the band  sure foreground
//   inside, deeper than probable_foreground_erosion L probable foreground
//   the rest of the footprint and a band of band_margin L around it: probable background
//     (hair, loose clothes and a misplaced limb are found there)
//   beyond the band, and outside the valid region:     sure background
// GrabCut runs on a crop (the band's bounding box plus context_margin L of sure background,
// whose colours teach the background model), downscaled so that its longer side is at most
// work_size_px (cv::grabCut costs about 0.5 us per pixel and iteration, sure pixels
// included: cropping and downscaling are what make it fit a frame); the result is upsampled
// and its outline refined at full resolution. Then the connected components that overlap
// the footprint are kept and their holes filled.
//
// GrabCut knows colours, not bodies: a thin limb of about the background's colour (skin
// before a beige wall) can be lost unless limb markers seed it, and background of the
// clothes' colour next to the person can join it (the paper's trees between the legs).
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "tracker/markers.h"

namespace embody {

// How the downscaled segmentation comes back to the image's resolution.
enum class SegmentationUpsampling {
  kThreshold,    // bilinear upsampling of the mask, thresholded at one half
  kGrabCutBand,  // then one full-resolution GrabCut pass (colour models frozen) in a thin
                 // band around the upsampled outline: recovers edges finer than a work pixel
  kLocalColour,  // then, in that band, each pixel joins the side (sure foreground or sure
                 // background) whose mean colour within 2 (band half-width) + 2 pixels is
                 // nearer: as sharp as kGrabCutBand for a tenth of its cost
};

struct PersonSegmentationOptions {
  // Seeds (fractions of the footprint's extent L, see above). The footprint is the model's:
  // its outline is uncertain by a few per cent of L, so only its core is sure.
  double sure_foreground_erosion = 0.05;
  double probable_foreground_erosion = 0.01;
  double band_margin = 0.12;     // clothes, hair and the fit's error beyond the footprint
  double context_margin = 0.06;  // sure background kept in the crop beyond the band
  // Limb segments between markers (COCO's skeleton and the model's hand/foot/head/pelvis
  // anchors to their neighbours) drawn this thick (work pixels) as sure foreground; markers
  // below min_marker_confidence are ignored.
  int marker_line_px = 2;
  double min_marker_confidence = 0.5;

  int iterations = 2;      // GrabCut's iterations (GMM re-estimation + min cut)
  int work_size_px = 200;  // longer side of the crop GrabCut runs on; 0 = full resolution
  SegmentationUpsampling upsampling = SegmentationUpsampling::kLocalColour;
  // kGrabCutBand, kLocalColour: half-width of the band decided again (image pixels; at
  // least the size of a work pixel).
  int refine_band_px = 2;

  // Post-processing. A connected component (8-neighbours) is kept when its overlap with the
  // footprint is at least min_component_overlap of the footprint's area, or half of its own
  // area. A hole is filled when smaller than max_hole_fraction of the mask's area, or when
  // at least half of it lies inside the footprint (a hole the model does not have).
  double min_component_overlap = 0.005;
  double max_hole_fraction = 0.01;

  // cv::grabCut seeds its k-means from cv::theRNG(): set to this for the call (and
  // restored), so that equal inputs give equal masks.
  uint64_t rng_seed = 0x5eed;

  // Throws embody::Error naming the first field out of range.
  void Check() const;
};

// What one segment() call did, for reports and figures.
struct PersonSegmentationStats {
  cv::Rect crop;       // image pixels GrabCut saw
  double scale = 1.0;  // work pixels per image pixel (<= 1)
  int footprint_px = 0;
  int sure_foreground_px = 0, probable_foreground_px = 0;  // seeds, work pixels
  int probable_background_px = 0, sure_background_px = 0;
  int components_kept = 0, components_dropped = 0, holes_filled = 0;
  int mask_px = 0;  // the result's area, image pixels
};

// The workspace of the segmentation: GrabCut's colour models and every buffer, reused
// across calls (cv::grabCut itself allocates its graph per call).
class PersonSegmenter {
 public:
  // `image`: CV_8UC3 BGR. `footprint`: CV_8UC1 of the image's size, nonzero where the fitted
  // model projects (tracker/model_silhouette.h renderModelMask with mask_downscale 1, or its
  // mask resized to the image). `markers`: optional 2D markers (image pixels) whose limb
  // segments seed sure foreground. `valid_region`: empty, or CV_8UC1 of the image's size,
  // nonzero where the image shows the person unoccluded; elsewhere is sure background for
  // GrabCut (an occluder is not the person) and 0 in the result. Writes `mask` (CV_8UC1, the
  // image's size, 255 = person, 0 elsewhere), reusing its buffer. Throws embody::Error for an empty
  // or non-CV_8UC3 image, a footprint or valid region that is empty where required, of another type
  // or size, a footprint with no pixels (in the valid region) or too few to learn a colour model
  // from, one that leaves no background, a marker that is not finite, or bad options.
  void segment(const cv::Mat& image, const cv::Mat& footprint,
               const std::vector<ImageMarker>& markers, const cv::Mat& valid_region,
               const PersonSegmentationOptions& options, cv::Mat& mask);
  // Without markers and valid region.
  void segment(const cv::Mat& image, const cv::Mat& footprint,
               const PersonSegmentationOptions& options, cv::Mat& mask);

  // The last call's GrabCut input (work pixels, the crop downscaled by stats().scale):
  // cv::GC_BGD, GC_FGD, GC_PR_BGD, GC_PR_FGD, as in Fig. 5's "input to GrabCut".
  const cv::Mat& seeds() const { return seeds_; }
  const PersonSegmentationStats& stats() const { return stats_; }

 private:
  // The GrabCut input (seeds_) from the work-scale footprint, valid region and markers.
  void makeSeeds(const std::vector<ImageMarker>& markers, const PersonSegmentationOptions& options,
                 double extent_px);
  // crop_person_ clipped to the band, its components and holes.
  void postProcess(const PersonSegmentationOptions& options, double extent_px);
  // kLocalColour in `labels` (a region of full_labels_) over `image` (the same region).
  void refineByLocalColour(const cv::Mat& image, int radius, cv::Mat& labels);

  PersonSegmentationStats stats_;
  // The crop at full resolution: footprint and valid region (0/255), each pixel's distance
  // to the footprint (pixels), the person (0/255) and the refinement's labels.
  cv::Mat footprint_crop_, valid_crop_, full_outside_px_, crop_person_, full_labels_;
  // The crop at work scale: image, footprint, valid region, distances to the footprint's
  // outline from inside and outside (work pixels), limb segments.
  cv::Mat work_image_, work_footprint_, work_valid_, inside_px_, outside_px_, marker_lines_;
  cv::Mat seeds_, labels_, work_person_;  // GrabCut's input and output, the person (0/255)
  cv::Mat bgd_model_, fgd_model_;         // GrabCut's colour models (1 x 65 CV_64FC1)
  cv::Mat init_image_, upsampled_, grown_, shrunk_;                 // scratch
  cv::Mat colour_, fg_colour_, bg_colour_, fg_weight_, bg_weight_;  // kLocalColour
  cv::Mat components_, component_stats_, centroids_;
  std::vector<int> overlap_;  // per component: pixels inside the footprint
  std::vector<uint8_t> keep_;
};

}  // namespace embody
