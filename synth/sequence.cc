#include "synth/sequence.h"

#include <chrono>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "body/bvh.h"
#include "body/clothes.h"
#include "body/measure.h"
#include "core/error.h"
#include "core/random.h"
#include "synth/shape_json.h"

namespace embody {
namespace {

namespace fs = std::filesystem;

BodyPose slerpPose(const BodyPose& a, const BodyPose& b, double t) {
  BodyPose pose = a;
  for (size_t i = 0; i < a.bone_rotations.size(); ++i) {
    pose.bone_rotations[i] = a.bone_rotations[i].slerp(t, b.bone_rotations[i]);
  }
  pose.root_offset_m = (1 - t) * a.root_offset_m + t * b.root_offset_m;
  return pose;
}

cv::Mat loadTexture(const fs::path& file) {
  if (file.empty()) return {};
  cv::Mat texture = cv::imread(file.string(), cv::IMREAD_COLOR);
  if (texture.empty()) throw Error("cannot read texture " + file.string());
  return texture;
}

struct Garment {
  ClothesProxy proxy;
  DressedGarment dressed;
  cv::Mat texture;
  Vertices posed;
};

double minY(const Vertices& v, int rows) { return v.topRows(rows).col(1).minCoeff(); }

}  // namespace

void SequenceOptions::Check() const {
  if (width <= 0 || height <= 0 || focal_px <= 0)
    throw Error("render: bad camera size or focal length");
  if (fps <= 0) throw Error("render: fps must be positive");
  if (bvh.empty() && pose_chain.empty()) throw Error("render: no motion (give --bvh or --poses)");
  if (frames_per_pose <= 0 || bvh_frame_step <= 0)
    throw Error("render: frame steps must be positive");
  if (camera_distance_m <= 0.3) throw Error("render: camera closer than 0.3 m");
  render.Check();
}

const std::vector<std::pair<std::string, std::string>>& recordedJoints() {
  static const std::vector<std::pair<std::string, std::string>> joints = {
      {"pelvis", "root____head"},
      {"spine", "spine03____head"},
      {"neck", "neck01____head"},
      {"head", "head____head"},
      {"head_top", "head"},
      {"left_shoulder", "upperarm01.L____head"},
      {"left_elbow", "lowerarm01.L____head"},
      {"left_wrist", "wrist.L____head"},
      {"right_shoulder", "upperarm01.R____head"},
      {"right_elbow", "lowerarm01.R____head"},
      {"right_wrist", "wrist.R____head"},
      {"left_hip", "upperleg01.L____head"},
      {"left_knee", "lowerleg01.L____head"},
      {"left_ankle", "foot.L____head"},
      {"left_toe", "toe1-1.L____head"},
      {"right_hip", "upperleg01.R____head"},
      {"right_knee", "lowerleg01.R____head"},
      {"right_ankle", "foot.R____head"},
      {"right_toe", "toe1-1.R____head"},
  };
  return joints;
}

cv::Mat proceduralBackground(int width, int height, uint64_t seed) {
  Random random(seed);
  cv::Mat image(height, width, CV_8UC3);
  const int horizon = static_cast<int>(height * random.uniform(0.55, 0.7));
  const cv::Vec3d wall(random.uniform(150, 210), random.uniform(150, 210),
                       random.uniform(150, 210));
  const cv::Vec3d floor(random.uniform(70, 130), random.uniform(80, 130), random.uniform(90, 140));
  for (int y = 0; y < height; ++y) {
    const bool is_floor = y >= horizon;
    const double shade = is_floor ? 0.8 + 0.4 * (y - horizon) / std::max(1, height - horizon)
                                  : 1.05 - 0.25 * y / std::max(1, horizon);
    const cv::Vec3d c = (is_floor ? floor : wall) * shade;
    auto* row = image.ptr<cv::Vec3b>(y);
    for (int x = 0; x < width; ++x) {
      row[x] = cv::Vec3b(cv::saturate_cast<uchar>(c[0]), cv::saturate_cast<uchar>(c[1]),
                         cv::saturate_cast<uchar>(c[2]));
    }
  }
  // Furniture-like blocks and picture frames: edges and colours a segmenter must ignore.
  for (int i = 0; i < 7; ++i) {
    const int w = static_cast<int>(width * random.uniform(0.05, 0.2));
    const int h = static_cast<int>(height * random.uniform(0.05, 0.3));
    const int x = random.index(std::max(1, width - w));
    const int y = static_cast<int>(random.uniform(0.05, 0.95) * std::max(1, horizon - h / 2));
    const cv::Scalar colour(random.uniform(30, 230), random.uniform(30, 230),
                            random.uniform(30, 230));
    cv::rectangle(image, cv::Rect(x, y, w, h), colour, i % 2 ? cv::FILLED : 3);
  }
  for (int x = 0; x < width; x += std::max(8, width / 12)) {  // floor boards
    cv::line(image, {x, horizon}, {x - width / 3 + 2 * x / 3, height}, cv::Scalar(60, 70, 80), 1);
  }
  return image;
}

namespace {

// The clip's frames from --bvh-first-frame every --bvh-step, the ground track centred on
// the origin, where the camera looks.
std::vector<BodyPose> bvhPoses(const MakehumanData& data, const SequenceOptions& options,
                               const Vertices& joint_rest) {
  std::vector<BodyPose> poses;
  const BvhClip clip = readBvh(options.bvh);
  const BvhRetargeter retargeter(clip, data.skeleton, joint_rest);
  for (int f = options.bvh_first_frame; f < clip.frameCount(); f += options.bvh_frame_step) {
    poses.push_back(retargeter.pose(f));
    if (options.max_frames > 0 && static_cast<int>(poses.size()) >= options.max_frames) break;
  }
  if (poses.empty()) throw Error(options.bvh.string() + ": no frame at or after --bvh-first-frame");
  Eigen::Vector3d lo = poses[0].root_offset_m, hi = lo;
  for (const BodyPose& p : poses) {
    lo = lo.cwiseMin(p.root_offset_m);
    hi = hi.cwiseMax(p.root_offset_m);
  }
  const Eigen::Vector3d centre(0.5 * (lo.x() + hi.x()), 0, 0.5 * (lo.z() + hi.z()));
  for (BodyPose& p : poses) p.root_offset_m -= centre;
  return poses;
}

// The pose chain, each pose slerped into the next over --frames-per-pose frames.
std::vector<BodyPose> chainPoses(const MakehumanData& data, const SequenceOptions& options) {
  std::vector<BodyPose> poses;
  std::vector<BodyPose> keys;
  for (const std::string& name : options.pose_chain) {
    keys.push_back(name == "rest" ? BodyPose::rest(data.skeleton) : data.pose(name));
  }
  for (size_t k = 0; k + 1 < keys.size() || (keys.size() == 1 && k == 0); ++k) {
    const BodyPose& next = keys.size() == 1 ? keys[0] : keys[k + 1];
    for (int i = 0; i < options.frames_per_pose; ++i) {
      poses.push_back(slerpPose(keys[k], next, static_cast<double>(i) / options.frames_per_pose));
    }
    if (keys.size() == 1) break;
  }
  if (keys.size() > 1) poses.push_back(keys.back());
  if (options.max_frames > 0 && static_cast<int>(poses.size()) > options.max_frames) {
    poses.resize(options.max_frames);
  }
  return poses;
}

std::vector<Garment> loadGarments(const MakehumanData& data, const SequenceOptions& options,
                                  const Vertices& rest_vertices) {
  std::vector<Garment> garments;
  for (const std::string& name : options.clothes) {
    Garment g;
    g.proxy = data.loadClothes(name);
    g.dressed = fitGarment(data, g.proxy, rest_vertices);
    g.texture = loadTexture(g.proxy.texture);
    garments.push_back(std::move(g));
  }
  return garments;
}

cv::Mat loadBackground(const SequenceOptions& options) {
  if (options.background.empty()) {
    return proceduralBackground(options.width, options.height, options.seed);
  }
  cv::Mat background = cv::imread(options.background.string(), cv::IMREAD_COLOR);
  if (background.empty())
    throw Error("cannot read background image " + options.background.string());
  return background;
}

// The camera at time t in [0, 1] of the sequence (it orbits by --orbit degrees).
void placeCamera(const SequenceOptions& options, double t, PinholeCamera& camera) {
  const double azimuth = (options.azimuth_deg + options.orbit_deg * t) * M_PI / 180.0;
  const Eigen::Vector3d eye(options.camera_distance_m * std::sin(azimuth), options.camera_height_m,
                            options.camera_distance_m * std::cos(azimuth));
  camera.lookAt(eye, Eigen::Vector3d(0, options.look_at_height_m, 0));
}

Recording recordingHeader(const SequenceOptions& options, const PinholeCamera& camera,
                          const BodyMeasurements& measured) {
  Recording header;
  header.fps = options.fps;
  header.width = options.width;
  header.height = options.height;
  header.generator = "embody " EMBODY_VERSION " render";
  header.camera.K = camera.K;
  header.camera.cam_from_floor = camera.cam_from_world;
  SubjectTruth subject;
  subject.parameters = shapeToJson(options.shape);
  subject.measurements.height_m = measured.height_m;
  subject.measurements.weight_kg = measured.weight_kg;
  subject.measurements.chest_girth_m = measured.chest_girth_m;
  subject.measurements.waist_girth_m = measured.waist_girth_m;
  subject.measurements.hip_girth_m = measured.hip_girth_m;
  subject.clothes = options.clothes;
  header.subject = subject;
  for (const auto& [name, node] : recordedJoints()) header.joint_names.push_back(name);
  return header;
}

// The skeleton node of each recordedJoints() entry.
std::vector<int> recordedJointNodes(const Skeleton& skeleton) {
  std::vector<int> joint_nodes;
  for (const auto& [name, node] : recordedJoints()) {
    int index = -1;
    for (size_t n = 0; n < skeleton.nodes.size(); ++n) {
      if (skeleton.nodes[n].name == node) index = static_cast<int>(n);
    }
    if (index < 0) throw Error("skeleton lacks node '" + node + "'");
    joint_nodes.push_back(index);
  }
  return joint_nodes;
}

// The skin, then each garment (textured where it has a texture and corner uvs).
std::vector<RenderLayer> frameLayers(const MakehumanData& data, const Vertices& posed,
                                     const cv::Mat& skin, const std::vector<Garment>& garments) {
  std::vector<RenderLayer> layers;
  RenderLayer skin_layer;
  skin_layer.vertices = &posed;
  skin_layer.triangles = &data.mesh.body_triangles;
  if (!skin.empty()) {
    skin_layer.corner_uvs = &data.mesh.body_corner_uvs;
    skin_layer.texture = &skin;
  }
  layers.push_back(skin_layer);
  for (const Garment& g : garments) {
    RenderLayer layer;
    layer.vertices = &g.posed;
    layer.triangles = &g.proxy.triangles;
    if (!g.texture.empty() && g.proxy.corner_uvs.rows() == g.proxy.triangles.rows() * 3) {
      layer.corner_uvs = &g.proxy.corner_uvs;
      layer.texture = &g.texture;
    }
    layers.push_back(layer);
  }
  return layers;
}

// Frame f's ground truth: the bones that are not at rest, and the recorded joints in 3-D
// and in the image.
FrameTruth frameTruth(const MakehumanData& data, const SequenceOptions& options, size_t f,
                      const BodyPose& pose, const Vertices& joints,
                      const std::vector<int>& joint_nodes, const PinholeCamera& camera) {
  FrameTruth truth;
  truth.index = static_cast<int64_t>(f);
  truth.time_s = f / options.fps;
  if (options.orbit_deg != 0) truth.cam_from_floor = camera.cam_from_world;
  for (size_t b = 0; b < data.skeleton.bones.size(); ++b) {
    if (pose.bone_rotations[b].angularDistance(Eigen::Quaterniond::Identity()) > 1e-6) {
      truth.pose[data.skeleton.bones[b].name] = pose.bone_rotations[b];
    }
  }
  truth.root_position_m = joints.row(joint_nodes[0]).transpose();
  for (int node : joint_nodes) {
    const Eigen::Vector3d p = joints.row(node).transpose();
    truth.joints_3d.push_back(p);
    truth.joints_2d.push_back(camera.project(p));
  }
  return truth;
}

}  // namespace

SequenceReport renderSequence(const MakehumanData& data, const SequenceOptions& options,
                              const fs::path& sidecar,
                              const std::function<void(int, int)>& progress) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const int body_count = data.mesh.body_vertex_count;
  const ShapedBody body = shapeBody(data, options.shape);
  const BodyMeasurements measured =
      measureBody(body.rest_vertices.topRows(body_count), data.mesh.body_triangles, data.skeleton,
                  body.joint_rest);
  // Stand the rest pose on the floor (y = 0).
  const Eigen::Vector3d on_floor(0, -minY(body.rest_vertices, body_count), 0);
  const std::vector<BodyPose> poses =
      options.bvh.empty() ? chainPoses(data, options) : bvhPoses(data, options, body.joint_rest);

