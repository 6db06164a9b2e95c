#include "synth/render.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <string>

#include "core/error.h"
#include "core/random.h"

namespace embody {

// A vertex of a triangle being clipped: its projection K * point and its barycentric
// coordinates in the original face, both linear in the camera frame, so exact to clip.
struct Renderer::ClipVertex {
  Eigen::Vector3d projected;
  Eigen::Vector3d bary;
};

namespace {

// Fixed-point vertex positions make the edge functions exact integers: the fill rule then
// decides every tie the same way for both triangles of an edge.
constexpr int kSubpixelBits = 8;
constexpr int64_t kSubpixel = int64_t{1} << kSubpixelBits;
constexpr double kSubpixelScale = static_cast<double>(kSubpixel);
// Triangles reaching further than this beyond the image are clipped, which bounds the
// fixed-point coordinates (so the int64 edge functions cannot overflow) without clipping
// the many triangles that merely stick out of the image a little.
constexpr double kGuardBandPx = 4096.0;
constexpr int kMaxImageSide = 16384;
constexpr int kMaxLayers = 255;  // labels are 8-bit, 0 = empty
constexpr int kClipPlaneCount = 5;
constexpr int kMaxClipVertices = 3 + kClipPlaneCount;

// a * px + b * py + c * pz + d >= 0 for the kept side, p = K * point_in_cam.
struct ClipPlane {
  double a, b, c, d;
  double distance(const Eigen::Vector3d& p) const { return a * p.x() + b * p.y() + c * p.z() + d; }
};

// The near plane, then the guard band around the image (pixel x = px / pz, ...).
std::array<ClipPlane, kClipPlaneCount> clipPlanes(int width, int height, double near_plane_m) {
  const double right = width - 1 + kGuardBandPx;
  const double bottom = height - 1 + kGuardBandPx;
  return {{{0, 0, 1, -near_plane_m},
           {1, 0, kGuardBandPx, 0},
           {-1, 0, right, 0},
           {0, 1, kGuardBandPx, 0},
           {0, -1, bottom, 0}}};
}

int64_t floorDiv(int64_t numerator, int64_t denominator) {  // denominator > 0
  const int64_t quotient = numerator / denominator;
  return (numerator % denominator != 0 && numerator < 0) ? quotient - 1 : quotient;
}

int64_t ceilDiv(int64_t numerator, int64_t denominator) {  // denominator > 0
  return -floorDiv(-numerator, denominator);
}

// Top-left rule for edge direction (dx, dy) of a triangle with positive edge functions
// inside, y down: pixel centres exactly on a top or left edge belong to the triangle.
bool isTopLeftEdge(int64_t dx, int64_t dy) { return dy < 0 || (dy == 0 && dx > 0); }

// Sutherland-Hodgman: clips polygon[0, count) (a Renderer::ClipVertex array of
// kMaxClipVertices) in place against the planes flagged in `crossed`; returns the new
// count (under 3: nothing left).
template <typename ClipVertex>
int clipPolygon(ClipVertex* polygon, int count, uint8_t crossed,
                const std::array<ClipPlane, kClipPlaneCount>& planes) {
  ClipVertex clipped[kMaxClipVertices];
  for (int k = 0; k < kClipPlaneCount && count >= 3; ++k) {
    if (!(crossed & (1u << k))) continue;
    int clipped_count = 0;
    for (int i = 0; i < count; ++i) {
      const ClipVertex& current = polygon[i];
      const ClipVertex& next = polygon[(i + 1) % count];
      const double d_current = planes[k].distance(current.projected);
      const double d_next = planes[k].distance(next.projected);
      if (d_current >= 0.0) clipped[clipped_count++] = current;
      if ((d_current >= 0.0) != (d_next >= 0.0)) {
        // Interpolate from the inside end: the faces sharing this edge get the very
        // same new vertex, so clipping opens no crack between them.
        const ClipVertex& inside = d_current >= 0.0 ? current : next;
        const ClipVertex& outside = d_current >= 0.0 ? next : current;
        const double d_inside = std::max(d_current, d_next);
        const double d_outside = std::min(d_current, d_next);
        const double t = d_inside / (d_inside - d_outside);
        clipped[clipped_count++] = {inside.projected + t * (outside.projected - inside.projected),
                                    inside.bary + t * (outside.bary - inside.bary)};
      }
    }
    std::copy(clipped, clipped + clipped_count, polygon);
    count = clipped_count;
  }
  return count;
}

// A triangle's pixels, walked row by row: the bounding box, the three edge functions at
// its first pixel and their steps, and the plane of 1/z.
struct EdgeWalk {
  int x_min, x_max, y_min, y_max;
  int64_t edge_row[3], step_x[3], step_y[3];
  double inv_z_dx, inv_z_dy, inv_z_start, origin_y;
};

// Writes the walk's pixels that are nearer than what the buffers (width pixels a row)
// hold; returns the number of pixels the triangle covers.
int64_t scanTriangle(EdgeWalk walk, int width, int32_t id, float* inv_z_buffer,
                     int32_t* triangle_buffer) {
  int64_t fragments = 0;
  for (int py = walk.y_min; py <= walk.y_max; ++py) {
    int64_t e0 = walk.edge_row[0], e1 = walk.edge_row[1], e2 = walk.edge_row[2];
    float* inv_z_row = inv_z_buffer + static_cast<size_t>(py) * width;
    int32_t* triangle_row = triangle_buffer + static_cast<size_t>(py) * width;
    double depth_key = walk.inv_z_dy * (py - walk.origin_y) + walk.inv_z_start;  // 1/z here
    bool entered = false;
    for (int px = walk.x_min; px <= walk.x_max; ++px) {
      if ((e0 | e1 | e2) >= 0) {
        entered = true;
        ++fragments;
        const float key = static_cast<float>(depth_key);
        if (key > inv_z_row[px]) {  // nearer; exact ties keep the first drawn
          inv_z_row[px] = key;
          triangle_row[px] = id;
        }
      } else if (entered) {
        break;  // a triangle is convex: nothing more on this row
      }
      e0 += walk.step_x[0];
      e1 += walk.step_x[1];
      e2 += walk.step_x[2];
      depth_key += walk.inv_z_dx;
    }
    walk.edge_row[0] += walk.step_y[0];
    walk.edge_row[1] += walk.step_y[1];
    walk.edge_row[2] += walk.step_y[2];
  }
  return fragments;
}

// Rounds to the nearest integer, halves away from zero; inline, unlike std::llround.
int64_t roundToInt(double value) {
  return value >= 0.0 ? static_cast<int64_t>(value + 0.5) : -static_cast<int64_t>(0.5 - value);
}

// A CV_8UC3 texture's pixels, copied out of the cv::Mat so that the hot loop holds them
// in registers.
struct TextureView {
  const uint8_t* data = nullptr;
  size_t step = 0;  // bytes per row
  int cols = 0, rows = 0;

