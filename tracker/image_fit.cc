#include "tracker/image_fit.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "core/error.h"

namespace embody {
namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Turns `mesh` by Q about its centroid; returns that motion.
Eigen::Isometry3d turnAboutCentroid(Vertices& mesh, const Eigen::Matrix3d& Q) {
  const Eigen::Vector3d centre = mesh.colwise().mean().transpose();
  mesh = ((mesh.rowwise() - centre.transpose()) * Q.transpose()).rowwise() + centre.transpose();
  return Eigen::Translation3d(centre) * Eigen::Isometry3d(Q) * Eigen::Translation3d(-centre);
}

// How well a body fits an image: its footprint's IoU with the mask (0 without one) less
// twice the markers' RMS error relative to their extent. Chooses the start and the
// iteration the fit reports.
double fitScore(double iou, double marker_rms_px, double marker_extent_px) {
  return iou - 2.0 * marker_rms_px / std::max(1.0, marker_extent_px);
}

// Scales `mesh` about `point` in place.
void scaleAbout(Vertices& mesh, const Eigen::Vector3d& point, double factor) {
  mesh.rowwise() -= point.transpose();
  mesh *= factor;
  mesh.rowwise() += point.transpose();
}

// The start leaves the limbs out (startOrthographic): the rest pose's arms and legs stand
// apart, and a person's rarely do.
enum class Limb { kNone, kArm, kLeg };
Limb limbOf(Marker marker) {
  switch (marker) {
    case Marker::kLeftElbow:
    case Marker::kRightElbow:
    case Marker::kLeftWrist:
    case Marker::kRightWrist:
    case Marker::kLeftHand:
    case Marker::kRightHand:
      return Limb::kArm;
    case Marker::kLeftKnee:
    case Marker::kRightKnee:
    case Marker::kLeftAnkle:
    case Marker::kRightAnkle:
    case Marker::kLeftFoot:
    case Marker::kRightFoot:
      return Limb::kLeg;
    default:
      return Limb::kNone;
  }
}

// Each arm from the shoulder out.
constexpr std::array<std::array<Marker, 4>, 2> kArms{
    {{Marker::kLeftShoulder, Marker::kLeftElbow, Marker::kLeftWrist, Marker::kLeftHand},
     {Marker::kRightShoulder, Marker::kRightElbow, Marker::kRightWrist, Marker::kRightHand}}};

double distanceToSegment(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                         const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / std::max(ab.squaredNorm(), 1e-12), 0.0, 1.0);
  return (p - (a + t * ab)).norm();
}

// The triangles of `mesh` off its arms: each vertex belongs to the nearest segment of a
// skeleton drawn between the model's joints (torso, head, legs, arms), and a triangle
// with a vertex on an arm segment is left out. Empty when the model cannot place a joint.
Triangles armlessTriangles(const BilinearModel& model, const Vertices& mesh) {
  std::array<Eigen::Vector3d, kMarkerCount> joint;
  for (int m = 0; m < kMarkerCount; ++m) {
    const BodyPoint point = bodyPoint(model, static_cast<Marker>(m));
    if (point.empty()) return {};
    joint[m] = point.evaluate(mesh);
  }
  auto at = [&](Marker m) { return joint[static_cast<int>(m)]; };
  using M = Marker;
  const Eigen::Vector3d neck = 0.5 * (at(M::kLeftShoulder) + at(M::kRightShoulder));
  struct Segment {
    Eigen::Vector3d a, b;
    bool arm;
  };
  std::vector<Segment> segments{{at(M::kPelvis), neck, false},
                                {neck, at(M::kHeadTop), false},
                                {at(M::kLeftShoulder), at(M::kRightShoulder), false},
                                {at(M::kLeftHip), at(M::kRightHip), false}};
  for (const auto& [hip, knee, ankle, foot] :
       {std::array{M::kLeftHip, M::kLeftKnee, M::kLeftAnkle, M::kLeftFoot},
        std::array{M::kRightHip, M::kRightKnee, M::kRightAnkle, M::kRightFoot}}) {
    segments.push_back({at(hip), at(knee), false});
    segments.push_back({at(knee), at(ankle), false});
    segments.push_back({at(ankle), at(foot), false});
  }
  for (const std::array<Marker, 4>& arm : kArms) {
    for (int j = 0; j + 1 < 4; ++j) segments.push_back({at(arm[j]), at(arm[j + 1]), true});
  }
  std::vector<bool> arm(mesh.rows());
  for (int v = 0; v < mesh.rows(); ++v) {
    const Eigen::Vector3d p = mesh.row(v).transpose();
    double nearest = std::numeric_limits<double>::infinity();
    for (const Segment& segment : segments) {
      const double d = distanceToSegment(p, segment.a, segment.b);
      if (d < nearest) nearest = d, arm[v] = segment.arm;
    }
  }
  const Triangles& all = model.triangles();
  std::vector<int> kept;
  for (int t = 0; t < all.rows(); ++t) {
    if (!arm[all(t, 0)] && !arm[all(t, 1)] && !arm[all(t, 2)]) kept.push_back(t);
  }
  Triangles out(static_cast<Eigen::Index>(kept.size()), 3);
  for (size_t i = 0; i < kept.size(); ++i) out.row(static_cast<Eigen::Index>(i)) = all.row(kept[i]);
  return out;
}