  // Appearance.
  const cv::Mat skin =
      options.skin.empty() ? cv::Mat() : loadTexture(data.skinTexture(options.skin));
  std::vector<Garment> garments = loadGarments(data, options, body.rest_vertices);
  const cv::Mat background = loadBackground(options);

  PinholeCamera camera = PinholeCamera::fromFocal(options.width, options.height, options.focal_px);
  placeCamera(options, 0, camera);
  const std::vector<int> joint_nodes = recordedJointNodes(data.skeleton);
  RecordingWriterOptions writer_options = options.writer;
  writer_options.masks = true;
  RecordingWriter writer(sidecar, recordingHeader(options, camera, measured), writer_options);
  {
    Vertices rest_on_floor = body.rest_vertices.topRows(body_count);
    rest_on_floor.rowwise() += on_floor.transpose();
    writer.writeRestMesh(rest_on_floor, data.mesh.body_triangles);
  }

  Renderer renderer;
  RenderOutput output;
  Vertices posed;
  double render_ms = 0;
  const bool moving = options.orbit_deg != 0;
  for (size_t f = 0; f < poses.size(); ++f) {
    BodyPose pose = poses[f];
    pose.root_offset_m += on_floor;
    const auto transforms = skinningTransforms(data.skeleton, body.joint_rest, pose);
    skinPoints(body.rest_vertices, data.mesh.skin, transforms, posed);
    for (Garment& g : garments) poseGarment(g.dressed, transforms, g.posed);
    if (moving) {
      placeCamera(options, poses.size() > 1 ? static_cast<double>(f) / (poses.size() - 1) : 0.0,
                  camera);
    }
    const std::vector<RenderLayer> layers = frameLayers(data, posed, skin, garments);
    RenderOptions render = options.render;
    render.noise_seed = options.render.noise_seed ^ (options.seed * 1000003ull + f);
    const auto t0 = std::chrono::steady_clock::now();
    renderer.render(camera, layers, background, render, output);
    render_ms +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();

    const Vertices joints = poseJoints(transforms, body.joint_rest);
    writer.append(output.image, output.mask,
                  frameTruth(data, options, f, pose, joints, joint_nodes, camera));
    if (progress) progress(static_cast<int>(f) + 1, static_cast<int>(poses.size()));
  }
  writer.finish();
  SequenceReport report;
  report.frames = static_cast<int>(poses.size());
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  report.render_ms_mean = render_ms / std::max<size_t>(1, poses.size());
  report.video_codec = writer.videoCodec();
  return report;
}

}  // namespace embody