  TextureView() = default;
  explicit TextureView(const cv::Mat& texture)
      : data(texture.data), step(texture.step[0]), cols(texture.cols), rows(texture.rows) {}

  // Bilinear BGR sample at (u right, v up) in [0, 1], texel centres at (i + 0.5) / size,
  // clamped to the edge texels. Integer weights in 1/256 texel (cv::remap uses 1/32):
  // exact on flat regions, and much cheaper than weighing in double.
  void sample(double u, double v, double bgr[3]) const {
    const double x = std::clamp(u * cols - 0.5, 0.0, cols - 1.0);
    const double y = std::clamp((1.0 - v) * rows - 0.5, 0.0, rows - 1.0);
    const int x_fixed = static_cast<int>(x * 256.0), y_fixed = static_cast<int>(y * 256.0);
    const int x0 = x_fixed >> 8, y0 = y_fixed >> 8;
    const int wx = x_fixed & 255, wy = y_fixed & 255;
    // The right or lower neighbour, or the texel itself on the last column or row.
    const int right = x0 + 1 < cols ? 3 : 0;
    const size_t down = y0 + 1 < rows ? step : 0;
    const uint8_t* top_left = data + y0 * step + 3 * x0;
    const uint8_t* bottom_left = top_left + down;
    const int w_top_left = (256 - wx) * (256 - wy), w_top_right = wx * (256 - wy);
    const int w_bottom_left = (256 - wx) * wy, w_bottom_right = wx * wy;  // sum: 65536
    for (int c = 0; c < 3; ++c) {
      const int sum = top_left[c] * w_top_left + top_left[right + c] * w_top_right +
                      bottom_left[c] * w_bottom_left + bottom_left[right + c] * w_bottom_right;
      bgr[c] = sum * (1.0 / 65536.0);
    }
  }
};

void checkCamera(const PinholeCamera& camera) {
  if (camera.width < 1 || camera.height < 1 || camera.width > kMaxImageSide ||
      camera.height > kMaxImageSide)
    throw Error("render: camera size " + std::to_string(camera.width) + "x" +
                std::to_string(camera.height) + " is outside 1.." + std::to_string(kMaxImageSide) +
                " pixels");
  const Eigen::Matrix3d& K = camera.K;
  if (!K.allFinite() || K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) != 1.0)
    throw Error("render: camera K must be finite with last row 0 0 1");
  if (!camera.cam_from_world.matrix().allFinite())
    throw Error("render: camera cam_from_world is not finite");
}

void checkLayer(const RenderLayer& layer, int index) {
  const std::string name = "render layer " + std::to_string(index);
  if (layer.vertices == nullptr) throw Error(name + ": vertices is null");
  if (layer.triangles == nullptr) throw Error(name + ": triangles is null");
  const Vertices& vertices = *layer.vertices;
  const Triangles& triangles = *layer.triangles;
  if (!vertices.allFinite()) throw Error(name + ": a vertex is not finite");
  const int vertex_count = static_cast<int>(vertices.rows());
  if (triangles.size() > 0 && (triangles.minCoeff() < 0 || triangles.maxCoeff() >= vertex_count)) {
    for (int f = 0; f < triangles.rows(); ++f)
      for (int k = 0; k < 3; ++k)
        if (triangles(f, k) < 0 || triangles(f, k) >= vertex_count)
          throw Error(name + ": triangle " + std::to_string(f) + " corner " + std::to_string(k) +
                      " has vertex index " + std::to_string(triangles(f, k)) + ", outside [0, " +
                      std::to_string(vertex_count) + ")");
  }
  if (layer.corner_uvs != nullptr) {
    if (layer.corner_uvs->rows() != 3 * triangles.rows())
      throw Error(name + ": corner_uvs has " + std::to_string(layer.corner_uvs->rows()) +
                  " rows, expected 3 per triangle = " + std::to_string(3 * triangles.rows()));
    if (!layer.corner_uvs->allFinite()) throw Error(name + ": a corner uv is not finite");
  }
  if (layer.texture != nullptr) {
    if (layer.texture->empty() || layer.texture->type() != CV_8UC3)
      throw Error(name + ": texture must be a non-empty CV_8UC3 (BGR) image, got " +
                  (layer.texture->empty() ? std::string("an empty one")
                                          : cv::typeToString(layer.texture->type())));
    if (layer.corner_uvs == nullptr) throw Error(name + ": a texture needs corner_uvs");
  }
  for (int c = 0; c < 3; ++c)
    if (!(layer.colour_bgr[c] >= 0.0 && layer.colour_bgr[c] <= 255.0))
      throw Error(name + ": colour_bgr must be within 0..255");
}

void requireNonNegative(double value, const char* field) {
  if (!(std::isfinite(value) && value >= 0.0))
    throw Error(std::string("RenderOptions: ") + field + " must be finite and >= 0, got " +
                std::to_string(value));
}

}  // namespace