// A person narrower or broader than the mean body would otherwise be read as one turned
// about the vertical (a body turned 40 degrees is a quarter narrower across the
// shoulders). For an orthographic `camera`'s rotation held, the body's width (its x,
// lateral, in [0.8, 1.25]) and the camera's scale and offset that fit the markers best
// (weighted least squares); returns the width factor.
double fitWidth(ImageCamera& camera, const std::vector<Eigen::Vector3d>& points,
                const std::vector<Eigen::Vector2d>& pixels, const std::vector<double>& weights,
                const std::vector<double>& weights_x) {
  const Eigen::Matrix3d R = camera.cam_from_world.linear();
  const Eigen::Vector3d t = camera.cam_from_world.translation();
  // pixel = a R.col(0) x + b (R.col(1) y + R.col(2) z + t) + offset, a = b * width.
  auto solve = [&](std::optional<double> width) {
    Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
    Eigen::Vector4d rhs = Eigen::Vector4d::Zero();
    for (size_t i = 0; i < points.size(); ++i) {
      const Eigen::Vector3d& X = points[i];
      for (int r = 0; r < 2; ++r) {
        const double lateral = R(r, 0) * X.x();
        const double rest = R(r, 1) * X.y() + R(r, 2) * X.z() + t(r);
        Eigen::Vector4d row(width ? 0.0 : lateral, width ? *width * lateral + rest : rest,
                            r == 0 ? 1.0 : 0.0, r == 1 ? 1.0 : 0.0);
        const double w = r == 0 ? weights_x[i] : weights[i];
        A += w * row * row.transpose();
        rhs += w * pixels[i](r) * row;
      }
    }
    if (width) A(0, 0) = 1;  // the width held: a drops out
    return Eigen::Vector4d(A.ldlt().solve(rhs));
  };
  Eigen::Vector4d p = solve(std::nullopt);
  double width = p(1) > 0 ? p(0) / p(1) : 1.0;
  if (!(width >= 0.8 && width <= 1.25)) {
    width = std::clamp(std::isfinite(width) ? width : 1.0, 0.8, 1.25);
    p = solve(width);
  }
  if (!(p(1) > 0) || !p.allFinite()) return 1.0;  // degenerate: the camera as it was
  camera.scale_px_per_m = p(1);
  camera.principal_px = p.tail<2>();
  return width;
}

double meanDisplacement(const Vertices& a, const Vertices& b) {
  return a.rows() ? (a - b).rowwise().norm().mean() : 0.0;
}

// One image's state through the fit.
struct ImageState {
  const FitImage* input = nullptr;
  std::string name;  // for messages
  Silhouette silhouette;
  SilhouetteMatcher matcher;
  ModelSilhouette model_silhouette;
  std::vector<SilhouetteCorrespondence> pairs;
  std::vector<ImageMarker> markers;  // those the model can place
  std::vector<BodyPoint> points;     // their body points
  FittedImage out;
  FittedImage best;  // out at the best-scoring iteration
  Vertices deformed;
  Vertices body, body_previous;  // the posed body in its own frame (no global motion)
  bool matched = false;          // pairs, markers and IoU are of the current body and camera
  // kFloor, kCameraHeight, perspective: the world's up (unit; kFloor: gravity's).
  std::optional<Eigen::Vector3d> up_in_world;
};

}  // namespace

void ImageFitOptions::Check() const {
  auto require = [](bool ok, const char* what) {
    if (!ok) throw Error(std::string("ImageFitOptions: ") + what);
  };
  require(max_iterations >= 1, "max_iterations must be >= 1");
  require(orthographic_iterations >= 0, "orthographic_iterations must be >= 0");
  require(start_focal_35mm > 0 && std::isfinite(start_focal_35mm), "start_focal_35mm must be > 0");
  require(convergence_m > 0 && std::isfinite(convergence_m), "convergence_m must be > 0");
  require(divergence_score > 0 && std::isfinite(divergence_score), "divergence_score must be > 0");
  require(marker_weight > 0 && std::isfinite(marker_weight), "marker_weight must be > 0");
  require(silhouette_weight >= 0 && std::isfinite(silhouette_weight),
          "silhouette_weight must be >= 0");
  require(shape_prior_weight >= 0 && std::isfinite(shape_prior_weight),
          "shape_prior_weight must be >= 0");
  require(silhouette_inside_weight >= 0 && silhouette_inside_weight <= 1,
          "silhouette_inside_weight must be within [0, 1]");
  require(floor_contact_vertices >= 1, "floor_contact_vertices must be >= 1");
  require(max_lean_deg >= 0 && max_lean_deg <= 90, "max_lean_deg must be within [0, 90]");
  require(floor_weight >= 0 && std::isfinite(floor_weight), "floor_weight must be >= 0");
  require(floor_size_steps >= 0, "floor_size_steps must be >= 0");
  require(refinement_steps >= 0, "refinement_steps must be >= 0");
  refinement.Check();
  require(segmentation_rounds >= 1, "segmentation_rounds must be >= 1");
  require(segmentation_marker_iterations >= 1, "segmentation_marker_iterations must be >= 1");
  segmentation.Check();
  require((scale != ScaleReference::kFloor && scale != ScaleReference::kCameraHeight) ||
              orthographic_iterations < max_iterations,
          "scale: \"floor\" and \"camera_height\" need perspective iterations "
          "(orthographic_iterations < max_iterations)");
  require(
      scale != ScaleReference::kPersonHeight || (person_height_m > 0.5 && person_height_m < 2.8),
      "person_height_m must be a stature in metres, within (0.5, 2.8)");
  laplace.Check();
  correspondences.Check();
  model_silhouette.Check();
  silhouette.Check();
  perspective.Check();
}

struct ImageFitter::Impl {
  explicit Impl(const BilinearModel& m)
      : model(m),
        laplace(m.vertexCount(), m.triangles(), keypointVertexSets(m)),
        refiner(m),
        head_top(bodyPoint(m, Marker::kHeadTop)),
        left_ankle(bodyPoint(m, Marker::kLeftAnkle)),
        right_ankle(bodyPoint(m, Marker::kRightAnkle)),
        edges(uniqueEdges(m.triangles())) {
    if (left_ankle.empty() || right_ankle.empty()) {
      left_ankle = bodyPoint(m, Marker::kLeftFoot);
      right_ankle = bodyPoint(m, Marker::kRightFoot);
    }
    m.synthesize(m.meanShape(), m.restPose(), workspace, mean_body);
    armless = armlessTriangles(m, mean_body);
    if (m.hasMeasurementRegressor()) height = m.heightRegression();
  }

  static std::vector<std::pair<int, int>> uniqueEdges(const Triangles& triangles) {
    std::vector<std::pair<int, int>> list;
    for (int t = 0; t < triangles.rows(); ++t) {
      for (int c = 0; c < 3; ++c) {
        const int a = triangles(t, c), b = triangles(t, (c + 1) % 3);
        list.emplace_back(std::min(a, b), std::max(a, b));
      }
    }
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
    return list;
  }

  // The Laplace deformation couples a multi-vertex point's vertices in its fixed pattern.
  static std::vector<std::vector<int>> keypointVertexSets(const BilinearModel& m) {
    std::vector<std::vector<int>> sets;
    for (int marker = 0; marker < kMarkerCount; ++marker) {
      const BodyPoint point = bodyPoint(m, static_cast<Marker>(marker));
      if (point.vertices.size() > 1) sets.push_back(point.vertices);
    }
    return sets;
  }

