#include "synth/fit_evaluation.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <fstream>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <thread>

#include "capture/ply.h"
#include "core/error.h"
#include "core/random.h"
#include "synth/fit_eval_scene.h"
#include "synth/population.h"
#include "tracker/image_camera.h"
#include "tracker/model_silhouette.h"

namespace embody {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
const std::vector<cv::Mat> kNoBackdrops;

// Hair a photo would show (not the beards and moustache among MakeHuman's hair proxies).
const std::vector<std::string> kHair{"bob01",   "bob02", "short01",    "short02", "short03",
                                     "short04", "curly", "ponytail01", "long01",  "afro01"};

// What a subject wears in a case: everyday clothes and shoes, or a dress or a coat.
std::vector<std::string> outfit(bool male, bool loose, Random& random) {
  const std::string shoes = "shoes0" + std::to_string(1 + random.index(6));
  if (loose) {
    if (male) return {"male_casualsuit0" + std::to_string(1 + random.index(6)), "Coat", shoes};
    const std::vector<std::string> dresses{"F_Dress_01", "F_Dress_02",    "F_Dress_03",
                                           "F_Dress_04", "Cocktaildress", "TubeDress"};
    return {dresses[random.index(static_cast<int>(dresses.size()))], shoes};
  }
  if (male) return {"male_casualsuit0" + std::to_string(1 + random.index(6)), shoes};
  const std::vector<std::string> suits{"female_casualsuit01", "female_casualsuit02",
                                       "female_sportsuit01"};
  return {suits[random.index(3)], shoes};
}

const std::vector<std::string> kStandingPoses{
    "rest", "standing01", "standing02", "standing03", "standing04", "standing05", "standing06"};

// A camera at `distance_m` that frames a standing person with the lens.
EvalSceneOptions viewOf(double focal_35mm, double distance_m, double azimuth_deg, Random& random) {
  EvalSceneOptions o;
  o.focal_35mm = focal_35mm;
  o.distance_m = distance_m;
  o.azimuth_deg = azimuth_deg;
  o.camera_height_m = random.uniform(1.0, 1.6);
  o.look_at_height_m = 0.9;
  o.roll_deg = random.uniform(-3, 3);
  return o;
}

// The distance at which the lens's vertical view spans `view_m` at the subject.
double framingDistance(double focal_35mm, int width, int height, double view_m) {
  const double focal_px = focal_35mm / 36.0 * width;
  return focal_px * view_m / height;
}

// A case's scenes; `real_backdrop[i]`: scene i before the real hall (its backdrop index
// 0), else the procedural room (its backdrop the room's seed).
std::vector<EvalSceneOptions> caseScenes(const std::string& name, bool male, Random& random,
                                         bool have_real, std::vector<bool>& real_backdrop) {
  std::vector<EvalSceneOptions> scenes;
  auto standing = [&] {
    return kStandingPoses[random.index(static_cast<int>(kStandingPoses.size()))];
  };
  auto frontal = [&] {
    const double focal = random.uniform(40, 60);
    EvalSceneOptions o = viewOf(focal, framingDistance(focal, 640, 480, random.uniform(2.3, 2.8)),
                                random.uniform(-20, 20), random);
    o.pose = standing();
    return o;
  };
  if (name == "frontal" || name == "occluded" || name == "loose_clothes" ||
      name == "auto_segmentation") {
    scenes.push_back(frontal());
    scenes.back().occlude_lower_body = name == "occluded";
  } else if (name == "unknown_focal") {
    // Half the views near with a wide lens (strong perspective: 20-30 mm framing 2.05-2.25
    // m of view, 1.5-2.5 m away), half of any lens at the distance that frames the person.
    const bool near = random.uniform() < 0.5;
    const double focal =
        near ? random.uniform(20, 30) : std::exp(random.uniform(std::log(24.0), std::log(85.0)));
    const double view_m = near ? random.uniform(2.05, 2.25) : random.uniform(2.3, 3.0);
    scenes.push_back(
        viewOf(focal, framingDistance(focal, 640, 480, view_m), random.uniform(-20, 20), random));
    scenes.back().pose = standing();
  } else if (name == "multi4") {
    const double base = random.uniform(-15, 15);
    for (double azimuth : {0.0, 45.0, 90.0, 180.0}) {
      const double focal = random.uniform(35, 60);
      scenes.push_back(viewOf(focal, framingDistance(focal, 640, 480, random.uniform(2.3, 2.8)),
                              base + azimuth + random.uniform(-10, 10), random));
      scenes.back().pose = standing();
    }
  } else {
    throw Error("eval fit: unknown case \"" + name + "\"");
  }
  const std::vector<std::string> clothes = outfit(male, name == "loose_clothes", random);
  const std::string hair = kHair[random.index(static_cast<int>(kHair.size()))];
  real_backdrop.clear();
  for (EvalSceneOptions& o : scenes) {
    o.clothes = clothes;
    o.hair = hair;
    // Half the scenes before the real hall when there is one, the others the procedural room.
    real_backdrop.push_back(have_real && random.uniform() < 0.5);
    o.backdrop = real_backdrop.back() ? 0 : random.index(1 << 20);
    o.seed = random.next();
  }
  return scenes;
}

// One fit's figures against the truth.
struct Record {
  std::string case_name, scale, variant;  // variant "" for the fit itself
  int subject = -1;
  bool failed = false;
  std::string failure;
  double true_height_m = kNaN, true_weight_kg = kNaN;
  double height_cm = kNaN, weight_kg = kNaN, girth_cm = kNaN, girth_ratio_pct = kNaN;
  double girth_cm_signed = kNaN;
  double vertex_mm = kNaN, vertex_mm_scaled = kNaN, posed_mm = kNaN, iou = kNaN;
  double focal_pct = kNaN, seconds = kNaN;
  bool near = false;
  int group = -1;  // independent multi4 fits of one subject share it
};

Vertices centred(const Vertices& v) { return v.rowwise() - v.colwise().mean(); }

double meanDistanceMm(const Vertices& a, const Vertices& b) {
  return 1e3 * (a - b).rowwise().norm().mean();
}

// The shape's figures: measurements and the rest mesh against the truth.
void scoreShape(const EvalScene& scene, const BodyMeasurements& m, const Vertices& rest_mesh,
                Record& r) {
  const BodyMeasurements& truth = scene.truth;
  r.true_height_m = truth.height_m;
  r.true_weight_kg = truth.weight_kg;
  r.height_cm = 100 * (m.height_m - truth.height_m);
  r.weight_kg = m.weight_kg - truth.weight_kg;
  const double fitted[3] = {m.chest_girth_m, m.waist_girth_m, m.hip_girth_m};
  const double real[3] = {truth.chest_girth_m, truth.waist_girth_m, truth.hip_girth_m};
  r.girth_cm = r.girth_ratio_pct = r.girth_cm_signed = 0;
  for (int g = 0; g < 3; ++g) {
    r.girth_cm += 100 * std::abs(fitted[g] - real[g]) / 3;
    r.girth_cm_signed += 100 * (fitted[g] - real[g]) / 3;
    const double ratio = real[g] / truth.height_m;
    r.girth_ratio_pct += 100 * std::abs(fitted[g] / m.height_m - ratio) / ratio / 3;
  }
  const Vertices rest = centred(rest_mesh), true_rest = centred(scene.rest_tracking);
  r.vertex_mm = meanDistanceMm(rest, true_rest);
  r.vertex_mm_scaled = meanDistanceMm(rest * (truth.height_m / m.height_m), true_rest);
}

void score(const BilinearModel& model, const std::vector<EvalScene>& scenes,
           const ImageFitResult& fit, Record& r) {
  r.seconds = fit.seconds;
  if (fit.measurements) scoreShape(scenes[0], *fit.measurements, fit.rest_mesh, r);
  double posed = 0, iou = 0, focal = 0;
  int perspective = 0;
  cv::Mat footprint;
  for (size_t i = 0; i < scenes.size(); ++i) {
    const FittedImage& image = fit.images[i];
    const Eigen::Isometry3d& T = image.camera.cam_from_world;
    Vertices in_camera =
        (image.mesh * T.linear().transpose()).rowwise() + T.translation().transpose();
    posed += meanDistanceMm(centred(in_camera), centred(scenes[i].posed_tracking));
    renderModelMask(image.mesh, model.triangles(), image.camera, {}, footprint);
    iou += silhouetteIoU(footprint, scenes[i].image.mask, scenes[i].image.valid_region);
    if (image.camera.isPerspective()) {
      focal += 100 * std::abs(image.camera.K(0, 0) / scenes[i].camera.K(0, 0) - 1);
      ++perspective;
    }
  }
  r.posed_mm = posed / scenes.size();
  r.iou = iou / scenes.size();
  if (perspective) r.focal_pct = focal / perspective;
}

struct SubjectJob {
  const MakehumanData& data;
  const BilinearModel& model;
  const FitEvaluationOptions& options;
  const std::vector<cv::Mat>& backdrops;
  const std::vector<std::string>& cases;
  const std::vector<ScaleReference>& scales;
};

void fitOne(const SubjectJob& job, ImageFitter& fitter, const std::vector<EvalScene>& scenes,
            ScaleReference scale, const ImageFitOptions& base, Record r, std::vector<Record>& out,
            std::vector<std::string>& failures) {
  ImageFitOptions options = base;
  options.scale = scale;
  std::vector<FitImage> images;
  for (const EvalScene& scene : scenes) {
    FitImage image = scene.image;
    if (r.case_name == "auto_segmentation") image.mask = cv::Mat();
    if (job.options.intrinsics_given) image.K = scene.camera.K;
    if (scale == ScaleReference::kFloor) image.floor = scene.floor;
    if (scale == ScaleReference::kCameraHeight) {
      image.floor = FloorInCamera{scene.floor.camera_height_m, std::nullopt, std::nullopt};
    }
    images.push_back(std::move(image));
  }
  if (scale == ScaleReference::kPersonHeight) options.person_height_m = scenes[0].truth.height_m;
  // Strong perspective: 35 mm equivalent or wider, the subject within 2.5 m (horizontally,
  // of the camera centre from the root above the floor's origin).
  const Eigen::Vector3d centre = scenes[0].camera.center_in_world();
  r.near = scenes.size() == 1 &&
           scenes[0].camera.K(0, 0) <= 35.0 / 36.0 * scenes[0].camera.width + 1e-9 &&
           std::hypot(centre.x(), centre.z()) <= 2.5;
  try {
    const ImageFitResult fit = fitter.fit(images, options);
    score(job.model, scenes, fit, r);
  } catch (const Error& e) {
    r.failed = true;
    r.failure = e.what();
    failures.push_back(r.case_name + ", " + r.scale + (r.variant.empty() ? "" : ", " + r.variant) +
                       ": " + e.what());
  }
  out.push_back(r);
}

}  // namespace