void Renderer::buildNoiseTable(double sigma) {
  // The image is 8-bit, so the noise is drawn already rounded to whole levels: offset k
  // has probability Phi((k + 1/2) / sigma) - Phi((k - 1/2) / sigma), the law of
  // round(sigma * n) for a standard normal n. Walker's alias method (Vose's construction)
  // then draws it from 32 random bits and one comparison, far faster than Box-Muller.
  const int reach = static_cast<int>(std::ceil(8.0 * sigma)) + 1;  // beyond: p < 1e-15
  const int count = 2 * reach + 1;
  std::vector<double> scaled(count);
  const double to_erfc = 1.0 / (sigma * std::numbers::sqrt2);
  double total = 0.0;
  for (int k = 0; k <= reach; ++k) {  // erfc keeps the tail accurate; mirror for k < 0
    const double p = 0.5 * (std::erfc((k - 0.5) * to_erfc) - std::erfc((k + 0.5) * to_erfc));
    scaled[reach + k] = scaled[reach - k] = p;
    total += k == 0 ? p : 2.0 * p;
  }
  for (double& p : scaled) p *= count / total;
  noise_threshold_.assign(count, uint64_t{1} << 32);
  noise_alias_.resize(count);
  for (int i = 0; i < count; ++i) noise_alias_[i] = i;
  std::vector<int> small, large;
  for (int i = 0; i < count; ++i) (scaled[i] < 1.0 ? small : large).push_back(i);
  while (!small.empty() && !large.empty()) {
    const int s = small.back(), l = large.back();
    small.pop_back();
    large.pop_back();
    noise_threshold_[s] = static_cast<uint64_t>(scaled[s] * 0x1.0p32);
    noise_alias_[s] = l;
    scaled[l] -= 1.0 - scaled[s];
    (scaled[l] < 1.0 ? small : large).push_back(l);
  }
  noise_reach_ = reach;
  noise_sigma_ = sigma;
}