  const BilinearModel& model;
  BilinearModel::Workspace workspace;
  LaplaceDeformation laplace;
  ModelRefiner refiner;
  LaplaceConstraints constraints;
  PersonSegmenter segmenter;
  ShapeEvidence evidence;
  std::vector<Eigen::Vector3d> points_3d;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<double> weights;
  std::vector<double> weights_x;  // the start's, of the markers' image x
  Vertices mean_body;             // the mean shape in the rest pose, the start's body
  // The mean body's triangles off its arms (empty: the model cannot place the joints),
  // for scoring the start without the rest pose's arms.
  Triangles armless;
  cv::Mat start_region;  // where the start compares footprints
  Vertices start_body;   // the mean body at a start candidate's width

  // The regressed stature is affine in x, h(x) = a . x + b: a heavily weighted row
  // w (a . x + b - height)^2 added to the shape evidence holds it at `height`.
  void holdHeight(double height_m);
  BilinearModel::AffineHeight height;  // model.heightRegression(), when it has one

  void prepareImage(ImageState& s, const FitImage& image, int index, const ImageFitOptions& o);
  void startOrthographic(ImageState& s, const ImageFitOptions& o);
  void addConstraints(ImageState& s, const ImageFitOptions& o);
  void updateCamera(ImageState& s, bool to_perspective, const ImageFitOptions& o);
  // kFloor: scales `mesh` about its lowest point (which the camera's height puts on the
  // floor) by the factor that best fits the markers under the current camera
  // (Gauss-Newton on the one factor, bounded to [0.7, 1.4]).
  void scaleOnFloor(const ImageState& s, const ImageFitOptions& o, Vertices& mesh);
  // Puts the `count` vertices of `mesh` lowest along `up` first in `order` (their height,
  // index); returns how many that is (count within [1, #V]).
  int sortLowest(const Vertices& mesh, const Eigen::Vector3d& up, int count);
  std::vector<std::pair<double, int>> order;
  // The mean of the `count` vertices of `mesh` lowest along `up`.
  Eigen::Vector3d lowestPoint(const Vertices& mesh, const Eigen::Vector3d& up, int count);
  // kFloor, kCameraHeight, at the first perspective camera: the world's up (kFloor:
  // gravity's, the body turned upright in it; kCameraHeight: the body's).
  void standUpright(ImageState& s, const ImageFitOptions& o);
  // Turns `mesh` about its centroid so that it leans from the world's up by at most
  // max_lean_rad.
  void limitLean(ImageState& s, Vertices& mesh, double max_lean_rad);
  Eigen::Vector3d bodyUp(const Vertices& mesh) const;  // unit, from the ankles to the head
  BodyPoint head_top, left_ankle, right_ankle;         // bodyUp's points
  // Perspective, no floor: rays and planes through the camera's centre hold every image
  // constraint under scaling about it, and the linear Laplacian lets the body shrink
  // along them (towards the camera, so it still fills the silhouette). Scales `deformed`
  // about the centre back to the summed edge length of `reference`.
  void keepSize(const ImageState& s, const Vertices& reference, Vertices& deformed) const;
  double edgeLength(const Vertices& mesh) const;
  std::vector<std::pair<int, int>> edges;  // the topology's, each once
  // fitScore of the current body under the current camera.
  static double score(const ImageState& s);
  // The refinement in the model's coefficients (ImageFitOptions::refinement_steps), from
  // the loop's result in `states` and x; records its steps in result.iterations.
  void refine(std::vector<ImageState>& states, ShapeCoefficients& x, const ImageFitOptions& o,
              const std::function<void(int, int)>& progress, ImageFitResult& result);
  // The figures of the current bodies and cameras.
  static void measure(const std::vector<ImageState>& states, ImageFitIteration& record);
  // The current body under the current camera: its footprint, ICP pairs, where it puts
  // the markers, and the IoU. Run once after each change of the body or the camera.
  void match(ImageState& s, const ImageFitOptions& o);
};

void ImageFitter::Impl::prepareImage(ImageState& s, const FitImage& image, int index,
                                     const ImageFitOptions& o) {
  s.input = &image;
  s.name = "image " + std::to_string(index) +
           (image.image_file.empty() ? "" : " (" + image.image_file.string() + ")");
  checkFitImage(image, s.name);
  if (o.use_silhouette) {
    if (image.mask.empty()) throw Error(s.name + ": no mask");
    const SilhouetteStatus status = extractSilhouette(image.mask, o.silhouette, s.silhouette);
    if (status != SilhouetteStatus::kOk) {
      throw Error(s.name + ": the mask gives no usable silhouette (" + toString(status) + ")");
    }
  }
  for (const ImageMarker& m : image.markers) {
    BodyPoint point = bodyPoint(model, m.marker);
    if (point.empty()) {
      s.out.ignored_markers.push_back(m.marker);
      continue;
    }
    s.markers.push_back(m);
    s.points.push_back(std::move(point));
  }
  if (s.markers.size() < 3) {
    throw Error(s.name + ": " + std::to_string(s.markers.size()) +
                " markers the model can place; the fit needs at least 3 (its anchors, and COCO's "
                "keypoints when the model has a keypoint regressor)");
  }
}