double floorMetrologyHeight(const EvalScene& scene, double focal_px) {
  const Eigen::Vector3d down = scene.floor.downInCamera();
  const Vertices& v = scene.posed_tracking;  // camera frame
  Eigen::Index top = 0, bottom = 0;
  (v * down).maxCoeff(&bottom);
  (v * down).minCoeff(&top);
  // The true image (the posed body is in the camera's frame) read by a camera of the
  // other focal length.
  ImageCamera truth = ImageCamera::perspective(scene.camera);
  truth.cam_from_world = Eigen::Isometry3d::Identity();
  ImageCamera assumed = truth;
  assumed.K(0, 0) = assumed.K(1, 1) = focal_px;
  auto ray = [&](Eigen::Index vertex) {
    return assumed.ray(truth.project(v.row(vertex).transpose())).direction;
  };
  const Eigen::Vector3d to_foot = ray(bottom);
  const Eigen::Vector3d foot = scene.floor.camera_height_m / to_foot.dot(down) * to_foot;
  // mu * to_head + s * down = foot: s is how far the head is above the foot along up.
  Eigen::Matrix<double, 3, 2> A;
  A << ray(top), down;
  return A.colPivHouseholderQr().solve(foot)(1);
}

namespace {

void dumpCase(const SubjectJob& job, const std::vector<EvalScene>& scenes, int index,
              const std::string& name) {
  const std::filesystem::path dir =
      job.options.dump_dir / ("subject" + std::to_string(index) + "_" + name);
  std::filesystem::create_directories(dir);
  FitInput input;
  nlohmann::json truth;
  for (const EvalScene& scene : scenes) {
    input.images.push_back(scene.image);
    if (name == "auto_segmentation") input.images.back().mask = cv::Mat();
    if (job.options.intrinsics_given) input.images.back().K = scene.camera.K;
    input.images.back().floor = scene.floor;
    truth["focal_px"].push_back(scene.camera.K(0, 0));
    // The naked body in the camera's frame, as `embody fit` writes its image<i>.ply.
    writePly(dir / ("truth" + std::to_string(input.images.size() - 1) + ".ply"),
             scene.posed_tracking, job.model.triangles());
  }
  writePly(dir / "truth_rest.ply", scenes[0].rest_tracking, job.model.triangles());
  input.person_height_m = scenes[0].truth.height_m;
  writeFitInput(input, dir / "fit.json");
  const BodyMeasurements& m = scenes[0].truth;
  truth["height_m"] = m.height_m;
  truth["weight_kg"] = m.weight_kg;
  truth["chest_girth_m"] = m.chest_girth_m;
  truth["waist_girth_m"] = m.waist_girth_m;
  truth["hip_girth_m"] = m.hip_girth_m;
  std::ofstream(dir / "truth.json") << truth.dump(2) << '\n';
}

void runSubject(const SubjectJob& job, const Subject& subject, int index,
                EvalSceneRenderer& renderer, ImageFitter& fitter, std::vector<Record>& out,
                std::vector<std::string>& failures) {
  std::optional<Record> projected_shape;  // the projected truth's shape figures
  ShapeCoefficients projected_x;
  BilinearModel::Workspace workspace;
  Vertices mesh;
  for (size_t c = 0; c < job.cases.size(); ++c) {
    const std::string& name = job.cases[c];
    Random random = Random::derived(job.options.seed, 1000 * (index + 1) + c);
    std::vector<bool> real;
    std::vector<EvalSceneOptions> scene_options =
        caseScenes(name, subject.target.male, random, !job.backdrops.empty(), real);
    // Drawn, then dropped, so that the scenes are those of the dressed evaluation.
    if (job.options.naked) {
      for (EvalSceneOptions& o : scene_options) o.clothes.clear(), o.hair.clear();
    }
    std::vector<EvalScene> scenes;
    for (size_t i = 0; i < scene_options.size(); ++i) {
      scenes.push_back(
          renderer.render(subject, scene_options[i], real[i] ? job.backdrops : kNoBackdrops));
    }
    if (!job.options.dump_dir.empty()) dumpCase(job, scenes, index, name);
    {
      // What the model can say at best: the true rest mesh projected onto the shape space
      // (once per subject: every case has the same one), and each true posed body onto
      // the pose space with that shape.
      if (!projected_shape) {
        projected_shape.emplace();
        projected_shape->variant = "projected_truth";
        projected_shape->scale = scaleReferenceName(ScaleReference::kNone);
        job.model.projectShape(scenes[0].rest_tracking, job.model.restPose(), workspace,
                               projected_x);
        job.model.synthesize(projected_x, job.model.restPose(), workspace, mesh);
        scoreShape(scenes[0], job.model.predictMeasurements(projected_x), mesh, *projected_shape);
      }
      Record best = *projected_shape;
      best.subject = index;
      best.case_name = name;
      best.posed_mm = best.iou = 0;
      PoseCoefficients y;
      Eigen::Isometry3d camera_from_body;
      cv::Mat footprint;
      for (const EvalScene& scene : scenes) {
        job.model.projectPose(scene.posed_tracking, projected_x, workspace, y, &camera_from_body);
        job.model.synthesize(projected_x, y, camera_from_body, workspace, mesh);
        best.posed_mm +=
            meanDistanceMm(centred(mesh), centred(scene.posed_tracking)) / scenes.size();
        ImageCamera camera = ImageCamera::perspective(scene.camera);
        camera.cam_from_world = Eigen::Isometry3d::Identity();
        renderModelMask(mesh, job.model.triangles(), camera, {}, footprint);
        best.iou +=
            silhouetteIoU(footprint, scene.image.mask, scene.image.valid_region) / scenes.size();
      }
      out.push_back(best);
    }
    // What the focal length costs on the floor: the stature single-view metrology gives
    // with the true image and floor and the fit's lens prior as the focal length, against
    // the same with the true focal length (one mean over a case's images).
    const double prior_35mm = job.options.fit.perspective.focal_prior_35mm;
    if (std::find(job.scales.begin(), job.scales.end(), ScaleReference::kFloor) !=
            job.scales.end() &&
        !job.options.intrinsics_given && prior_35mm > 0 && name != "occluded") {
      Record r;
      r.subject = index;
      r.case_name = name;
      r.scale = scaleReferenceName(ScaleReference::kFloor);
      r.variant = "metrology_prior_lens";
      r.height_cm = 0;
      for (const EvalScene& scene : scenes) {
        const double at_prior =
            floorMetrologyHeight(scene, focalPxFrom35mm(prior_35mm, scene.camera.width));
        r.height_cm +=
            100 * (at_prior - floorMetrologyHeight(scene, scene.camera.K(0, 0))) / scenes.size();
      }
      out.push_back(r);
    }
    for (ScaleReference scale : job.scales) {
      Record r;
      r.subject = index;
      r.case_name = name;
      r.scale = scaleReferenceName(scale);
      const std::string prefix = "subject " + std::to_string(index) + ", ";
      std::vector<std::string> messages;
      fitOne(job, fitter, scenes, scale, job.options.fit, r, out, messages);
      if (!job.options.comparisons) {
        for (auto& m : messages) failures.push_back(prefix + m);
        continue;
      }
      const bool scaled_by_floor =
          scale == ScaleReference::kFloor || scale == ScaleReference::kCameraHeight;
      if ((name == "frontal" || name == "multi4") && job.options.fit.refinement_steps > 0) {
        Record v = r;  // the paper's loop alone, without the refinement in coefficients
        v.variant = "paper_loop";
        ImageFitOptions o = job.options.fit;
        o.refinement_steps = 0;
        fitOne(job, fitter, scenes, scale, o, v, out, messages);
      }
      if (name == "frontal") {
        Record v = r;
        v.variant = "markers_only";
        ImageFitOptions o = job.options.fit;
        o.use_silhouette = false;
        fitOne(job, fitter, scenes, scale, o, v, out, messages);
        if (!scaled_by_floor) {
          v.variant = "orthographic_only";
          o = job.options.fit;
          o.orthographic_iterations = o.max_iterations;
          fitOne(job, fitter, scenes, scale, o, v, out, messages);
        }
      } else if (name == "loose_clothes" && job.options.fit.silhouette_inside_weight < 1) {
        Record v = r;
        v.variant = "symmetric";
        ImageFitOptions o = job.options.fit;
        o.silhouette_inside_weight = 1;
        fitOne(job, fitter, scenes, scale, o, v, out, messages);
      } else if (name == "multi4") {
        for (const EvalScene& scene : scenes) {
          Record v = r;
          v.variant = "independent";
          v.group = index;
          fitOne(job, fitter, {scene}, scale, job.options.fit, v, out, messages);
        }
      }
      for (auto& m : messages) failures.push_back(prefix + m);
    }
  }
}

double meanOf(const std::vector<double>& v) {
  double sum = 0;
  int n = 0;
  for (double x : v) {
    if (std::isfinite(x)) sum += x, ++n;
  }
  return n ? sum / n : kNaN;
}

double sdOf(const std::vector<double>& v) {
  const double mean = meanOf(v);
  double sum = 0;
  int n = 0;
  for (double x : v) {
    if (std::isfinite(x)) sum += (x - mean) * (x - mean), ++n;
  }
  return n > 1 ? std::sqrt(sum / (n - 1)) : kNaN;
}

FitErrors aggregate(const std::vector<const Record*>& records) {
  FitErrors e;
  std::vector<double> height, weight, girth, ratio, vertex, scaled, posed, iou, focal, near,
      seconds, signed_height, signed_weight, signed_girth;
  std::map<int, std::vector<double>> groups;
  for (const Record* r : records) {
    if (r->failed) {
      ++e.failures;
      continue;
    }
    ++e.fits;
    height.push_back(std::abs(r->height_cm));
    signed_height.push_back(r->height_cm);
    weight.push_back(std::abs(r->weight_kg));
    signed_weight.push_back(r->weight_kg);
    girth.push_back(r->girth_cm);
    signed_girth.push_back(r->girth_cm_signed);
    ratio.push_back(r->girth_ratio_pct);
    vertex.push_back(r->vertex_mm);
    scaled.push_back(r->vertex_mm_scaled);
    posed.push_back(r->posed_mm);
    iou.push_back(r->iou);
    focal.push_back(r->focal_pct);
    if (r->near) near.push_back(r->focal_pct);
    seconds.push_back(r->seconds);
    if (r->group >= 0) groups[r->group].push_back(r->height_cm);
  }
  e.height_cm = meanOf(height);
  e.weight_kg = meanOf(weight);
  e.girth_cm = meanOf(girth);
  e.height_cm_bias = meanOf(signed_height);
  e.weight_kg_bias = meanOf(signed_weight);
  e.girth_cm_bias = meanOf(signed_girth);
  e.girth_ratio_pct = meanOf(ratio);
  e.vertex_mm = meanOf(vertex);
  e.vertex_mm_scaled = meanOf(scaled);
  e.posed_mm = meanOf(posed);
  e.iou = meanOf(iou);
  e.focal_pct = meanOf(focal);
  e.focal_pct_near = meanOf(near);
  e.near_fits = static_cast<int>(near.size());
  e.seconds = meanOf(seconds);
  e.height_cm_spread = sdOf(signed_height);
  std::vector<double> within;
  for (const auto& [group, heights] : groups) within.push_back(sdOf(heights));
  e.height_cm_spread_within = groups.empty() ? kNaN : meanOf(within);
  return e;
}

// One JSON object per fit, for looking at single subjects behind the means.
void writeRecords(const std::filesystem::path& path, std::ofstream& out,
                  const std::vector<std::vector<Record>>& records) {
  auto number = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  for (const std::vector<Record>& subject : records) {
    for (const Record& r : subject) {
      nlohmann::json j{{"subject", r.subject},
                       {"case", r.case_name},
                       {"scale", r.scale},
                       {"variant", r.variant},
                       {"failed", r.failed}};
      if (r.failed) j["failure"] = r.failure;
      j["true_height_m"] = number(r.true_height_m);
      j["true_weight_kg"] = number(r.true_weight_kg);
      j["height_cm_error"] = number(r.height_cm);
      j["weight_kg_error"] = number(r.weight_kg);
      j["girth_cm_error"] = number(r.girth_cm_signed);
      j["vertex_mm"] = number(r.vertex_mm);
      j["vertex_mm_scaled"] = number(r.vertex_mm_scaled);
      j["posed_mm"] = number(r.posed_mm);
      j["iou"] = number(r.iou);
      j["focal_error_pct"] = number(r.focal_pct);
      j["near"] = r.near;
      j["seconds"] = number(r.seconds);
      out << j.dump() << '\n';
    }
  }
  if (!out) throw Error("eval fit: writing the records file " + path.string() + " failed");
}

}  // namespace