void Renderer::addNoise(cv::Mat& image, double sigma, uint64_t seed) {
  if (sigma != noise_sigma_) buildNoiseTable(sigma);
  Random random(seed);  // splitmix64: the same numbers on every platform
  const uint64_t count = noise_threshold_.size();
  // A 32-bit uniform picks a column with its high part of uniform * count, and the low
  // part, uniform again within the column, decides between it and its alias.
  auto offset = [&](uint32_t uniform) {
    const uint64_t scaled = uniform * count;
    const uint64_t column = scaled >> 32;
    const int value = (scaled & 0xffffffffu) < noise_threshold_[column] ? static_cast<int>(column)
                                                                        : noise_alias_[column];
    return value - noise_reach_;
  };
  // Two samples per draw, pairs taken within each row so that the noise does not depend
  // on whether the image rows are contiguous.
  const int row_bytes = image.cols * image.channels();
  for (int y = 0; y < image.rows; ++y) {
    uint8_t* row = image.ptr<uint8_t>(y);
    int i = 0;
    for (; i + 1 < row_bytes; i += 2) {
      const uint64_t bits = random.next();
      row[i] = static_cast<uint8_t>(std::clamp(row[i] + offset(uint32_t(bits)), 0, 255));
      row[i + 1] =
          static_cast<uint8_t>(std::clamp(row[i + 1] + offset(uint32_t(bits >> 32)), 0, 255));
    }
    if (i < row_bytes)
      row[i] = static_cast<uint8_t>(std::clamp(row[i] + offset(uint32_t(random.next())), 0, 255));
  }
}

void RenderOptions::Check() const {
  if (!light_dir_in_cam.allFinite() || light_dir_in_cam.norm() < 1e-12)
    throw Error("RenderOptions: light_dir_in_cam must be a finite, nonzero direction");
  requireNonNegative(ambient, "ambient");
  requireNonNegative(diffuse, "diffuse");
  requireNonNegative(noise_sigma, "noise_sigma");
  if (noise_sigma > 255.0)
    throw Error("RenderOptions: noise_sigma must be at most 255 levels, got " +
                std::to_string(noise_sigma));
  if (!(std::isfinite(near_plane_m) && near_plane_m > 0.0))
    throw Error("RenderOptions: near_plane_m must be finite and > 0, got " +
                std::to_string(near_plane_m));
  if (shading != Shading::kFlat && shading != Shading::kSmooth)
    throw Error("RenderOptions: unknown shading");
}