// Sec. 3: the mean body, rigidly rotated, scaled and translated to fit the markers under
// an orthographic camera. A nearly planar marker set fits a body turned sideways about as
// well as a frontal one, so the rotation is chosen by the silhouette too: the markers'
// best fit, its mirror, and the body facing the camera or away, turned by up to 40
// degrees, each scaled and shifted onto the markers, scored by how well its footprint
// overlaps the mask less its marker error relative to the markers' extent. All of it on
// the trunk, where the markers allow (four or more off the limbs): the rest pose stands
// with arms and legs apart, a person's hang closer, and a body turned 40-50 degrees
// brings the mean body's in towards them, in the markers and the footprint both; and a
// person narrower than the mean body looks like a broad one turned. So the arms' markers
// are left out, the legs' count for height only, the footprints are compared above the
// hips without the model's arms and away from the image's arm markers, and each
// candidate rotation gets its own width (fitWidth). Measured on the eval's frontal views
// (docs/image-fit.md): they started 31 degrees off on average, 13 now.
void ImageFitter::Impl::startOrthographic(ImageState& s, const ImageFitOptions& o) {
  const cv::Size size = s.input->image.size();
  int off_limbs = 0;
  for (const ImageMarker& m : s.markers) off_limbs += limbOf(m.marker) == Limb::kNone ? 1 : 0;
  const bool trunk = armless.rows() > 0 && off_limbs >= 4;
  points_3d.clear();
  pixels.clear();
  weights.clear();
  weights_x.clear();
  std::array<std::optional<Eigen::Vector2d>, kMarkerCount> given;
  for (size_t i = 0; i < s.markers.size(); ++i) {
    given[static_cast<int>(s.markers[i].marker)] = s.markers[i].pixel;
    const Limb limb = limbOf(s.markers[i].marker);
    if (trunk && limb == Limb::kArm) continue;
    points_3d.push_back(s.points[i].evaluate(mean_body));
    pixels.push_back(s.markers[i].pixel);
    weights.push_back(s.markers[i].confidence);
    weights_x.push_back(trunk && limb == Limb::kLeg ? 0.0 : weights.back());
  }
  Eigen::AlignedBox2d extent;
  for (const Eigen::Vector2d& p : pixels) extent.extend(p);
  const double extent_px = extent.sizes().maxCoeff();
  // Where the footprints are compared: the valid region above the hips, less a band
  // along each arm's markers (the model's own arms are not drawn).
  cv::Mat region = s.input->valid_region;
  if (trunk && !s.input->mask.empty()) {
    if (region.empty()) {
      start_region.create(s.input->mask.size(), CV_8UC1);
      start_region.setTo(255);
    } else {
      region.copyTo(start_region);
    }
    const int thickness = std::max(3, static_cast<int>(std::lround(0.08 * extent_px)));
    using M = Marker;
    for (const std::array<Marker, 4>& arm : kArms) {
      std::optional<cv::Point> previous;
      for (Marker m : arm) {
        const std::optional<Eigen::Vector2d>& p = given[static_cast<int>(m)];
        if (!p) continue;
        const cv::Point point(static_cast<int>(std::lround(p->x())),
                              static_cast<int>(std::lround(p->y())));
        if (previous) cv::line(start_region, *previous, point, 0, thickness);
        if (m != M::kLeftShoulder && m != M::kRightShoulder) {
          cv::circle(start_region, point, thickness / 2, 0, cv::FILLED);
        }
        previous = point;
      }
    }
    std::optional<double> hips;
    for (Marker m : {M::kLeftHip, M::kRightHip, M::kPelvis}) {
      if (given[static_cast<int>(m)])
        hips = std::max(hips.value_or(0.0), given[static_cast<int>(m)]->y());
    }
    if (hips) {
      const int below =
          std::clamp(static_cast<int>(std::lround(*hips + 0.05 * extent_px)), 0, start_region.rows);
      start_region.rowRange(below, start_region.rows).setTo(0);
    }
    region = start_region;
  }
  const Triangles& triangles = trunk ? armless : model.triangles();
  const CameraFit best = fitOrthographicCamera(points_3d, pixels, weights, size.width, size.height);
  std::vector<ImageCamera> candidates{best.camera};
  if (best.ambiguous) candidates.push_back(best.mirror_camera);
  const Eigen::Matrix3d facing = Eigen::Vector3d(1, -1, -1).asDiagonal();  // body +z to camera
  for (double turn_deg : {0.0, 180.0}) {
    for (double yaw_deg : {0.0, -20.0, 20.0, -40.0, 40.0}) {
      const double yaw = (turn_deg + yaw_deg) * M_PI / 180.0;
      OrthographicFitOptions fixed;
      fixed.fixed_cam_from_world_rotation =
          facing * Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()).toRotationMatrix();
      candidates.push_back(
          fitOrthographicCamera(points_3d, pixels, weights, size.width, size.height, fixed).camera);
    }
  }
  double best_score = -std::numeric_limits<double>::infinity();
  double best_width = 1.0;
  for (ImageCamera& camera : candidates) {
    const double width = fitWidth(camera, points_3d, pixels, weights, weights_x);
    start_body = mean_body;
    start_body.col(0) *= width;
    s.model_silhouette.compute(start_body, triangles, camera, o.model_silhouette);
    cv::Mat footprint = s.model_silhouette.mask();
    if (!s.input->mask.empty() && footprint.size() != s.input->mask.size()) {
      cv::resize(footprint, footprint, s.input->mask.size(), 0, 0, cv::INTER_NEAREST);
    }
    double sq = 0, total = 0;
    for (size_t i = 0; i < pixels.size(); ++i) {
      const Eigen::Vector3d X(width * points_3d[i].x(), points_3d[i].y(), points_3d[i].z());
      const Eigen::Vector2d e = camera.project(X) - pixels[i];
      sq += weights_x[i] * e.x() * e.x() + weights[i] * e.y() * e.y();
      total += weights_x[i] + weights[i];
    }
    const double rms = std::sqrt(2 * sq / std::max(total, 1e-12));
    const double overlap =
        s.input->mask.empty() ? 0.0 : silhouetteIoU(footprint, s.input->mask, region);
    const double score = fitScore(overlap, rms, extent_px);
    if (score > best_score) {
      best_score = score;
      best_width = width;
      s.out.camera = camera;
    }
  }
  s.out.y = model.restPose();
  s.out.world_from_body = Eigen::Isometry3d::Identity();
  s.out.mesh = mean_body;
  s.out.mesh.col(0) *= best_width;
  s.body = s.out.mesh;  // the first iteration's change is from it
  if (o.use_silhouette) {
    s.matcher.setImage(s.silhouette, s.out.camera, s.input->valid_region, o.correspondences);
  }
}