void FitEvaluationOptions::Check() const {
  if (subjects < 1) throw Error("eval fit: subjects must be >= 1");
  if (threads < 1) throw Error("eval fit: threads must be >= 1");
  for (const std::string& c : cases) {
    if (std::find(kFitEvaluationCases.begin(), kFitEvaluationCases.end(), c) ==
        kFitEvaluationCases.end()) {
      throw Error("eval fit: unknown case \"" + c +
                  "\" (frontal, unknown_focal, multi4, occluded, loose_clothes, "
                  "auto_segmentation)");
    }
  }
  fit.Check();
}

FitEvaluation evaluateFit(const MakehumanData& data, const TrackingTopology& topology,
                          const BilinearModel& model, const FitEvaluationOptions& options,
                          const std::function<void(int, int)>& progress) {
  options.Check();
  // Opened now: a path that cannot be written fails before the fits, not after them.
  std::ofstream records_file;
  if (!options.records_path.empty()) {
    records_file.open(options.records_path);
    if (!records_file) {
      throw Error("eval fit: cannot write the records file " + options.records_path.string());
    }
  }
  std::vector<std::string> cases = options.cases;
  if (cases.empty()) cases.assign(kFitEvaluationCases.begin(), kFitEvaluationCases.end());
  std::vector<ScaleReference> scales = options.scales;
  if (scales.empty()) {
    scales = {ScaleReference::kFloor, ScaleReference::kCameraHeight, ScaleReference::kPersonHeight,
              ScaleReference::kNone};
  }
  PopulationOptions population;
  population.subjects = options.subjects;
  population.seed = options.seed;
  if (!options.shared_data_dir.empty() &&
      std::filesystem::exists(options.shared_data_dir / "ansur")) {
    population.ansur_dir = options.shared_data_dir / "ansur";
  }
  const std::vector<Subject> subjects = samplePopulation(data, population);
  const std::vector<cv::Mat> backdrops = options.shared_data_dir.empty()
                                             ? std::vector<cv::Mat>()
                                             : realBackdrops(options.shared_data_dir, 640, 480);
  // The hall only: the other real backdrop (ryota.png inpainted) is nearly black.
  const std::vector<cv::Mat> hall(backdrops.begin(),
                                  backdrops.begin() + std::min<size_t>(1, backdrops.size()));
  const SubjectJob job{data, model, options, hall, cases, scales};

  std::vector<std::vector<Record>> records(subjects.size());
  std::vector<std::vector<std::string>> failures(subjects.size());
  std::atomic<int> next{0}, done{0};
  std::mutex progress_mutex;
  auto worker = [&] {
    EvalSceneRenderer renderer(data, topology, model.markers());
    ImageFitter fitter(model);
    for (int i = next++; i < static_cast<int>(subjects.size()); i = next++) {
      runSubject(job, subjects[i], i, renderer, fitter, records[i], failures[i]);
      const int finished = ++done;
      if (progress) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        progress(finished, static_cast<int>(subjects.size()));
      }
    }
  };
  const int threads = std::min<int>(options.threads, static_cast<int>(subjects.size()));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();

  if (records_file.is_open()) writeRecords(options.records_path, records_file, records);
  FitEvaluation evaluation;
  evaluation.subjects = static_cast<int>(subjects.size());
  std::map<std::string, std::map<std::string, std::map<std::string, std::vector<const Record*>>>>
      grouped;  // [variant][case][scale]
  for (size_t i = 0; i < subjects.size(); ++i) {
    for (const Record& r : records[i]) grouped[r.variant][r.case_name][r.scale].push_back(&r);
    for (const std::string& f : failures[i]) evaluation.failures.push_back(f);
  }
  for (const auto& [variant, by_case] : grouped) {
    for (const auto& [name, by_scale] : by_case) {
      for (const auto& [scale, list] : by_scale) {
        if (variant.empty()) {
          evaluation.cases[name][scale] = aggregate(list);
        } else {
          evaluation.comparisons[variant][name][scale] = aggregate(list);
        }
      }
    }
  }
  return evaluation;
}

}  // namespace embody