void Renderer::render(const PinholeCamera& camera, std::span<const RenderLayer> layers,
                      const cv::Mat& background, const RenderOptions& options, RenderOutput& out) {
  options.Check();
  checkCamera(camera);
  if (layers.size() > static_cast<size_t>(kMaxLayers))
    throw Error("render: " + std::to_string(layers.size()) + " layers, at most " +
                std::to_string(kMaxLayers));
  for (size_t i = 0; i < layers.size(); ++i) checkLayer(layers[i], static_cast<int>(i));
  if (!background.empty() && background.type() != CV_8UC3)
    throw Error("render: background must be CV_8UC3 (BGR) or empty, got " +
                cv::typeToString(background.type()));

  width_ = camera.width;
  height_ = camera.height;
  const cv::Size size(width_, height_);
  // A header copy keeps the pixels alive even if `background` is out.image itself.
  cv::Mat source = background;
  if (!source.empty() && source.size() != size) {
    cv::resize(source, resized_background_, size, 0, 0, cv::INTER_LINEAR);
    source = resized_background_;
  }
  out.image.create(size, CV_8UC3);
  if (source.empty())
    out.image.setTo(cv::Scalar::all(128));
  else if (source.data != out.image.data)
    source.copyTo(out.image);
  out.mask.create(size, CV_8UC1);
  out.depth.create(size, CV_32FC1);
  out.labels.create(size, CV_8UC1);

  const size_t pixel_count = static_cast<size_t>(width_) * height_;
  inv_z_buffer_.assign(pixel_count, 0.0f);
  triangle_buffer_.assign(pixel_count, -1);
  raster_triangles_.clear();
  stats_ = RenderStats{};
  if (layer_scratch_.size() < layers.size()) layer_scratch_.resize(layers.size());

  for (size_t i = 0; i < layers.size(); ++i)
    rasteriseLayer(camera, layers[i], static_cast<int>(i), options);
  shade(layers, options, out);
  if (options.noise_sigma > 0.0) addNoise(out.image, options.noise_sigma, options.noise_seed);
  out.stats = stats_;
}

Renderer::ScreenVertex Renderer::toScreen(const Eigen::Vector3d& projected) {
  const double inv_z = 1.0 / projected.z();
  return {roundToInt(projected.x() * inv_z * kSubpixelScale),
          roundToInt(projected.y() * inv_z * kSubpixelScale), inv_z};
}

void Renderer::projectVertices(const PinholeCamera& camera, const Vertices& vertices,
                               double near_plane_m, LayerScratch& scratch) const {
  const int vertex_count = static_cast<int>(vertices.rows());
  scratch.points.resize(vertex_count);
  scratch.projected.resize(vertex_count);
  scratch.screen.resize(vertex_count);
  scratch.outcodes.resize(vertex_count);
  const auto planes = clipPlanes(width_, height_, near_plane_m);
  const Eigen::Matrix3d rotation = camera.cam_from_world.linear();
  const Eigen::Vector3d translation = camera.cam_from_world.translation();
  for (int v = 0; v < vertex_count; ++v) {
    const Eigen::Vector3d point = rotation * vertices.row(v).transpose() + translation;
    const Eigen::Vector3d projected = camera.K * point;
    uint8_t outcode = 0;
    for (int k = 0; k < kClipPlaneCount; ++k)
      if (planes[k].distance(projected) < 0.0) outcode |= uint8_t(1u << k);
    scratch.points[v] = point;
    scratch.projected[v] = projected;
    scratch.outcodes[v] = outcode;
    // Projected once per vertex, not once per face using it; only valid unclipped.
    if (outcode == 0) scratch.screen[v] = toScreen(projected);
  }
}