// Eq. 7 for the markers, Eq. 8 for the silhouette pairs of the current mesh.
void ImageFitter::Impl::addConstraints(ImageState& s, const ImageFitOptions& o) {
  constraints.clear();
  double marker_total = 0;
  for (size_t i = 0; i < s.markers.size(); ++i) {
    const double w = o.marker_weight * s.markers[i].confidence;
    constraints.addRay(s.points[i].vertices, s.points[i].weights,
                       s.out.camera.ray(s.markers[i].pixel), w);
    marker_total += w;
  }
  if (s.up_in_world && s.out.camera.isPerspective()) {
    // The feet on the floor: the camera's height below its centre, along the world's up.
    // With their rays that fixes where the body stands, which the view's rays alone leave
    // free in depth.
    const Eigen::Vector3d centre = s.out.camera.cam_from_world.inverse().translation();
    const Eigen::Vector3d floor_point = centre - s.input->floor->camera_height_m * *s.up_in_world;
    const int k = sortLowest(s.out.mesh, *s.up_in_world, o.floor_contact_vertices);
    for (int i = 0; i < k; ++i) {
      constraints.addPlane(order[i].second, floor_point, *s.up_in_world,
                           o.floor_weight * marker_total / k);
    }
  }
  if (!o.use_silhouette || s.pairs.empty()) return;
  // A pair's weight, less where the body lies inside the silhouette (clothes may fill it);
  // symmetric under the orthographic camera, whose iterations place the body and its pose.
  const double inside = s.out.camera.isPerspective() ? o.silhouette_inside_weight : 1.0;
  auto weight = [&](const SilhouetteCorrespondence& pair) {
    return pair.signed_distance_px < 0 ? inside * pair.weight : pair.weight;
  };
  double pair_total = 0;
  for (const SilhouetteCorrespondence& pair : s.pairs) pair_total += pair.weight;
  const double scale = pair_total > 0 ? o.silhouette_weight * marker_total / pair_total : 0.0;
  for (const SilhouetteCorrespondence& pair : s.pairs) {
    const SilhouettePlane plane =
        silhouettePlane(s.out.camera, pair, s.out.mesh.row(pair.vertex).transpose());
    constraints.addPlane(pair.vertex, plane.point, plane.normal, scale * weight(pair));
  }
}

// Sec. 3.1: the synthesised body as a virtual calibration object. Its outline vertices'
// ICP pairs and the markers' body points give the 2D-3D correspondences.
void ImageFitter::Impl::updateCamera(ImageState& s, bool to_perspective, const ImageFitOptions& o) {
  points_3d.clear();
  pixels.clear();
  weights.clear();
  const double marker_weight =
      s.pairs.empty() ? 1.0 : static_cast<double>(s.pairs.size()) / s.markers.size();
  for (size_t i = 0; i < s.markers.size(); ++i) {
    points_3d.push_back(s.points[i].evaluate(s.out.mesh));
    pixels.push_back(s.markers[i].pixel);
    weights.push_back(marker_weight * s.markers[i].confidence);
  }
  for (const SilhouetteCorrespondence& pair : s.pairs) {
    points_3d.push_back(s.out.mesh.row(pair.vertex).transpose());
    pixels.push_back(pair.image_px);
    weights.push_back(pair.weight);
  }
  PerspectiveFitOptions options = o.perspective;
  if (s.input->K) options.known_K = *s.input->K;
  if (s.up_in_world) {
    // The feet stand on the floor, the camera its height above it (along the world's up):
    // with the image's rays that fixes the body's size. kFloor: the camera also keeps
    // gravity (its pitch and roll against the world's up), so that the body's lean in
    // depth, which a body far away barely shows, stays the body's.
    PerspectiveFitOptions::KnownHeight height;
    height.up_in_world = *s.up_in_world;
    height.floor_point = lowestPoint(s.out.mesh, *s.up_in_world, o.floor_contact_vertices);
    height.height_m = s.input->floor->camera_height_m;
    options.known_height = height;
    if (o.scale == ScaleReference::kFloor) {
      options.known_direction =
          std::make_pair(*s.up_in_world, Eigen::Vector3d(-s.input->floor->downInCamera()));
    }
  }
  ImageCamera start = s.out.camera;
  if (!start.isPerspective()) {
    if (!to_perspective) return;  // orthographic iterations keep the starting camera
    const Eigen::Vector3d centroid = s.out.mesh.colwise().mean().transpose();
    start = perspectiveFromOrthographic(start, centroid,
                                        focalPxFrom35mm(o.start_focal_35mm, s.input->image.cols));
  }
  CameraFit fit;
  bool done = false;
  if (o.camera_method == CameraMethod::kDlt && points_3d.size() >= 6) {
    try {
      fit = fitPerspectiveCamera(points_3d, pixels, weights, start.width, start.height, options);
      done = true;
    } catch (const Error&) {  // degenerate correspondences: refine instead
    }
  }
  if (!done) fit = refinePerspectiveCamera(start, points_3d, pixels, weights, options);
  s.out.camera = fit.camera;
  s.out.camera_rms_px = fit.rms_px;
  if (options.known_height) {
    FloorInCamera used = *s.input->floor;
    if (o.scale == ScaleReference::kCameraHeight) {
      const Eigen::Vector3d down = -(s.out.camera.cam_from_world.linear() * *s.up_in_world);
      used.tilt_rad = std::asin(std::clamp(down.z(), -1.0, 1.0));
      used.roll_rad = std::atan2(down.x(), down.y());
    }
    s.out.floor = used;
    const Eigen::Vector3d centre = s.out.camera.cam_from_world.inverse().translation();
    s.out.floor_gap_m =
        options.known_height->up_in_world.dot(centre - options.known_height->floor_point) -
        used.camera_height_m;
  }
}

void ImageFitter::Impl::standUpright(ImageState& s, const ImageFitOptions& o) {
  if (o.scale == ScaleReference::kCameraHeight) {
    s.up_in_world = bodyUp(s.out.mesh);  // a standing person's
    return;
  }
  // The orthographic camera leaves the body's lean in depth free: the world's up is
  // gravity's under that camera, and the body is turned upright in it about its centroid.
  s.up_in_world =
      (s.out.camera.cam_from_world.linear().transpose() * -s.input->floor->downInCamera())
          .normalized();
  const Eigen::Matrix3d Q =
      Eigen::Quaterniond::FromTwoVectors(bodyUp(s.out.mesh), *s.up_in_world).toRotationMatrix();
  s.out.world_from_body = turnAboutCentroid(s.out.mesh, Q) * s.out.world_from_body;
}

Eigen::Vector3d ImageFitter::Impl::bodyUp(const Vertices& mesh) const {
  const Eigen::Vector3d head = head_top.evaluate(mesh);
  const Eigen::Vector3d feet = 0.5 * (left_ankle.evaluate(mesh) + right_ankle.evaluate(mesh));
  return (head - feet).normalized();
}

