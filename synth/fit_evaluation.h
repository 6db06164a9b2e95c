// `embody eval fit`: the image fit (tracker/image_fit.h) on rendered, dressed, haired
// MakeHuman subjects the model was never trained on (a population drawn with a seed the
// database never used), scored against the synthetic world's exact truth. Cases:
//   frontal            one view, a normal lens (40-60 mm equivalent) the fitter is not told;
//   unknown_focal      one view: half of them near with a wide lens (20-30 mm, 1.5-2.5 m:
//                      strong perspective), half a lens of 24-85 mm (log-uniform) at
//                      the distance that frames the person (long lenses far);
//   multi4             4 images of one subject, different poses, views and lenses, one shape;
//   occluded           one view, the lower body hidden (valid region: above the hips);
//   loose_clothes      one view in a dress or a coat;
//   auto_segmentation  one view, no mask given (the fit segments the image itself).
// Each case runs with each scale reference (floor, camera_height, person_height, none).
// Markers are the true projections plus 3 px of noise, 15 % dropped (synth/fit_eval_scene.h).
// Units in the results: centimetres, kilograms, millimetres, percent, seconds.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "body/makehuman.h"
#include "model/bilinear_model.h"
#include "model/topology.h"
#include "tracker/image_fit.h"

namespace embody {

struct EvalScene;  // synth/fit_eval_scene.h

inline constexpr std::array<const char*, 6> kFitEvaluationCases{
    "frontal", "unknown_focal", "multi4", "occluded", "loose_clothes", "auto_segmentation"};

struct FitEvaluationOptions {
  int subjects = 20;
  uint64_t seed = 2026;                // the population's (the default database's is 1)
  std::vector<std::string> cases;      // empty: all of kFitEvaluationCases
  std::vector<ScaleReference> scales;  // empty: all four
  // Also the orthographic-only and markers-only fits of `frontal`, the symmetric
  // (clothes-blind) fit of `loose_clothes`, independent per-image fits of `multi4`, and
  // for `frontal` and `multi4` the paper's loop alone (no refinement in coefficients).
  bool comparisons = true;
  std::filesystem::path shared_data_dir;  // real backdrops (its real/); empty: procedural only
  ImageFitOptions fit;
  // Tell the fitter each camera's true intrinsics (the acceptance's cases do not): what the
  // focal length's uncertainty costs.
  bool intrinsics_given = false;
  // Render the subjects without clothes and hair (the same scenes otherwise): what the
  // clothes cost.
  bool naked = false;
  int threads = 1;  // subjects fitted in parallel (each fit on one core)
  // When set, each subject's case is written there as a fit file `embody fit` reads
  // (subject<i>_<case>/fit.json: floor and person height given, the strongest used, and
  // the intrinsics with intrinsics_given) with truth.json beside it (measurements, focal
  // lengths).
  std::filesystem::path dump_dir;
  // When set, one JSON object per fit is written there, a line each (subject, case,
  // scale, variant, the truth's stature and weight, the signed errors).
  std::filesystem::path records_path;
  void Check() const;
};

// Means over the fits of one case, scale reference and variant. NaN where not measured.
struct FitErrors {
  int fits = 0;      // that finished
  int failures = 0;  // that threw (their messages in FitEvaluation::failures)
  double height_cm = 0, weight_kg = 0;
  double girth_cm = 0;  // chest, waist and hip pooled
  // Signed means (estimate - truth): how much of each error is a bias.
  double height_cm_bias = 0, weight_kg_bias = 0, girth_cm_bias = 0;
  double girth_ratio_pct = 0;   // girth / height against the truth's, scale-free
  double vertex_mm = 0;         // rest mesh, translation aligned
  double vertex_mm_scaled = 0;  // the same after scaling to the true stature
  double posed_mm = 0;          // posed mesh in the camera frame, translation aligned
  double iou = 0;               // the fitted body's footprint against the true person mask
  double focal_pct = 0;         // perspective fits
  double focal_pct_near = 0;    // those of strong perspective: within 2.5 m, 35 mm or wider
  int near_fits = 0;
  double seconds = 0;  // per fit
  // multi4: the s.d. of the height error over subjects (shared shape: one per subject;
  // independent: one per image), and the independent fits' own spread within a subject.
  double height_cm_spread = 0;
  double height_cm_spread_within = 0;
};

struct FitEvaluation {
  int subjects = 0;
  // [case][scale reference name]; [variant][case][scale] for the comparisons
  // ("orthographic_only", "markers_only", "symmetric", "independent", "paper_loop") and
  // the references ("projected_truth"; "metrology_prior_lens": floorMetrologyHeight at
  // the fit's lens prior less the same at the true focal length, height only).
  std::map<std::string, std::map<std::string, FitErrors>> cases;
  std::map<std::string, std::map<std::string, std::map<std::string, FitErrors>>> comparisons;
  std::vector<std::string> failures;  // "subject 3, multi4, floor: <message>"
};

// Single-view metrology on the floor: the height above the floor of the true posed body's
// highest point (along gravity), from the exact image of it and of its lowest point, the
// true floor and a camera of focal length `focal_px` (the true camera's principal point
// and square pixels): the lowest point's ray meets the floor, the highest point's ray is
// met on the vertical through that foot (least squares). What the image and the floor say
// about the stature when the focal length is taken to be `focal_px`.
double floorMetrologyHeight(const EvalScene& scene, double focal_px);

// `topology`: the model's (the database's it was trained on). `progress(done, total)`
// after each subject. Throws embody::Error on bad options or an unknown case name.
FitEvaluation evaluateFit(const MakehumanData& data, const TrackingTopology& topology,
                          const BilinearModel& model, const FitEvaluationOptions& options,
                          const std::function<void(int, int)>& progress = {});

}  // namespace embody