void Renderer::rasteriseLayer(const PinholeCamera& camera, const RenderLayer& layer,
                              int layer_index, const RenderOptions& options) {
  const Triangles& triangles = *layer.triangles;
  const int vertex_count = static_cast<int>(layer.vertices->rows());
  const int face_count = static_cast<int>(triangles.rows());
  LayerScratch& scratch = layer_scratch_[layer_index];
  projectVertices(camera, *layer.vertices, options.near_plane_m, scratch);
  scratch.face_normals.resize(face_count);

  // One pass over the faces: normals (vertex normals are only needed by the shading pass,
  // after every face has added its share) and rasterisation.
  const auto planes = clipPlanes(width_, height_, options.near_plane_m);
  const bool smooth = options.shading == Shading::kSmooth;
  if (smooth) scratch.vertex_normals.assign(vertex_count, Eigen::Vector3d::Zero());
  ClipVertex polygon[kMaxClipVertices];
  for (int f = 0; f < face_count; ++f) {
    const int corners[3] = {triangles(f, 0), triangles(f, 1), triangles(f, 2)};
    const Eigen::Vector3d& p0 = scratch.points[corners[0]];
    // Twice the area along the normal: summing these weighs vertex normals by area.
    const Eigen::Vector3d normal =
        (scratch.points[corners[1]] - p0).cross(scratch.points[corners[2]] - p0);
    if (smooth) {
      for (const int corner : corners) scratch.vertex_normals[corner] += normal;
    }
    const double length = normal.norm();
    scratch.face_normals[f] =
        length > 0.0 ? Eigen::Vector3d(normal / length) : Eigen::Vector3d::Zero();

    const uint8_t outcodes[3] = {scratch.outcodes[corners[0]], scratch.outcodes[corners[1]],
                                 scratch.outcodes[corners[2]]};
    if (outcodes[0] & outcodes[1] & outcodes[2]) continue;  // wholly outside one plane
    const bool back_facing = normal.dot(p0) > 0.0;
    const uint8_t crossed = outcodes[0] | outcodes[1] | outcodes[2];
    if (crossed == 0) {
      const ScreenVertex screen[3] = {scratch.screen[corners[0]], scratch.screen[corners[1]],
                                      scratch.screen[corners[2]]};
      rasteriseTriangle(screen, nullptr, layer_index, f, back_facing);
      continue;
    }
    // Clipped against the planes some corner is outside of, then drawn as a fan.
    for (int k = 0; k < 3; ++k)
      polygon[k] = {scratch.projected[corners[k]], Eigen::Vector3d::Unit(k)};
    const int count = clipPolygon(polygon, 3, crossed, planes);
    for (int i = 1; i + 1 < count; ++i) {
      const ClipVertex* fan[3] = {&polygon[0], &polygon[i], &polygon[i + 1]};
      const ScreenVertex screen[3] = {toScreen(fan[0]->projected), toScreen(fan[1]->projected),
                                      toScreen(fan[2]->projected)};
      const Eigen::Vector3d barys[3] = {fan[0]->bary, fan[1]->bary, fan[2]->bary};
      rasteriseTriangle(screen, barys, layer_index, f, back_facing);
    }
  }
  if (smooth) setVertexLambert(options, scratch);
}

// Lambert at each vertex, for either side; shading interpolates it.
void Renderer::setVertexLambert(const RenderOptions& options, LayerScratch& scratch) {
  const Eigen::Vector3d towards_light = -options.light_dir_in_cam.normalized();
  const int vertex_count = static_cast<int>(scratch.vertex_normals.size());
  scratch.vertex_lambert.resize(vertex_count);
  for (int v = 0; v < vertex_count; ++v) {
    const double length = scratch.vertex_normals[v].norm();
    const double cosine =
        length > 0.0 ? scratch.vertex_normals[v].dot(towards_light) / length : 0.0;
    scratch.vertex_lambert[v] = {std::max(0.0, cosine), std::max(0.0, -cosine)};
  }
}

