#include "synth/fit_eval_scene.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/photo.hpp>
#include <opencv2/videoio.hpp>

#include "body/body.h"
#include "body/clothes.h"
#include "body/keypoints.h"
#include "body/measure.h"
#include "core/error.h"
#include "core/random.h"
#include "model/anchor_markers.h"
#include "synth/sequence.h"

namespace embody {
namespace {

namespace fs = std::filesystem;

constexpr double kDegToRad = M_PI / 180.0;

// Scaled to cover width x height, then the centre cut out.
cv::Mat coverResize(const cv::Mat& image, int width, int height) {
  const double scale =
      std::max(static_cast<double>(width) / image.cols, static_cast<double>(height) / image.rows);
  const int w = std::max(width, static_cast<int>(std::lround(image.cols * scale)));
  const int h = std::max(height, static_cast<int>(std::lround(image.rows * scale)));
  cv::Mat scaled;
  cv::resize(image, scaled, cv::Size(w, h), 0, 0, scale < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  return scaled(cv::Rect((w - width) / 2, (h - height) / 2, width, height)).clone();
}

// The per-pixel, per-channel median of equally sized CV_8UC3 frames.
cv::Mat temporalMedian(const std::vector<cv::Mat>& frames) {
  cv::Mat median(frames[0].size(), CV_8UC3);
  const size_t n = frames.size();
  const size_t values = static_cast<size_t>(median.total()) * 3;
  std::vector<uchar> samples(n);
  for (size_t i = 0; i < values; ++i) {
    for (size_t f = 0; f < n; ++f) samples[f] = frames[f].data[i];
    std::nth_element(samples.begin(), samples.begin() + n / 2, samples.end());
    median.data[i] = samples[n / 2];
  }
  return median;
}

// A texture as CV_8UC3. Cards of strands carry their shape in alpha, which the renderer
// lacks: transparent texels take the mean colour of the opaque ones, so a solid card shows
// the hair's colour rather than whatever the file holds under alpha 0.
cv::Mat loadOpaqueTexture(const fs::path& file) {
  const cv::Mat raw = cv::imread(file.string(), cv::IMREAD_UNCHANGED);
  if (raw.empty()) throw Error("cannot read texture " + file.string());
  cv::Mat bgr;
  if (raw.depth() != CV_8U) throw Error("texture " + file.string() + " is not 8-bit");
  if (raw.channels() == 1) cv::cvtColor(raw, bgr, cv::COLOR_GRAY2BGR);
  if (raw.channels() == 3) bgr = raw;
  if (raw.channels() != 4) {
    if (bgr.empty()) throw Error("texture " + file.string() + ": unsupported channel count");
    return bgr;
  }
  cv::Mat alpha;
  cv::extractChannel(raw, alpha, 3);
  cv::cvtColor(raw, bgr, cv::COLOR_BGRA2BGR);
  cv::Scalar fill = cv::mean(bgr, alpha >= 128);
  if (cv::countNonZero(alpha >= 128) == 0) fill = cv::mean(bgr);
  for (int y = 0; y < bgr.rows; ++y) {
    auto* row = bgr.ptr<cv::Vec3b>(y);
    const uchar* a = alpha.ptr<uchar>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const double t = a[x] / 255.0;
      for (int c = 0; c < 3; ++c) {
        row[x][c] = cv::saturate_cast<uchar>(t * row[x][c] + (1 - t) * fill[c]);
      }
    }
  }
  return bgr;
}

// The backdrop as a camera rolled by `roll_deg` sees it: pixels about the centre turn by
// Rz(-roll) (as the camera frame does), scaled so that the turned image covers the frame.
cv::Mat rolled(const cv::Mat& backdrop, int width, int height, double roll_deg) {
  cv::Mat sized;
  if (backdrop.cols == width && backdrop.rows == height) {
    sized = backdrop;
  } else {
    cv::resize(backdrop, sized, cv::Size(width, height), 0, 0, cv::INTER_LINEAR);
  }
  const double c = std::abs(std::cos(roll_deg * kDegToRad));
  const double s = std::abs(std::sin(roll_deg * kDegToRad));
  const double scale =
      std::max((width * c + height * s) / width, (width * s + height * c) / height);
  // getRotationMatrix2D's positive angle turns x towards -y (counter-clockwise on screen).
  const cv::Mat turn = cv::getRotationMatrix2D(cv::Point2f((width - 1) * 0.5f, (height - 1) * 0.5f),
                                               roll_deg, scale);
  cv::Mat out;
  cv::warpAffine(sized, out, turn, sized.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  return out;
}

// MakeHuman's skins are young/middleage/old x african/asian/caucasian x female/male.
std::string skinOf(const MacroParameters& macro) {
  const double years = MacroParameters::ageInYears(macro.age);
  const char* age = years < 40 ? "young" : years < 60 ? "middleage" : "old";
  const char* ethnic = macro.african >= macro.asian && macro.african >= macro.caucasian ? "african"
                       : macro.asian >= macro.caucasian                                 ? "asian"
                                                        : "caucasian";
  return std::string(age) + "_" + ethnic + (macro.gender >= 0.5 ? "_male" : "_female");
}

// A few colours for untextured garments (BGR), by position.
const std::array<Eigen::Vector3d, 4> kGarmentColours = {
    Eigen::Vector3d(90, 60, 40), Eigen::Vector3d(60, 110, 150), Eigen::Vector3d(40, 40, 45),
    Eigen::Vector3d(150, 150, 160)};

struct Worn {
  const ClothesProxy* proxy = nullptr;
  const cv::Mat* texture = nullptr;
  Vertices posed;
};

}  // namespace

void EvalSceneOptions::Check() const {
  auto require = [](bool ok, const char* what) {
    if (!ok) throw Error(std::string("EvalSceneOptions: ") + what);
  };
  require(width >= 16 && height >= 16 && width <= 16384 && height <= 16384,
          "width and height must be within [16, 16384] pixels");
  require(focal_35mm > 0 && std::isfinite(focal_35mm), "focal_35mm must be > 0");
  require(distance_m > 0.3 && std::isfinite(distance_m), "distance_m must be > 0.3");
  require(camera_height_m > 0 && std::isfinite(camera_height_m),
          "camera_height_m must be > 0 (above the floor)");
  require(std::isfinite(look_at_height_m), "look_at_height_m must be finite");
  require(std::isfinite(roll_deg) && std::abs(roll_deg) <= 180, "roll_deg must be within +-180");
  require(std::isfinite(azimuth_deg), "azimuth_deg must be finite");
  require(!pose.empty(), "pose must be a MakeHuman pose name or \"rest\"");
  require(backdrop >= 0, "backdrop must be >= 0");
  require(marker_noise_px >= 0 && std::isfinite(marker_noise_px), "marker_noise_px must be >= 0");
  require(marker_drop >= 0 && marker_drop <= 1, "marker_drop must be within [0, 1]");
  render.Check();
}

ModelMarkers anchorsOfRestMesh(const Vertices& V) {
  if (V.rows() == 0) throw Error("anchorsOfRestMesh: empty mesh");
  const ModelMarkers markers = anchorMarkersOf(V);
  if (markers.left_foot < 0 || markers.right_foot < 0 || markers.pelvis < 0) {
    throw Error("anchorsOfRestMesh: not a rest-pose body (no foot or pelvis vertex)");
  }
  return markers;
}

std::vector<cv::Mat> realBackdrops(const fs::path& dir, int width, int height) {
  if (width <= 0 || height <= 0) throw Error("realBackdrops: width and height must be > 0");
  const fs::path video = dir / "real/walk_hall.mp4";
  const fs::path photo = dir / "real/ryota.png";
  const fs::path photo_mask = dir / "real/ryota_mask.png";
  if (!fs::exists(video) || !fs::exists(photo) || !fs::exists(photo_mask)) return {};
  std::vector<cv::Mat> backdrops;

  // The hall: the walker covers each pixel in few frames, so the median is the empty hall.
  // Every second frame is enough for that and halves the memory.
  cv::VideoCapture capture(video.string());
  if (!capture.isOpened()) throw Error("cannot open video " + video.string());
  std::vector<cv::Mat> frames;
  cv::Mat frame;
  for (int f = 0; capture.read(frame); ++f) {
    if (frame.empty()) break;
    if (frame.type() != CV_8UC3) throw Error(video.string() + ": frames are not 8-bit BGR");
    if (f % 2 == 0) frames.push_back(coverResize(frame, width, height));
  }
  if (frames.size() < 3) throw Error(video.string() + ": fewer than 6 frames read");
  backdrops.push_back(temporalMedian(frames));

  // The photo: the person, and a margin for the mask's soft edge, inpainted.
  const cv::Mat image = cv::imread(photo.string(), cv::IMREAD_COLOR);
  const cv::Mat mask = cv::imread(photo_mask.string(), cv::IMREAD_GRAYSCALE);
  if (image.empty()) throw Error("cannot read image " + photo.string());
  if (mask.empty()) throw Error("cannot read image " + photo_mask.string());
  if (mask.size() != image.size()) {
    throw Error(photo_mask.string() + ": not the size of " + photo.string());
  }
  cv::Mat hole;
  cv::dilate(mask > 127, hole, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(15, 15)));
  cv::Mat filled;
  cv::inpaint(image, hole, filled, 5, cv::INPAINT_TELEA);
  backdrops.push_back(coverResize(filled, width, height));
  return backdrops;
}

struct EvalSceneRenderer::Impl {
  Impl(const MakehumanData& d, const TrackingTopology& t) : data(d), topology(t), coco(d) {}

