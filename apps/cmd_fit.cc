// `embody fit`: pose, shape and camera of one person from images with masks and markers
// (tracker/image_fit.h; the fit file is docs/fit-input.md's). Writes per image the fitted
// mesh (OBJ and PLY, metres, that image's camera frame) and an overlay PNG, the rest-pose
// mesh, and a JSON report.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "apps/commands.h"
#include "apps/progress.h"
#include "capture/ply.h"
#include "core/error.h"
#include "display/overlay.h"
#include "model/bilinear_model.h"
#include "synth/default_models.h"
#include "tracker/fit_input.h"
#include "tracker/image_fit.h"

namespace embody::apps {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

void writeObj(const fs::path& file, const Vertices& vertices, const Triangles& triangles) {
  std::ofstream out(file);
  if (!out) throw Error("cannot write " + file.string());
  out << "# embody fit: metres, the image's camera frame (x right, y down, z forward)\n";
  for (int v = 0; v < vertices.rows(); ++v) {
    out << "v " << vertices(v, 0) << ' ' << vertices(v, 1) << ' ' << vertices(v, 2) << '\n';
  }
  for (int f = 0; f < triangles.rows(); ++f) {
    out << "f " << triangles(f, 0) + 1 << ' ' << triangles(f, 1) + 1 << ' ' << triangles(f, 2) + 1
        << '\n';
  }
  if (!out) throw Error("cannot write " + file.string());
}

// The fitted mesh in its camera's frame, so every image's mesh is where its camera sees it.
Vertices inCameraFrame(const FittedImage& image) {
  Vertices out(image.mesh.rows(), 3);
  for (int v = 0; v < image.mesh.rows(); ++v) {
    out.row(v) = (image.camera.cam_from_world * image.mesh.row(v).transpose()).transpose();
  }
  return out;
}

cv::Mat overlayImage(const FitImage& input, const FittedImage& fitted, const BilinearModel& model) {
  cv::Mat canvas = input.image.clone();
  std::vector<Overlay> overlays;
  // The image silhouette's contour (green) and the fitted body's outline (magenta).
  for (const auto& [mask, colour] : {std::pair{input.mask, cv::Scalar(80, 220, 80)}}) {
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
    for (const auto& contour : contours) {
      Overlay o{{}, colour, 1, true, false};
      for (const cv::Point& p : contour) o.points_px.emplace_back(p.x, p.y);
      overlays.push_back(std::move(o));
    }
  }
  ModelSilhouette silhouette;
  silhouette.compute(fitted.mesh, model.triangles(), fitted.camera);
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(silhouette.mask().clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
  for (const auto& contour : contours) {
    Overlay o{{}, cv::Scalar(220, 60, 220), 1, true, false};
    for (const cv::Point& p : contour) o.points_px.emplace_back(p.x, p.y);
    overlays.push_back(std::move(o));
  }
  // Markers as given (red) and where the fitted body puts them (yellow).
  Overlay given{{}, cv::Scalar(40, 40, 230), 7, false, true};
  Overlay placed{{}, cv::Scalar(40, 220, 230), 5, false, true};
  for (const FittedMarker& m : fitted.markers) {
    given.points_px.emplace_back(m.given_px.cast<float>());
    placed.points_px.emplace_back(m.fitted_px.cast<float>());
  }
  overlays.push_back(given);
  overlays.push_back(placed);
  drawOverlays(overlays, canvas);
  return canvas;
}

json cameraJson(const ImageCamera& camera) {
  json j;
  j["projection"] = camera.isPerspective() ? "perspective" : "orthographic";
  const Eigen::Matrix3d R = camera.cam_from_world.linear();
  j["R"] = {{R(0, 0), R(0, 1), R(0, 2)}, {R(1, 0), R(1, 1), R(1, 2)}, {R(2, 0), R(2, 1), R(2, 2)}};
  const Eigen::Vector3d t = camera.cam_from_world.translation();
  j["t_m"] = {t.x(), t.y(), t.z()};
  if (camera.isPerspective()) {
    const Eigen::Matrix3d& K = camera.K;
    j["K"] = {
        {K(0, 0), K(0, 1), K(0, 2)}, {K(1, 0), K(1, 1), K(1, 2)}, {K(2, 0), K(2, 1), K(2, 2)}};
    j["focal_35mm"] = K(0, 0) / camera.width * 36.0;
  } else {
    j["scale_px_per_m"] = camera.scale_px_per_m;
  }
  return j;
}

std::vector<double> toVector(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }

}  // namespace

void addImageFitOptions(CLI::App* sub, ImageFitOptions& options) {
  sub->add_option("--iterations", options.max_iterations, "The fit's iteration cap")
      ->capture_default_str();
  sub->add_option("--orthographic-iterations", options.orthographic_iterations,
                  "Iterations before the perspective camera")
      ->capture_default_str();
  sub->add_option("--shape-prior-weight", options.shape_prior_weight,
                  "Weight of the shape prior (the coefficients' variances)")
      ->capture_default_str();
  sub->add_option("--silhouette-weight", options.silhouette_weight,
                  "The silhouette planes' total weight against the markers'")
      ->capture_default_str();
  sub->add_option("--silhouette-inside-weight", options.silhouette_inside_weight,
                  "Weight of silhouette pairs where the body lies inside the silhouette (clothes)")
      ->capture_default_str();
  sub->add_flag("!--no-keep-size", options.keep_size,
                "Leave the Laplace-deformed body at its size (ImageFitOptions::keep_size)");
  sub->add_option("--max-lean-deg", options.max_lean_deg,
                  "With a floor: how far the loop's body may lean from the vertical (degrees)")
      ->capture_default_str();
  sub->add_option("--focal-prior-mm", options.perspective.focal_prior_35mm,
                  "The focal prior's lens, 35 mm equivalent (0: none)")
      ->capture_default_str();
  sub->add_option("--focal-prior-sd", options.perspective.focal_prior_log_sd,
                  "The focal prior's s.d. of log f")
      ->capture_default_str();
  sub->add_option("--refinement-steps", options.refinement_steps,
                  "Steps of the refinement in the model's coefficients after the loop (0: none)")
      ->capture_default_str();
  sub->add_flag("!--no-refine-focal", options.refine_focal,
                "Hold each unknown focal length at the loop's in the refinement");
  sub->add_option("--refine-inside-weight", options.refinement.silhouette_inside_weight,
                  "The refinement's weight of pairs where the body lies inside the silhouette")
      ->capture_default_str();
  sub->add_option("--refine-pose-components", options.refinement.pose_components_per_part,
                  "The refinement's pose components per body part")
      ->capture_default_str();
  sub->add_option("--refine-shape-components", options.refinement.shape_components,
                  "The refinement's shape components")
      ->capture_default_str();
  sub->add_option("--refine-pose-prior", options.refinement.pose_prior_weight,
                  "The refinement's pose prior weight")
      ->capture_default_str();
  sub->add_option("--refine-silhouette-weight", options.refinement.silhouette_weight,
                  "The refinement's silhouette pairs' total weight against the markers'")
      ->capture_default_str();
  sub->add_option("--refine-focal-prior", options.refinement.focal_prior_weight,
                  "The refinement's focal prior weight against the markers'")
      ->capture_default_str();
  sub->add_option("--refine-shape-prior", options.refinement.shape_prior_weight,
                  "The refinement's shape prior weight")
      ->capture_default_str();
  sub->add_option("--refine-floor-sigma", options.refinement.floor_sigma_m,
                  "The refinement's floor residual unit (metres; smaller holds the feet closer)")
      ->capture_default_str();
}

Command addFitCommand(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "fit", "Fit pose, shape and camera of one person to images with masks and markers");
  struct Args {
    std::string input;
    std::string out = "fit";
    std::string model = defaultModelPath().string();
    ImageFitOptions options;
    bool markers_only = false;
    bool orthographic = false;
    bool quiet = false;
  };
  auto args = std::make_shared<Args>();
  sub->add_option("input", args->input, "Fit file (JSON, docs/fit-input.md)")->required();
  sub->add_option("--out", args->out, "Output folder")->capture_default_str();
  sub->add_option("--model", args->model, "Model file (.embodymd)")->capture_default_str();
  addImageFitOptions(sub, args->options);
  sub->add_flag("--orthographic", args->orthographic, "Keep the orthographic camera throughout");
  sub->add_flag("--markers-only", args->markers_only, "Leave the silhouette out (markers alone)");
  sub->add_flag("--quiet", args->quiet, "No progress on the terminal");
  return {sub, [args] {
            const FitInput input = readFitInput(args->input);
            if (!fs::exists(args->model)) {
              throw Error("no model at " + args->model + " (scripts/setup.sh builds the default)");
            }
            const BilinearModel model = BilinearModel::load(args->model);
            ImageFitOptions options = args->options;
            options.use_silhouette = !args->markers_only;
            if (args->orthographic) options.orthographic_iterations = options.max_iterations;
            options.scale = input.resolvedScale();
            if (options.scale == ScaleReference::kPersonHeight) {
              options.person_height_m = *input.person_height_m;
            }
            ImageFitter fitter(model);
            ProgressBar progress(!args->quiet);
            const ImageFitResult result =
                fitter.fit(input.images, options,
                           [&](int done, int total) { progress.update("fit", done, total); });
            const fs::path out(args->out);
            fs::create_directories(out);
            json report;
            report["units"] = "metres; pixels; cameras x right, y down, z forward";
            report["model"] = args->model;
            report["converged"] = result.converged;
            report["kept_iteration"] = result.kept_iteration;
            report["refined_steps"] = result.refined_steps;
            report["seconds"] = result.seconds;
            report["scale_reference"] = scaleReferenceName(result.scale);
            if (result.scale == ScaleReference::kNone) {
              report["scale_note"] = "size from the model's prior (unscaled)";
            }
            report["shape"] = toVector(result.x.x);
            if (result.measurements) {
              const BodyMeasurements& m = *result.measurements;
              report["measurements"] = {{"height_m", m.height_m},
                                        {"weight_kg", m.weight_kg},
                                        {"chest_girth_m", m.chest_girth_m},
                                        {"waist_girth_m", m.waist_girth_m},
                                        {"hip_girth_m", m.hip_girth_m}};
            }
            for (const ImageFitIteration& it : result.iterations) {
              report["iterations"].push_back({{"marker_rms_px", it.marker_rms_px},
                                              {"silhouette_rms_px", it.silhouette_rms_px},
                                              {"iou", it.iou},
                                              {"change_m", it.change_m},
                                              {"perspective", it.perspective},
                                              {"refinement", it.refinement},
                                              {"score", it.score},
                                              {"seconds", it.seconds}});
            }
            writePly(out / "rest.ply", result.rest_mesh, model.triangles());
            writeObj(out / "rest.obj", result.rest_mesh, model.triangles());
            for (size_t i = 0; i < result.images.size(); ++i) {
              const FittedImage& fitted = result.images[i];
              const std::string stem = "image" + std::to_string(i);
              const Vertices mesh = inCameraFrame(fitted);
              writePly(out / (stem + ".ply"), mesh, model.triangles());
              writeObj(out / (stem + ".obj"), mesh, model.triangles());
              const fs::path overlay = out / (stem + "_overlay.png");
              if (!cv::imwrite(overlay.string(), overlayImage(input.images[i], fitted, model))) {
                throw Error("cannot write " + overlay.string());
              }
              json image;
              image["file"] = input.images[i].image_file.string();
              image["camera"] = cameraJson(fitted.camera);
              image["camera_rms_px"] = fitted.camera_rms_px;
              image["iou"] = fitted.iou;
              image["pose"] = toVector(fitted.y.y);
              if (fitted.floor) {
                image["floor"] = {
                    {"camera_height_m", fitted.floor->camera_height_m},
                    {"tilt_deg", *fitted.floor->tilt_rad * 180.0 / M_PI},
                    {"roll_deg", *fitted.floor->roll_rad * 180.0 / M_PI},
                    {"orientation",
                     result.scale == ScaleReference::kFloor ? "given" : "estimated from the body"},
                    {"floor_gap_m", fitted.floor_gap_m}};
              }
              for (const FittedMarker& m : fitted.markers) {
                image["markers"][std::string(markerName(m.marker))] = {
                    {"given_px", {m.given_px.x(), m.given_px.y()}},
                    {"fitted_px", {m.fitted_px.x(), m.fitted_px.y()}}};
              }
              for (Marker m : fitted.ignored_markers) {
                image["ignored_markers"].push_back(std::string(markerName(m)));
              }
              report["images"].push_back(image);
            }
            std::ofstream(out / "report.json") << report.dump(2) << '\n';
            if (result.measurements) {
              std::printf("height %.3f m, weight %.1f kg (scale: %s), ",
                          result.measurements->height_m, result.measurements->weight_kg,
                          result.scale == ScaleReference::kNone ? "none, the model's prior"
                                                                : scaleReferenceName(result.scale));
            }
            std::printf("IoU %.3f, %zu iterations, %.2f s -> %s\n",
                        result.images.empty() ? 0.0 : result.images[0].iou,
                        result.iterations.size(), result.seconds, out.string().c_str());
            return 0;
          }};
}

}  // namespace embody::apps