void ImageFitter::Impl::limitLean(ImageState& s, Vertices& mesh, double max_lean_rad) {
  const Eigen::Vector3d up = bodyUp(mesh);
  const double lean = std::acos(std::clamp(up.dot(*s.up_in_world), -1.0, 1.0));
  if (!(lean > max_lean_rad)) return;
  const Eigen::Vector3d axis = up.cross(*s.up_in_world);
  if (!(axis.norm() > 1e-12)) return;
  turnAboutCentroid(mesh,
                    Eigen::AngleAxisd(lean - max_lean_rad, axis.normalized()).toRotationMatrix());
}

void ImageFitter::Impl::scaleOnFloor(const ImageState& s, const ImageFitOptions& o,
                                     Vertices& mesh) {
  const Eigen::Vector3d foot = lowestPoint(mesh, *s.up_in_world, o.floor_contact_vertices);
  double scale = 1;
  for (int step = 0; step < 5; ++step) {
    double jtj = 0, jtr = 0;
    for (size_t i = 0; i < s.markers.size(); ++i) {
      const Eigen::Vector3d offset = s.points[i].evaluate(mesh) - foot;
      const Eigen::Vector3d point = foot + scale * offset;
      const Eigen::Vector2d along = s.out.camera.projectionJacobian(point) * offset;
      const Eigen::Vector2d residual = s.markers[i].pixel - s.out.camera.project(point);
      jtj += s.markers[i].confidence * along.squaredNorm();
      jtr += s.markers[i].confidence * along.dot(residual);
    }
    if (!(jtj > 0)) break;
    scale = std::clamp(scale + jtr / jtj, 0.7, 1.4);
  }
  if (std::isfinite(scale)) scaleAbout(mesh, foot, scale);
}

double ImageFitter::Impl::edgeLength(const Vertices& mesh) const {
  double sum = 0;
  for (const auto& [a, b] : edges) sum += (mesh.row(a) - mesh.row(b)).norm();
  return sum;
}

void ImageFitter::Impl::keepSize(const ImageState& s, const Vertices& reference,
                                 Vertices& deformed) const {
  const double scale = edgeLength(reference) / edgeLength(deformed);
  if (std::isfinite(scale) && scale > 0) {
    scaleAbout(deformed, s.out.camera.cam_from_world.inverse().translation(), scale);
  }
}

int ImageFitter::Impl::sortLowest(const Vertices& mesh, const Eigen::Vector3d& up, int count) {
  const int n = static_cast<int>(mesh.rows());
  order.resize(n);
  for (int v = 0; v < n; ++v) order[v] = {up.dot(mesh.row(v).transpose()), v};
  const int k = std::clamp(count, 1, n);
  std::nth_element(order.begin(), order.begin() + (k - 1), order.end());
  return k;
}

Eigen::Vector3d ImageFitter::Impl::lowestPoint(const Vertices& mesh, const Eigen::Vector3d& up,
                                               int count) {
  const int k = sortLowest(mesh, up, count);
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  for (int i = 0; i < k; ++i) point += mesh.row(order[i].second).transpose();
  return point / k;
}

double ImageFitter::Impl::score(const ImageState& s) {
  Eigen::AlignedBox2d extent;
  double sq = 0;
  for (const FittedMarker& m : s.out.markers) {
    extent.extend(m.given_px);
    sq += (m.fitted_px - m.given_px).squaredNorm();
  }
  if (s.out.markers.empty()) return s.out.iou;
  return fitScore(s.out.iou, std::sqrt(sq / s.out.markers.size()), extent.sizes().maxCoeff());
}

void ImageFitter::Impl::match(ImageState& s, const ImageFitOptions& o) {
  s.model_silhouette.compute(s.out.mesh, model.triangles(), s.out.camera, o.model_silhouette);
  if (o.use_silhouette) {
    s.matcher.match(s.model_silhouette.outline(), s.pairs);
  } else {
    s.pairs.clear();
  }
  s.out.markers.clear();
  for (size_t i = 0; i < s.markers.size(); ++i) {
    FittedMarker m;
    m.marker = s.markers[i].marker;
    m.given_px = s.markers[i].pixel;
    m.fitted_px = s.out.camera.project(s.points[i].evaluate(s.out.mesh));
    s.out.markers.push_back(m);
  }
  s.matched = true;
  if (s.input->mask.empty()) return;
  cv::Mat model_mask = s.model_silhouette.mask();
  if (model_mask.size() != s.input->mask.size()) {
    cv::Mat full;
    cv::resize(model_mask, full, s.input->mask.size(), 0, 0, cv::INTER_NEAREST);
    model_mask = full;
  }
  s.out.iou = silhouetteIoU(model_mask, s.input->mask, s.input->valid_region);
}

void ImageFitter::Impl::holdHeight(double height_m) {
  const double a2 = std::max(height.gradient.squaredNorm(), 1e-300);
  const double w = 1e4 * std::max(1e-12, evidence.information.diagonal().mean()) / a2;
  evidence.information.noalias() += w * height.gradient * height.gradient.transpose();
  evidence.vector += w * (height_m - height.offset) * height.gradient;
}

void ImageFitter::Impl::measure(const std::vector<ImageState>& states, ImageFitIteration& record) {
  double marker_sq = 0, silhouette_sq = 0, iou_sum = 0;
  int marker_n = 0, silhouette_n = 0;
  for (const ImageState& s : states) {
    for (const SilhouetteCorrespondence& pair : s.pairs) {
      silhouette_sq += pair.signed_distance_px * pair.signed_distance_px;
      ++silhouette_n;
    }
    for (const FittedMarker& fm : s.out.markers) {
      marker_sq += (fm.fitted_px - fm.given_px).squaredNorm();
      ++marker_n;
    }
    iou_sum += s.out.iou;
  }
  record.marker_rms_px = marker_n ? std::sqrt(marker_sq / marker_n) : 0.0;
  record.silhouette_rms_px = silhouette_n ? std::sqrt(silhouette_sq / silhouette_n) : 0.0;
  record.iou = states.empty() ? 0.0 : iou_sum / states.size();
  record.score = 0;
  for (const ImageState& s : states) record.score += score(s) / states.size();
}

