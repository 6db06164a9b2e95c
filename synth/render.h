// The synthetic camera: a deterministic CPU z-buffer rasteriser that draws meshes (a body,
// its garments, ...) through a PinholeCamera over a background image, giving the colour
// image, the person mask, the depth map and which layer is visible at each pixel.
//
// Conventions (core/camera.h): metres; camera x right, y down, z forward; pixel (0,0) is
// the centre of the top-left pixel, so a pixel is covered when its centre is inside a
// projected triangle (top-left fill rule on ties: meshes sharing edges neither crack nor
// draw a pixel twice). Triangles are clipped at z = near_plane_m, never culled by their
// winding: meshes are not always closed, so back faces are drawn and, when two_sided, lit
// with the flipped normal. Colours are BGR, 0..255. Equal inputs give bit-identical outputs
// (same build: nothing depends on timing, threads or the order of memory).
//
// Two passes: every triangle is rasterised (exact edge functions on corners snapped to 1/256
// pixel) into a z-buffer that keeps only which triangle is nearest at each pixel; then each
// covered pixel is shaded once, from perspective-correct barycentrics (uvs, light, depth),
// so hidden surfaces cost nothing to shade. Lambert lighting: smooth shading evaluates it at
// the vertices and interpolates it (Gouraud), flat shading once per face.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "core/camera.h"
#include "core/mesh.h"

namespace embody {

enum class Shading {
  kFlat,    // one normal per face
  kSmooth,  // vertex normals (area-weighted face normals), lit at the vertices, interpolated
};

struct RenderOptions {
  // Direction the light travels, camera frame, any length > 0 (normalised when used). The
  // default comes from over the camera's upper left, like a ceiling light behind it.
  Eigen::Vector3d light_dir_in_cam{0.3, 0.5, 1.0};
  // Lambert: intensity = ambient + diffuse * max(0, n . -light), times the albedo; n is the
  // face normal (flat) or the vertex normal, the intensity then interpolated (smooth).
  double ambient = 0.35;
  double diffuse = 0.65;
  Shading shading = Shading::kSmooth;
  bool two_sided = true;       // light back faces with the flipped normal
  double near_plane_m = 0.01;  // camera z below which geometry is clipped away
  // Zero-mean Gaussian sensor noise of this s.d. in 8-bit levels (at most 255), added to
  // every channel of every pixel, background too. It is drawn already rounded to whole
  // levels, from a generator of our own (splitmix64) seeded by noise_seed, not from
  // std::normal_distribution, whose numbers differ between standard libraries.
  double noise_sigma = 0.0;
  uint64_t noise_seed = 0;

  // Throws embody::Error naming the first field out of range.
  void Check() const;
};

// One mesh to draw. The pointers are borrowed: they must outlive the render() call.
struct RenderLayer {
  const Vertices* vertices = nullptr;    // #V x 3, world frame, metres
  const Triangles* triangles = nullptr;  // #F x 3 indices into vertices
  // Optional texture coordinates, one row per triangle corner: row 3 * f + k is corner k of
  // face f, #F*3 x 2, (u right, v up) in [0, 1] as in OBJ and three.js: v = 1 is the top row
  // of the texture image. Needed with a texture, ignored without one.
  const Eigen::MatrixX2f* corner_uvs = nullptr;
  // Optional albedo, CV_8UC3 BGR, sampled bilinearly at the uvs, clamped at its edges.
  const cv::Mat* texture = nullptr;
  Eigen::Vector3d colour_bgr{180.0, 190.0, 220.0};  // albedo without a texture, 0..255
  bool in_mask = true;                              // counts as "person" in RenderOutput::mask
};

struct RenderStats {
  int64_t triangles_rasterised = 0;  // after clipping (a clipped face may give several)
  // Pixels found inside a triangle, before the depth test: a closed surface seen from
  // outside covers its pixels about twice (front and back); a shared edge adds nothing.
  int64_t fragments = 0;
};

struct RenderOutput {
  cv::Mat image;   // CV_8UC3 BGR, the camera's size
  cv::Mat mask;    // CV_8UC1, 255 where an in_mask layer is visible, else 0
  cv::Mat depth;   // CV_32FC1, metres along the camera z of the visible surface, 0 where empty
  cv::Mat labels;  // CV_8UC1, 1 + index of the visible layer, 0 where empty
  RenderStats stats;
};

class Renderer {
 public:
  // Draws `layers` (at most 255; the nearest surface wins, the first-drawn on exact ties)
  // through `camera` over `background` (CV_8UC3, resized bilinearly to the camera size if it
  // differs; empty = mid grey). out's matrices are reused across calls (no reallocation once
  // sized), as are the renderer's own scratch buffers. Throws embody::Error for bad input:
  // a null or out-of-range mesh, uvs of the wrong size, a texture that is not CV_8UC3, a
  // background of another type, bad options or a camera whose K's last row is not 0 0 1.
  void render(const PinholeCamera& camera, std::span<const RenderLayer> layers,
              const cv::Mat& background, const RenderOptions& options, RenderOutput& out);