void Renderer::rasteriseTriangle(const ScreenVertex* corners, const Eigen::Vector3d* barys,
                                 int layer_index, int face, bool back_facing) {
  int order[3] = {0, 1, 2};
  int64_t doubled_area = (corners[1].x - corners[0].x) * (corners[2].y - corners[0].y) -
                         (corners[1].y - corners[0].y) * (corners[2].x - corners[0].x);
  if (doubled_area == 0) return;
  if (doubled_area < 0) {  // make the edge functions positive inside
    std::swap(order[1], order[2]);
    doubled_area = -doubled_area;
  }
  EdgeWalk walk;
  const int64_t x[3] = {corners[order[0]].x, corners[order[1]].x, corners[order[2]].x};
  const int64_t y[3] = {corners[order[0]].y, corners[order[1]].y, corners[order[2]].y};
  const double inv_z[3] = {corners[order[0]].inv_z, corners[order[1]].inv_z,
                           corners[order[2]].inv_z};
  walk.x_min =
      static_cast<int>(std::max<int64_t>(0, ceilDiv(std::min({x[0], x[1], x[2]}), kSubpixel)));
  walk.x_max = static_cast<int>(
      std::min<int64_t>(width_ - 1, floorDiv(std::max({x[0], x[1], x[2]}), kSubpixel)));
  walk.y_min =
      static_cast<int>(std::max<int64_t>(0, ceilDiv(std::min({y[0], y[1], y[2]}), kSubpixel)));
  walk.y_max = static_cast<int>(
      std::min<int64_t>(height_ - 1, floorDiv(std::max({y[0], y[1], y[2]}), kSubpixel)));
  if (walk.x_min > walk.x_max || walk.y_min > walk.y_max) return;

  // Edge function i is zero on the edge opposite corner i and equals doubled_area at it;
  // divided by the area it is barycentric i, a plane over the pixels.
  RasterTriangle triangle;
  triangle.origin_x = x[0] / kSubpixelScale;
  triangle.origin_y = y[0] / kSubpixelScale;
  const double inv_area_px = (kSubpixelScale * kSubpixelScale) / doubled_area;
  const int64_t start_x = walk.x_min * kSubpixel, start_y = walk.y_min * kSubpixel;
  double bary_plane[3][3];
  for (int i = 0; i < 3; ++i) {
    const int a = i == 2 ? 0 : i + 1, b = i == 0 ? 2 : i - 1;
    const int64_t dx = x[b] - x[a], dy = y[b] - y[a];
    walk.edge_row[i] =
        dx * (start_y - y[a]) - dy * (start_x - x[a]) - (isTopLeftEdge(dx, dy) ? 0 : 1);
    walk.step_x[i] = -dy * kSubpixel;
    walk.step_y[i] = dx * kSubpixel;
    const double dx_px = dx / kSubpixelScale, dy_px = dy / kSubpixelScale;
    bary_plane[i][0] = -dy_px * inv_area_px;
    bary_plane[i][1] = dx_px * inv_area_px;
    bary_plane[i][2] = (dx_px * (triangle.origin_y - y[a] / kSubpixelScale) -
                        dy_px * (triangle.origin_x - x[a] / kSubpixelScale)) *
                       inv_area_px;
  }
  // Perspective: 1/z and (barycentric of the face) / z are planes over the pixels.
  for (int k = 0; k < 3; ++k) {
    triangle.inv_z[k] =
        inv_z[0] * bary_plane[0][k] + inv_z[1] * bary_plane[1][k] + inv_z[2] * bary_plane[2][k];
  }
  if (barys == nullptr) {  // the face's own corners; only 1 and 2 may have swapped
    const int corner1 = order[1] == 1 ? 1 : 2;
    for (int k = 0; k < 3; ++k) {
      triangle.bary0_over_z[k] = inv_z[0] * bary_plane[0][k];
      triangle.bary1_over_z[k] = inv_z[corner1] * bary_plane[corner1][k];
    }
  } else {
    for (int k = 0; k < 3; ++k) {
      triangle.bary0_over_z[k] = triangle.bary1_over_z[k] = 0.0;
      for (int i = 0; i < 3; ++i) {
        triangle.bary0_over_z[k] += inv_z[i] * barys[order[i]][0] * bary_plane[i][k];
        triangle.bary1_over_z[k] += inv_z[i] * barys[order[i]][1] * bary_plane[i][k];
      }
    }
  }
  triangle.layer = layer_index;
  triangle.face = face;
  triangle.back_facing = back_facing;
  const int32_t id = static_cast<int32_t>(raster_triangles_.size());
  raster_triangles_.push_back(triangle);
  ++stats_.triangles_rasterised;

  walk.inv_z_dx = triangle.inv_z[0];
  walk.inv_z_dy = triangle.inv_z[1];
  walk.inv_z_start = walk.inv_z_dx * (walk.x_min - triangle.origin_x) + triangle.inv_z[2];
  walk.origin_y = triangle.origin_y;
  stats_.fragments += scanTriangle(walk, width_, id, inv_z_buffer_.data(), triangle_buffer_.data());
}