void ImageFitter::Impl::refine(std::vector<ImageState>& states, ShapeCoefficients& x,
                               const ImageFitOptions& o,
                               const std::function<void(int, int)>& progress,
                               ImageFitResult& result) {
  ModelRefinementOptions ro = o.refinement;
  ro.floor_contact_vertices = o.floor_contact_vertices;
  ro.silhouette_inside_weight = std::max(ro.silhouette_inside_weight, o.silhouette_inside_weight);
  // The person's stature when given. Without the floor (which with the feet's and the
  // head's rays sizes the body) the images fix no size, and the weak shape prior would let
  // the stature drift with the clothes (measured: frontal views 8.7 -> 10.2 cm off with
  // no reference, 8.7 -> 10.7 with the camera's height alone): the loop's is held.
  std::optional<double> height;
  if (o.scale == ScaleReference::kPersonHeight) {
    height = o.person_height_m;
  } else if (o.scale != ScaleReference::kFloor && model.hasMeasurementRegressor()) {
    height = model.predictMeasurements(x).height_m;
  }
  std::vector<RefinementImage> views(states.size());
  refiner.reset();
  for (ImageState& s : states) model.synthesize(x, s.out.y, workspace, s.body);  // the start
  const int loop_iterations = static_cast<int>(result.iterations.size());
  // A refinement that scores far below where it started has run off (a body shrunk or
  // grown away from the silhouette): the loop's fit is reported instead.
  const double start_score = result.iterations[result.kept_iteration].score;
  const ShapeCoefficients start_x = x;
  for (ImageState& s : states) s.best = s.out;
  for (int step = 0; step < o.refinement_steps; ++step) {
    const auto start = Clock::now();
    for (size_t i = 0; i < states.size(); ++i) {
      ImageState& s = states[i];
      if (!s.matched) match(s, o);
      RefinementImage& v = views[i];
      v.camera = &s.out.camera;
      v.markers = &s.markers;
      v.points = &s.points;
      v.pairs = o.use_silhouette ? &s.pairs : nullptr;
      v.floor.reset();
      if (s.up_in_world && s.out.camera.isPerspective()) {
        const Eigen::Vector3d centre = s.out.camera.cam_from_world.inverse().translation();
        v.floor = RefinementImage::Floor{centre - s.input->floor->camera_height_m * *s.up_in_world,
                                         *s.up_in_world};
      }
      v.y = &s.out.y;
      v.world_from_body = &s.out.world_from_body;
      v.refine_focal = o.refine_focal && !s.input->K;
      v.focal_prior_px = o.perspective.focal_prior_35mm > 0
                             ? focalPxFrom35mm(o.perspective.focal_prior_35mm, s.out.camera.width)
                             : 0.0;
      v.focal_prior_log_sd = o.perspective.focal_prior_log_sd;
    }
    const RefinementStep done = refiner.step(views, x, ro, height);
    if (!done.accepted) break;
    ImageFitIteration record;
    for (ImageState& s : states) {
      std::swap(s.body, s.body_previous);
      model.synthesize(x, s.out.y, workspace, s.body);
      record.change_m = std::max(record.change_m, meanDisplacement(s.body, s.body_previous));
      model.synthesize(x, s.out.y, s.out.world_from_body, workspace, s.out.mesh);
      match(s, o);
      if (s.out.floor) {
        const Eigen::Vector3d centre = s.out.camera.cam_from_world.inverse().translation();
        s.out.floor_gap_m = s.up_in_world->dot(centre - lowestPoint(s.out.mesh, *s.up_in_world,
                                                                    o.floor_contact_vertices)) -
                            s.out.floor->camera_height_m;
      }
    }
    measure(states, record);
    record.perspective = states.front().out.camera.isPerspective();
    record.refinement = true;
    record.seconds = secondsSince(start);
    result.iterations.push_back(record);
    if (progress) progress(loop_iterations + step + 1, o.max_iterations + o.refinement_steps);
    if (record.score < start_score - o.divergence_score) {
      x = start_x;
      for (ImageState& s : states) s.out = s.best;
      result.refined_steps = 0;
      break;
    }
    result.refined_steps = step + 1;
    if (record.change_m < o.convergence_m) break;
  }
}

ImageFitter::ImageFitter(const BilinearModel& model) : impl_(std::make_unique<Impl>(model)) {}
ImageFitter::~ImageFitter() = default;

ImageFitResult ImageFitter::fit(const std::vector<FitImage>& images, const ImageFitOptions& options,
                                const std::function<void(int, int)>& progress) {
  const auto start = Clock::now();
  options.Check();
  if (images.empty()) throw Error("ImageFitter::fit: no image");
  bool unsegmented = false;
  for (const FitImage& image : images) unsegmented = unsegmented || image.mask.empty();
  if (!unsegmented || !options.use_silhouette) return fitOnce(images, options, progress);
  // Sec. 4.2: the markers' fit seeds GrabCut; each round's fit seeds the next.
  ImageFitOptions markers_only = options;
  markers_only.use_silhouette = false;
  markers_only.max_iterations = options.segmentation_marker_iterations;
  markers_only.orthographic_iterations =
      std::min(options.orthographic_iterations, markers_only.max_iterations);
  if (markers_only.orthographic_iterations >= markers_only.max_iterations &&
      (options.scale == ScaleReference::kFloor || options.scale == ScaleReference::kCameraHeight)) {
    markers_only.orthographic_iterations = markers_only.max_iterations - 1;
  }
  markers_only.refinement_steps = 0;
  ImageFitResult result = fitOnce(images, markers_only, {});
  std::vector<FitImage> segmented = images;
  ImageFitOptions seeding = options;  // the rounds before the last only seed GrabCut
  seeding.refinement_steps = 0;
  cv::Mat footprint;
  for (int round = 0; round < options.segmentation_rounds; ++round) {
    for (size_t i = 0; i < images.size(); ++i) {
      if (!images[i].mask.empty()) continue;
      const FittedImage& fitted = result.images[i];
      renderModelMask(fitted.mesh, impl_->model.triangles(), fitted.camera, {}, footprint);
      cv::Mat mask;
      try {
        impl_->segmenter.segment(images[i].image, footprint, images[i].markers,
                                 images[i].valid_region, options.segmentation, mask);
      } catch (const Error& e) {
        throw Error("image " + std::to_string(i) + ": automatic segmentation: " + e.what());
      }
      segmented[i].mask = mask;
    }
    const bool last = round + 1 == options.segmentation_rounds;
    result = fitOnce(segmented, last ? options : seeding, last ? progress : nullptr);
  }
  for (size_t i = 0; i < images.size(); ++i) {
    if (images[i].mask.empty()) result.images[i].segmentation = segmented[i].mask;
  }
  result.seconds = secondsSince(start);
  return result;
}