 private:
  // One projected, clipped triangle, kept for the shading pass: the planes over the image
  // of 1/z and of two of the face's barycentrics divided by z (perspective-correct).
  struct RasterTriangle {
    double origin_x, origin_y;  // pixel the planes are relative to
    double inv_z[3];            // value = [0] * (x - origin_x) + [1] * (y - origin_y) + [2]
    double bary0_over_z[3];
    double bary1_over_z[3];
    int32_t layer;
    int32_t face;
    bool back_facing;  // the face's outward normal points away from the camera
  };
  // A projected corner: fixed-point pixel position and 1/z.
  struct ScreenVertex {
    int64_t x, y;  // pixels * 2^8
    double inv_z;  // 1 / metres
  };
  // Per layer, camera frame.
  struct LayerScratch {
    std::vector<Eigen::Vector3d> points;          // camera frame, metres
    std::vector<Eigen::Vector3d> projected;       // K * point: pixel * z, z
    std::vector<ScreenVertex> screen;             // valid where outcodes is 0
    std::vector<uint8_t> outcodes;                // clip planes each vertex is outside of
    std::vector<Eigen::Vector3d> face_normals;    // unit, outward (0 for a degenerate face)
    std::vector<Eigen::Vector3d> vertex_normals;  // area-weighted sums, smooth shading only
    // max(0, cos) between the vertex normal and the light, for the front and the back side.
    std::vector<std::array<double, 2>> vertex_lambert;
  };
  struct ClipVertex;

  static ScreenVertex toScreen(const Eigen::Vector3d& projected);
  void rasteriseLayer(const PinholeCamera& camera, const RenderLayer& layer, int layer_index,
                      const RenderOptions& options);
  // Steps of rasteriseLayer: the layer's vertices into the camera, and smooth shading's
  // per-vertex Lambert terms from the summed normals.
  void projectVertices(const PinholeCamera& camera, const Vertices& vertices, double near_plane_m,
                       LayerScratch& scratch) const;
  static void setVertexLambert(const RenderOptions& options, LayerScratch& scratch);
  // `barys`: the corners' barycentric coordinates in the face, or null when the corners
  // are the face's own.
  void rasteriseTriangle(const ScreenVertex* corners, const Eigen::Vector3d* barys, int layer_index,
                         int face, bool back_facing);
  void shade(std::span<const RenderLayer> layers, const RenderOptions& options,
             RenderOutput& out) const;
  void buildNoiseTable(double sigma);
  void addNoise(cv::Mat& image, double sigma, uint64_t seed);

  int width_ = 0, height_ = 0;
  RenderStats stats_;
  std::vector<LayerScratch> layer_scratch_;
  std::vector<RasterTriangle> raster_triangles_;
  std::vector<float> inv_z_buffer_;       // 1/z of the nearest surface so far, 0 = nothing
  std::vector<int32_t> triangle_buffer_;  // index into raster_triangles_, -1 = nothing
  cv::Mat resized_background_;
  // Sensor noise in whole levels -noise_reach_..noise_reach_, drawn by an alias table
  // (built for noise_sigma_): column c is kept with probability noise_threshold_[c] / 2^32,
  // else replaced by noise_alias_[c].
  double noise_sigma_ = 0.0;
  int noise_reach_ = 0;
  std::vector<uint64_t> noise_threshold_;
  std::vector<int> noise_alias_;
};

}  // namespace embody