void Renderer::shade(std::span<const RenderLayer> layers, const RenderOptions& options,
                     RenderOutput& out) const {
  out.mask.setTo(0);
  out.depth.setTo(0);
  out.labels.setTo(0);
  const Eigen::Vector3d light = -options.light_dir_in_cam.normalized();  // towards it
  const double ambient = options.ambient, diffuse = options.diffuse;
  const bool smooth = options.shading == Shading::kSmooth;
  // Neighbouring pixels mostly show the same triangle: its data is gathered into locals
  // once per run of pixels (locals, which the byte stores below cannot alias).
  int32_t current_id = -1;
  struct {
    double origin_x, origin_y, inv_z[3], bary0_over_z[3], bary1_over_z[3];
    double intensity[3];  // per corner
    double u[3], v[3];
    double colour[3];
    bool textured;
    uint8_t mask, label;
  } run = {};
  TextureView texture;
  for (int py = 0; py < height_; ++py) {
    const int32_t* triangle_row = triangle_buffer_.data() + static_cast<size_t>(py) * width_;
    uint8_t* image_row = out.image.ptr<uint8_t>(py);
    uint8_t* mask_row = out.mask.ptr<uint8_t>(py);
    float* depth_row = out.depth.ptr<float>(py);
    uint8_t* label_row = out.labels.ptr<uint8_t>(py);
    for (int px = 0; px < width_; ++px) {
      const int32_t id = triangle_row[px];
      if (id < 0) continue;
      if (id != current_id) {
        current_id = id;
        const RasterTriangle& triangle = raster_triangles_[id];
        const RenderLayer& layer = layers[triangle.layer];
        const LayerScratch& scratch = layer_scratch_[triangle.layer];
        const int face = triangle.face;
        run.origin_x = triangle.origin_x;
        run.origin_y = triangle.origin_y;
        for (int k = 0; k < 3; ++k) {
          run.inv_z[k] = triangle.inv_z[k];
          run.bary0_over_z[k] = triangle.bary0_over_z[k];
          run.bary1_over_z[k] = triangle.bary1_over_z[k];
        }
        // A lit back face is lit from its other side.
        const bool other_side = triangle.back_facing && options.two_sided;
        if (smooth) {
          for (int k = 0; k < 3; ++k) {
            const auto& lambert = scratch.vertex_lambert[(*layer.triangles)(face, k)];
            run.intensity[k] = ambient + diffuse * lambert[other_side ? 1 : 0];
          }
        } else {
          const double cosine = scratch.face_normals[face].dot(light);
          run.intensity[0] = run.intensity[1] = run.intensity[2] =
              ambient + diffuse * std::max(0.0, other_side ? -cosine : cosine);
        }
        run.textured = layer.texture != nullptr;
        if (run.textured) {
          texture = TextureView(*layer.texture);
          for (int k = 0; k < 3; ++k) {
            run.u[k] = (*layer.corner_uvs)(3 * face + k, 0);
            run.v[k] = (*layer.corner_uvs)(3 * face + k, 1);
          }
        }
        for (int c = 0; c < 3; ++c) run.colour[c] = layer.colour_bgr[c];
        run.mask = layer.in_mask ? 255 : 0;
        run.label = static_cast<uint8_t>(triangle.layer + 1);
      }
      const double dx = px - run.origin_x, dy = py - run.origin_y;
      const double z = 1.0 / (run.inv_z[0] * dx + run.inv_z[1] * dy + run.inv_z[2]);
      const double b0 =
          (run.bary0_over_z[0] * dx + run.bary0_over_z[1] * dy + run.bary0_over_z[2]) * z;
      const double b1 =
          (run.bary1_over_z[0] * dx + run.bary1_over_z[1] * dy + run.bary1_over_z[2]) * z;
      const double b2 = 1.0 - b0 - b1;

      // (Barycentrics may stray just below 0 at pixels on a snapped edge: hence the clamp.)
      const double intensity =
          b0 * run.intensity[0] + b1 * run.intensity[1] + b2 * run.intensity[2];
      double albedo[3] = {run.colour[0], run.colour[1], run.colour[2]};
      if (run.textured) {
        texture.sample(b0 * run.u[0] + b1 * run.u[1] + b2 * run.u[2],
                       b0 * run.v[0] + b1 * run.v[1] + b2 * run.v[2], albedo);
      }
      uint8_t* pixel = image_row + 3 * px;
      for (int c = 0; c < 3; ++c)
        pixel[c] = static_cast<uint8_t>(std::clamp(albedo[c] * intensity, 0.0, 255.0) + 0.5);
      mask_row[px] = run.mask;
      depth_row[px] = static_cast<float>(z);
      label_row[px] = run.label;
    }
  }
}

}  // namespace embody