ImageFitResult ImageFitter::fitOnce(const std::vector<FitImage>& images,
                                    const ImageFitOptions& options,
                                    const std::function<void(int, int)>& progress) {
  const auto start = Clock::now();
  Impl& m = *impl_;
  const BilinearModel& model = m.model;
  if (options.scale == ScaleReference::kPersonHeight && !model.hasMeasurementRegressor()) {
    throw Error("ImageFitter::fit: the person's height needs a model with a measurement regressor");
  }
  const bool on_floor =
      options.scale == ScaleReference::kFloor || options.scale == ScaleReference::kCameraHeight;
  for (size_t i = 0; i < images.size() && on_floor; ++i) {
    const std::optional<FloorInCamera>& floor = images[i].floor;
    if (!floor || (options.scale == ScaleReference::kFloor && !floor->tilt_rad)) {
      throw Error("image " + std::to_string(i) + ": the " + scaleReferenceName(options.scale) +
                  " scale reference needs its floor (" +
                  (options.scale == ScaleReference::kFloor ? "camera height, tilt and roll"
                                                           : "camera height") +
                  ")");
    }
  }
  m.laplace.setOptions(options.laplace);
  ImageFitResult result;
  result.x = model.meanShape();

  std::vector<ImageState> states(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    m.prepareImage(states[i], images[i], static_cast<int>(i), options);
    m.startOrthographic(states[i], options);
  }
  double best_score = -std::numeric_limits<double>::infinity();
  ShapeCoefficients best_x = result.x;
  for (int it = 0; it < options.max_iterations; ++it) {
    const auto iteration_start = Clock::now();
    const bool perspective_now = it >= options.orthographic_iterations;
    ImageFitIteration record;
    // Steps 1-2 and the pose of step 3, image by image.
    for (ImageState& s : states) {
      if (!s.matched) m.match(s, options);
      if (perspective_now && !s.out.camera.isPerspective()) {
        if (on_floor) m.standUpright(s, options);
        m.updateCamera(s, true, options);
        // The orthographic camera fixed no size: on the floor, the body takes the one the
        // markers' rays give (scaled about its feet, the camera refitted to it), since the
        // Laplace deformation keeps the size it is given. Not with the camera's height
        // alone: there the size would trade against the tilt taken from the body.
        const bool floor_known = options.scale == ScaleReference::kFloor;
        for (int step = 0; floor_known && step < options.floor_size_steps; ++step) {
          m.scaleOnFloor(s, options, s.out.mesh);
          m.updateCamera(s, false, options);
        }
        m.match(s, options);
      }
      m.addConstraints(s, options);
      if (!m.laplace.solve(s.out.mesh, m.constraints, s.deformed)) {
        throw Error(s.name + ": the Laplace deformation's factorisation failed");
      }
      if (!s.deformed.allFinite()) {
        throw Error(s.name + ": the fit diverged (the deformed body is not finite)");
      }
      if (s.up_in_world) m.limitLean(s, s.deformed, options.max_lean_deg * M_PI / 180.0);
      if (options.keep_size && s.out.camera.isPerspective() && !s.up_in_world) {
        m.keepSize(s, s.out.mesh, s.deformed);
      }
      model.projectPose(s.deformed, result.x, m.workspace, s.out.y, &s.out.world_from_body);
    }
    // Step 3's shape: one x for every image.
    m.evidence.reset(model.shapeComponentCount());
    for (ImageState& s : states) {
      model.addShapeEvidence(s.deformed, s.out.y, result.x, m.workspace, m.evidence);
    }
    if (options.scale == ScaleReference::kPersonHeight) m.holdHeight(options.person_height_m);
    result.x = model.solveShape(m.evidence, options.shape_prior_weight);
    if (!result.x.x.allFinite())
      throw Error("ImageFitter::fit: the fit diverged (the shape is not finite)");
    for (ImageState& s : states) {
      model.projectPose(s.deformed, result.x, m.workspace, s.out.y, &s.out.world_from_body);
      model.synthesize(result.x, s.out.y, s.out.world_from_body, m.workspace, s.out.mesh);
      // The change of shape and pose, not of the global motion: with the focal length
      // unknown the body and the camera may still slide together along the view.
      std::swap(s.body, s.body_previous);
      model.synthesize(result.x, s.out.y, m.workspace, s.body);
      record.change_m = std::max(record.change_m, meanDisplacement(s.body, s.body_previous));
      m.match(s, options);
      // Step 4 (perspective iterations): the new body calibrates the camera.
      if (perspective_now) {
        m.updateCamera(s, true, options);
        m.match(s, options);
      }
    }
    // The figures of the new bodies and cameras (what the next iteration starts from).
    Impl::measure(states, record);
    record.perspective = perspective_now;
    // Alternating steps may wander off (a clothed silhouette pulling the body one way, the
    // markers another): the fit keeps its best iteration by the same score as the start's,
    // and stops when it has fallen far below it.
    const bool reportable =
        perspective_now || options.orthographic_iterations >= options.max_iterations;
    record.seconds = secondsSince(iteration_start);
    result.iterations.push_back(record);
    if (progress) progress(it + 1, options.max_iterations + options.refinement_steps);
    if (reportable && !(record.score <= best_score)) {
      best_score = record.score;
      result.kept_iteration = it;
      best_x = result.x;
      for (ImageState& s : states) s.best = s.out;
    }
    if (reportable && record.score < best_score - options.divergence_score) break;
    // Converged when the bodies stop moving under the camera they will be reported with.
    if (record.change_m < options.convergence_m && reportable) {
      result.converged = true;
      break;
    }
  }
  if (result.kept_iteration >= 0 &&
      result.kept_iteration + 1 < static_cast<int>(result.iterations.size())) {
    result.x = best_x;
    for (ImageState& s : states) {
      s.out = std::move(s.best);
      s.matched = false;
    }
  }
  if (options.refinement_steps > 0 && result.kept_iteration >= 0 &&
      states.front().out.camera.isPerspective()) {
    m.refine(states, result.x, options, progress, result);
  }
  for (ImageState& s : states) result.images.push_back(std::move(s.out));
  model.synthesize(result.x, model.restPose(), m.workspace, result.rest_mesh);
  if (model.hasMeasurementRegressor()) result.measurements = model.predictMeasurements(result.x);
  result.scale = options.scale;
  result.seconds = secondsSince(start);
  return result;
}

}  // namespace embody