  const ClothesProxy& proxy(const std::string& name, bool hair) {
    auto& cache = hair ? hairs : clothes;
    auto it = cache.find(name);
    if (it == cache.end()) {
      it = cache.emplace(name, hair ? data.loadHair(name) : data.loadClothes(name)).first;
    }
    return it->second;
  }
  // Null when the proxy has no texture or no uvs to sample it with.
  const cv::Mat* texture(const ClothesProxy& proxy) {
    if (proxy.texture.empty() || proxy.corner_uvs.rows() != proxy.triangles.rows() * 3) {
      return nullptr;
    }
    return &texture(proxy.texture);
  }
  const cv::Mat& texture(const fs::path& file) {
    auto it = textures.find(file.string());
    if (it == textures.end()) it = textures.emplace(file.string(), loadOpaqueTexture(file)).first;
    return it->second;
  }

  const MakehumanData& data;
  const TrackingTopology& topology;
  CocoKeypoints coco;
  ModelMarkers anchors;
  int root_node = -1;
  std::map<std::string, ClothesProxy> clothes, hairs;
  std::map<std::string, cv::Mat> textures;
  Renderer renderer;
  RenderOutput output;
  // Per-scene buffers.
  Vertices posed, keypoints, posed_tracking_world;
  std::vector<Worn> worn;
};

EvalSceneRenderer::EvalSceneRenderer(const MakehumanData& data, const TrackingTopology& topology,
                                     const std::optional<ModelMarkers>& anchors)
    : impl_(std::make_unique<Impl>(data, topology)) {
  const int body_count = data.mesh.body_vertex_count;
  if (topology.full_vertex.empty() || topology.full_vertex_count != body_count ||
      topology.full_vertex.back() >= body_count || topology.full_vertex.front() < 0) {
    throw Error("EvalSceneRenderer: the tracking topology is not of this MakeHuman body (" +
                std::to_string(topology.full_vertex_count) + " full vertices, the body has " +
                std::to_string(body_count) + ")");
  }
  impl_->anchors = anchors ? *anchors : anchorsOfRestMesh(topology.select(data.mesh.vertices));
  const ModelMarkers& a = impl_->anchors;
  for (int v : {a.head_top, a.left_hand, a.right_hand, a.left_foot, a.right_foot, a.pelvis}) {
    if (v < 0 || v >= topology.vertexCount()) {
      throw Error("EvalSceneRenderer: anchor vertex " + std::to_string(v) +
                  " outside the topology's " + std::to_string(topology.vertexCount()));
    }
  }
  for (size_t n = 0; n < data.skeleton.nodes.size(); ++n) {
    if (data.skeleton.nodes[n].name == "root____head") impl_->root_node = static_cast<int>(n);
  }
  if (impl_->root_node < 0) throw Error("EvalSceneRenderer: the skeleton lacks node root____head");
}

EvalSceneRenderer::~EvalSceneRenderer() = default;

const ModelMarkers& EvalSceneRenderer::anchors() const { return impl_->anchors; }

EvalScene EvalSceneRenderer::render(const Subject& subject, const EvalSceneOptions& options,
                                    const std::vector<cv::Mat>& backdrops) {
  options.Check();
  if (!backdrops.empty() && options.backdrop >= static_cast<int>(backdrops.size())) {
    throw Error("EvalSceneOptions: backdrop " + std::to_string(options.backdrop) + " outside the " +
                std::to_string(backdrops.size()) + " backdrops given");
  }
  Impl& m = *impl_;
  const MakehumanData& data = m.data;
  const int body_count = data.mesh.body_vertex_count;
  EvalScene scene;

  // The naked body and its truth.
  const ShapedBody body = shapeBody(data, subject.shape);
  scene.truth = measureBody(body.rest_vertices.topRows(body_count), data.mesh.body_triangles,
                            data.skeleton, body.joint_rest);
  scene.rest_tracking = m.topology.select(body.rest_vertices);

  // Posed, dressed, on the floor: the lowest point of the body and what it wears at y = 0,
  // the root joint above the origin.
  const BodyPose pose =
      options.pose == "rest" ? BodyPose::rest(data.skeleton) : data.pose(options.pose);
  const std::vector<Eigen::Isometry3d> transforms =
      skinningTransforms(data.skeleton, body.joint_rest, pose);
  skinPoints(body.rest_vertices, data.mesh.skin, transforms, m.posed);
  m.worn.clear();
  std::vector<std::pair<std::string, bool>> proxies;
  for (const std::string& name : options.clothes) proxies.emplace_back(name, false);
  if (!options.hair.empty()) proxies.emplace_back(options.hair, true);
  for (const auto& [name, hair] : proxies) {
    Worn w;
    w.proxy = &m.proxy(name, hair);
    w.texture = m.texture(*w.proxy);
    poseGarment(fitGarment(data, *w.proxy, body.rest_vertices), transforms, w.posed);
    m.worn.push_back(std::move(w));
  }
  m.coco.posed(body, transforms, m.keypoints);
  const Vertices joints = poseJoints(transforms, body.joint_rest);
  double lowest = m.posed.topRows(body_count).col(1).minCoeff();
  for (const Worn& w : m.worn) {
    if (w.posed.rows()) lowest = std::min(lowest, w.posed.col(1).minCoeff());
  }
  const Eigen::RowVector3d shift(-joints(m.root_node, 0), -lowest, -joints(m.root_node, 2));
  m.posed.rowwise() += shift;
  for (Worn& w : m.worn) w.posed.rowwise() += shift;
  m.keypoints.rowwise() += shift;

  // The camera: level at first, looking at the point over the root, then rolled about its
  // optical axis (FloorInCamera's sense: down gains +x for a positive roll).
  const double azimuth = options.azimuth_deg * kDegToRad;
  const double roll = options.roll_deg * kDegToRad;
  scene.camera = PinholeCamera::fromFocal(options.width, options.height,
                                          options.focal_35mm / 36.0 * options.width);
  const Eigen::Vector3d eye(options.distance_m * std::sin(azimuth), options.camera_height_m,
                            options.distance_m * std::cos(azimuth));
  scene.camera.lookAt(eye, Eigen::Vector3d(0, options.look_at_height_m, 0));
  scene.camera.cam_from_world.prerotate(Eigen::AngleAxisd(-roll, Eigen::Vector3d::UnitZ()));
  scene.floor.camera_height_m = options.camera_height_m;
  scene.floor.tilt_rad =
      std::atan2(options.camera_height_m - options.look_at_height_m, options.distance_m);
  scene.floor.roll_rad = roll;

  // The picture.
  std::vector<RenderLayer> layers;
  RenderLayer skin_layer;
  skin_layer.vertices = &m.posed;
  skin_layer.triangles = &data.mesh.body_triangles;
  const std::string skin = options.skin.empty() ? skinOf(subject.shape.macro) : options.skin;
  const fs::path skin_file = data.skinTexture(skin);
  if (!skin_file.empty()) {
    skin_layer.texture = &m.texture(skin_file);
    skin_layer.corner_uvs = &data.mesh.body_corner_uvs;
  }
  layers.push_back(skin_layer);
  for (size_t i = 0; i < m.worn.size(); ++i) {
    RenderLayer layer;
    layer.vertices = &m.worn[i].posed;
    layer.triangles = &m.worn[i].proxy->triangles;
    layer.colour_bgr = kGarmentColours[i % kGarmentColours.size()];
    if (m.worn[i].texture) {
      layer.texture = m.worn[i].texture;
      layer.corner_uvs = &m.worn[i].proxy->corner_uvs;
    }
    layers.push_back(layer);
  }
  cv::Mat background =
      backdrops.empty()
          ? proceduralBackground(options.width, options.height,
                                 static_cast<uint64_t>(options.backdrop) * 7919u + 17u)
          : backdrops[options.backdrop];
  if (roll != 0) background = rolled(background, options.width, options.height, options.roll_deg);
  RenderOptions render = options.render;
  render.noise_seed = options.seed * 0x9e3779b97f4a7c15ull + 1;
  m.renderer.render(scene.camera, layers, background, render, m.output);
  scene.image.image = m.output.image.clone();
  scene.image.mask = m.output.mask.clone();

  // The naked posed body in the camera frame.
  m.topology.select(m.posed, m.posed_tracking_world);
  const Eigen::Matrix3d R = scene.camera.cam_from_world.linear();
  const Eigen::Vector3d t = scene.camera.cam_from_world.translation();
  scene.posed_tracking = (m.posed_tracking_world * R.transpose()).rowwise() + t.transpose();

  // The occluded lower body: the half-plane of the image on the head's side of the hips.
  const Eigen::Vector3d hips =
      0.5 * (m.keypoints.row(11) + m.keypoints.row(12)).transpose();  // COCO's hips
  Eigen::Vector2d hips_px = Eigen::Vector2d::Zero(), up_px = Eigen::Vector2d::Zero();
  if (options.occlude_lower_body) {
    const double hips_z = (scene.camera.cam_from_world * hips).z();
    if (hips_z <= render.near_plane_m)
      throw Error("render eval scene: the hips are behind the camera");
    hips_px = scene.camera.project(hips);
    up_px = scene.camera.project(hips + Eigen::Vector3d(0, 0.1, 0)) - hips_px;
    if (up_px.norm() < 1e-9) throw Error("render eval scene: the camera looks straight down");
    up_px.normalize();
    scene.image.valid_region = cv::Mat(options.height, options.width, CV_8UC1);
    for (int y = 0; y < options.height; ++y) {
      uchar* row = scene.image.valid_region.ptr<uchar>(y);
      for (int x = 0; x < options.width; ++x) {
        row[x] = (Eigen::Vector2d(x, y) - hips_px).dot(up_px) >= 0 ? 255 : 0;
      }
    }
  }
  auto visible = [&](const Eigen::Vector2d& pixel) {
    return !options.occlude_lower_body || (pixel - hips_px).dot(up_px) >= 0;
  };

  // Markers: each true point's projection plus noise. Every marker draws its noise and its
  // drop from the stream whether given or not, so the noise does not depend on the drops.
  Random random(options.seed);
  struct Candidate {
    ImageMarker marker;
    double keep_draw;
  };
  std::vector<Candidate> candidates;
  const ModelMarkers& a = m.anchors;
  const std::array<int, 6> anchor_vertex = {a.head_top,  a.left_hand,  a.right_hand,
                                            a.left_foot, a.right_foot, a.pelvis};
  for (int k = 0; k < kMarkerCount; ++k) {
    const Eigen::Vector3d p = k < kFirstCocoMarker
                                  ? m.posed_tracking_world.row(anchor_vertex[k]).transpose()
                                  : m.keypoints.row(k - kFirstCocoMarker).transpose();
    const Eigen::Vector2d noise(random.normal(), random.normal());
    const double keep_draw = random.uniform();
    if ((scene.camera.cam_from_world * p).z() <= render.near_plane_m) continue;
    const Eigen::Vector2d truth = scene.camera.project(p);
    const Eigen::Vector2d pixel = truth + options.marker_noise_px * noise;
    if (!(pixel.x() >= -0.5 && pixel.y() >= -0.5 && pixel.x() <= options.width - 0.5 &&
          pixel.y() <= options.height - 0.5) ||
        !visible(truth)) {
      continue;
    }
    candidates.push_back({{static_cast<Marker>(k), pixel, 1.0}, keep_draw});
  }
  // Dropped: the draws below marker_drop, unless too few would be left (then the highest
  // draws are kept).
  std::vector<double> draws;
  for (const Candidate& c : candidates) draws.push_back(c.keep_draw);
  std::sort(draws.begin(), draws.end(), std::greater<>());
  const size_t least = std::min<size_t>(kMinEvalMarkers, draws.size());
  const double threshold = least == 0 ? 0.0 : std::min(options.marker_drop, draws[least - 1]);
  for (const Candidate& c : candidates) {
    if (c.keep_draw >= threshold) scene.image.markers.push_back(c.marker);
  }
  return scene;
}

}  // namespace embody
