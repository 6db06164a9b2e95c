// Model code on MakeHuman's body through its tracking topology (synth/makehuman_tracking.h):
// the topology's quality on shaped and posed bodies (model/topology.h), landmarks and
// measurements at tracking resolution (model/biometrics.h), the Poisson round trip
// (model/poisson.h) and the per-triangle decomposition (model/triangle_frames.h). These
// are integration tests (model + body + synth), so they live here rather than in
// tests/model, whose binary links the model only. The topology is built once per program.
#include "synth/makehuman_tracking.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "body/body.h"
#include "body/measure.h"
#include "core/error.h"
#include "model/biometrics.h"
#include "model/mesh_quality.h"
#include "model/pca.h"
#include "model/poisson.h"
#include "model/topology.h"
#include "model/triangle_frames.h"
#include "tests/support/errors.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

using Maps = std::vector<Eigen::Matrix3d>;

// The MakeHuman body's tracking topology, built once per program (a few seconds).
// Call only after EMBODY_REQUIRE_MAKEHUMAN().
const TrackingTopology& bodyTopology() {
  static const TrackingTopology topology = buildBodyTrackingTopology(testing::makehuman());
  return topology;
}

Vertices centred(const Vertices& v) { return v.rowwise() - v.colwise().mean(); }

double euler(const MeshQuality& q) { return q.vertex_count - q.edge_count + q.triangle_count; }

// Fraction of triangles with an angle below `degrees`.
double fractionBelow(const Vertices& v, const Triangles& t, double degrees) {
  int n = 0;
  for (int i = 0; i < t.rows(); ++i) {
    n += triangleMinAngleDeg(v.row(t(i, 0)), v.row(t(i, 1)), v.row(t(i, 2))) < degrees;
  }
  return static_cast<double>(n) / t.rows();
}

// --- The MakeHuman body.

class BodyTopologyTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!testing::haveMakehuman()) return;
    data_ = &testing::makehuman();
    body_ = data_->mesh.vertices.topRows(data_->mesh.body_vertex_count);
    base_ = std::make_unique<TrackingTopology>(
        buildTrackingTopology(body_, data_->mesh.body_triangles));
    body_topology_ = &bodyTopology();
  }
  static void TearDownTestSuite() {
    data_ = nullptr;
    base_.reset();
  }

  static ShapedBody shape(double gender, double height, double weight, double muscle = 0.5,
                          double age = 0.5) {
    ShapeParameters p;
    p.macro.gender = gender;
    p.macro.height = height;
    p.macro.weight = weight;
    p.macro.muscle = muscle;
    p.macro.age = age;
    return shapeBody(*data_, p);
  }

  static void expectTopologyOf(const TrackingTopology& topology, const std::string& name) {
    const Triangles& full_t = data_->mesh.body_triangles;
    const MeshQuality full = measureMeshQuality(body_, full_t);
    const Vertices v = topology.select(body_);
    const MeshQuality q = measureMeshQuality(v, topology.triangles);
    EXPECT_EQ(q.vertex_count, topology.vertexCount()) << name;
    EXPECT_EQ(q.non_manifold_edges, 0) << name;
    EXPECT_EQ(q.non_manifold_vertices, 0) << name;
    EXPECT_TRUE(q.consistently_oriented) << name;
    EXPECT_EQ(q.connected_components, 1) << name;
    EXPECT_EQ(q.connected_components, full.connected_components) << name;
    EXPECT_EQ(q.boundary_loops, full.boundary_loops) << name;
    EXPECT_EQ(euler(q), euler(full)) << name;

    // Outward like the body: positive volume close to the body's, and vertex normals
    // agreeing with the full mesh's at the same vertices.
    const double volume = enclosedVolume(v, topology.triangles);
    const double full_volume = enclosedVolume(body_, full_t);
    EXPECT_GT(volume, 0) << name;
    EXPECT_NEAR(volume, full_volume, 0.02 * full_volume) << name;
    const Vertices normals = vertexNormals(v, topology.triangles);
    const Vertices full_normals = vertexNormals(body_, full_t);
    int agree = 0, close = 0;
    for (int i = 0; i < v.rows(); ++i) {
      const double dot = normals.row(i).dot(full_normals.row(topology.full_vertex[i]));
      agree += dot > 0;
      close += dot > std::cos(45 * M_PI / 180);
    }
    EXPECT_GE(agree, 0.998 * v.rows()) << name;
    EXPECT_GE(close, 0.98 * v.rows()) << name;
  }

  static inline const MakehumanData* data_ = nullptr;
  static inline Vertices body_;
  static inline std::unique_ptr<const TrackingTopology> base_;
  static inline const TrackingTopology* body_topology_ = nullptr;
};

TEST_F(BodyTopologyTest, VertexCountAndSubset) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const TrackingTopologyOptions defaults;
  for (const TrackingTopology* topology : {base_.get(), body_topology_}) {
    EXPECT_NEAR(topology->vertexCount(), defaults.target_vertices, 0.05 * defaults.target_vertices);
    EXPECT_EQ(topology->full_vertex_count, data_->mesh.body_vertex_count);
    ASSERT_FALSE(topology->full_vertex.empty());
    EXPECT_GE(topology->full_vertex.front(), 0);
    EXPECT_LT(topology->full_vertex.back(), data_->mesh.body_vertex_count);
    EXPECT_TRUE(std::is_sorted(topology->full_vertex.begin(), topology->full_vertex.end()));
    EXPECT_EQ(std::adjacent_find(topology->full_vertex.begin(), topology->full_vertex.end()),
              topology->full_vertex.end());
    EXPECT_EQ(topology->triangles.minCoeff(), 0);
    EXPECT_EQ(topology->triangles.maxCoeff(), topology->vertexCount() - 1);

    // Selecting from the body or from the whole mesh with helpers gives the same rows.
    const Vertices from_body = topology->select(body_);
    const Vertices from_whole = topology->select(data_->mesh.vertices);
    EXPECT_EQ(from_body, from_whole);
    for (int i = 0; i < topology->vertexCount(); ++i) {
      ASSERT_EQ(from_body.row(i), body_.row(topology->full_vertex[i]));
    }
  }
  std::cout << "tracking vertices: " << base_->vertexCount() << " (base), "
            << body_topology_->vertexCount() << " (with examples); triangles "
            << base_->triangles.rows() << ", " << body_topology_->triangles.rows() << "\n";
}

TEST_F(BodyTopologyTest, ManifoldOrientedLikeTheBody) {
  EMBODY_REQUIRE_MAKEHUMAN();
  expectTopologyOf(*base_, "base");
  expectTopologyOf(*body_topology_, "with examples");
}

TEST_F(BodyTopologyTest, QualityOnTheRestBody) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const TrackingTopologyOptions o;
  for (const TrackingTopology* topology : {base_.get(), body_topology_}) {
    const MeshQuality q = measureMeshQuality(topology->select(body_), topology->triangles);
    EXPECT_EQ(q.degenerate_triangles, 0);
    EXPECT_GE(q.min_angle_deg, o.min_angle_deg);
    EXPECT_LE(q.max_aspect_ratio, o.max_aspect);
    std::cout << "rest body: min angle " << q.min_angle_deg << " deg, max aspect "
              << q.max_aspect_ratio << ", areas " << q.min_area_m2 * 1e6 << " .. "
              << q.max_area_m2 * 1e6 << " mm^2\n";
  }
  const MeshQuality full = measureMeshQuality(body_, data_->mesh.body_triangles);
  std::cout << "full body: min angle " << full.min_angle_deg << " deg, max aspect "
            << full.max_aspect_ratio << ", areas " << full.min_area_m2 * 1e6 << " .. "
            << full.max_area_m2 * 1e6 << " mm^2\n";
}

TEST_F(BodyTopologyTest, QualityOnShapedAndPosedBodies) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const TrackingTopologyOptions o;
  const TrackingTopology& topology = *body_topology_;
  const Triangles& full_t = data_->mesh.body_triangles;
  const int rows = data_->mesh.body_vertex_count;
  const auto report = [&](const std::string& name, const Vertices& full) {
    const Vertices v = topology.select(full);
    const MeshQuality q = measureMeshQuality(v, topology.triangles);
    const MeshQuality fq = measureMeshQuality(full.topRows(rows), full_t);
    std::cout << name << ": tracking min angle " << q.min_angle_deg << " max aspect "
              << q.max_aspect_ratio << " below 10 deg "
              << 100 * fractionBelow(v, topology.triangles, 10) << " %; full min angle "
              << fq.min_angle_deg << " below 10 deg "
              << 100 * fractionBelow(full.topRows(rows), full_t, 10) << " %\n";
    return q;
  };

  // The examples the topology was built with: a tall thin man and a short heavy woman,
  // at rest, running, sitting, kneeling, fighting: the example bounds hold exactly.
  const ShapedBody tall = shape(1, 0.65, 0.15), heavy = shape(0, 0.3, 0.9);
  const auto height = [&](const ShapedBody& b) {
    const auto y = b.rest_vertices.topRows(rows).col(1);
    return y.maxCoeff() - y.minCoeff();
  };
  const double tall_m = height(tall), heavy_m = height(heavy);
  EXPECT_GT(tall_m, 1.9);
  EXPECT_LT(heavy_m, 1.5);
  std::cout << "examples: a " << tall_m << " m man, a " << heavy_m << " m woman\n";
  for (const auto& [name, body] :
       {std::pair{"tall thin man", &tall}, std::pair{"short heavy woman", &heavy}}) {
    for (const char* pose : {"", "run01", "sit01", "genuflect01", "fight01"}) {
      const Vertices full =
          *pose ? poseBody(*data_, *body, data_->pose(pose)) : body->rest_vertices;
      const MeshQuality q = report(std::string(name) + " " + pose, full);
      EXPECT_EQ(q.degenerate_triangles, 0) << name << pose;
      EXPECT_GE(q.min_angle_deg, o.example_min_angle_deg) << name << pose;
      EXPECT_LE(q.max_aspect_ratio, o.example_max_aspect) << name << pose;
    }
  }

  // Shapes and poses it never saw. Rest shapes stay well-shaped; skinning crushes a few
  // triangles in some poses (as it does the full mesh's), never to degenerate ones, and
  // fewer tracking triangles than full ones go below 10 degrees (about a third as many).
  const ShapedBody man = shape(1, 0.5, 0.5), woman = shape(0, 0.5, 0.5),
                   strong = shape(1, 0.5, 0.8, 0.9), old = shape(0, 0.4, 0.3, 0.5, 0.9);
  for (const auto& [name, body] :
       {std::pair{"man", &man}, std::pair{"woman", &woman}, std::pair{"strong man", &strong},
        std::pair{"old woman", &old}}) {
    const MeshQuality q = report(name, body->rest_vertices);
    EXPECT_EQ(q.degenerate_triangles, 0) << name;
    EXPECT_GE(q.min_angle_deg, 3) << name;
    EXPECT_LE(q.max_aspect_ratio, 20) << name;
    EXPECT_LE(fractionBelow(topology.select(body->rest_vertices), topology.triangles, 10), 0.005)
        << name;
    for (const char* pose : {"tpose", "standing02", "akimbo01", "gym01", "prostrate01"}) {
      const Vertices full = poseBody(*data_, *body, data_->pose(pose));
      const Vertices v = topology.select(full);
      const MeshQuality posed = report(std::string(name) + " " + pose, full);
      EXPECT_EQ(posed.degenerate_triangles, 0) << name << pose;
      EXPECT_GE(posed.min_angle_deg, 0.2) << name << pose;
      EXPECT_GT(posed.min_area_m2, 0.1e-6) << name << pose;
      const double below = fractionBelow(v, topology.triangles, 10);
      EXPECT_LE(below, 0.015) << name << pose;
      EXPECT_LT(below, 0.75 * fractionBelow(full.topRows(rows), full_t, 10)) << name << pose;
    }
  }
}

TEST_F(BodyTopologyTest, ApproximatesTheFullBody) {
  EMBODY_REQUIRE_MAKEHUMAN();
  for (const auto& [name, topology] :
       {std::pair{"base", base_.get()}, std::pair{"with examples", body_topology_}}) {
    const Vertices v = topology->select(body_);
    const std::vector<double> d = distanceToSurface(body_, v, topology->triangles);
    std::vector<double> sorted = d;
    std::sort(sorted.begin(), sorted.end());
    const double mean = std::accumulate(d.begin(), d.end(), 0.0) / d.size();
    const double p99 = sorted[sorted.size() * 99 / 100], max = sorted.back();
    std::cout << name << ": distance of full-body vertices to the tracking surface: mean "
              << mean * 1e3 << " mm, 99th percentile " << p99 * 1e3 << " mm, max " << max * 1e3
              << " mm\n";
    EXPECT_LT(mean, 0.0015) << name;
    EXPECT_LT(p99, 0.006) << name;
    EXPECT_LT(max, 0.015) << name;
    // The grid search agrees with brute force on a sample.
    for (int i = 0; i < body_.rows(); i += 997) {
      double brute = std::numeric_limits<double>::infinity();
      for (int t = 0; t < topology->triangles.rows(); ++t) {
        brute = std::min(
            brute, pointTriangleDistanceSquared(body_.row(i), v.row(topology->triangles(t, 0)),
                                                v.row(topology->triangles(t, 1)),
                                                v.row(topology->triangles(t, 2))));
      }
      EXPECT_NEAR(d[i], std::sqrt(brute), 1e-12) << i;
    }
  }
}

TEST_F(BodyTopologyTest, Deterministic) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EXPECT_EQ(buildTrackingTopology(body_, data_->mesh.body_triangles), *base_);
}

TEST_F(BodyTopologyTest, VertexCountIsAnOption) {
  EMBODY_REQUIRE_MAKEHUMAN();
  TrackingTopologyOptions options;
  options.target_vertices = 6500;  // the resolution of Hasler et al.'s mesh
  const TrackingTopology topology =
      buildTrackingTopology(body_, data_->mesh.body_triangles, options);
  EXPECT_NEAR(topology.vertexCount(), 6500, 0.05 * 6500);
  const MeshQuality q = measureMeshQuality(topology.select(body_), topology.triangles);
  EXPECT_GE(q.min_angle_deg, options.min_angle_deg);
  EXPECT_LE(q.max_aspect_ratio, options.max_aspect);
  EXPECT_EQ(q.connected_components, 1);
  EXPECT_TRUE(q.consistently_oriented);
  EXPECT_EQ(q.non_manifold_edges + q.non_manifold_vertices, 0);
}

TEST_F(BodyTopologyTest, SerialisesTheBodyTopology) {
  EMBODY_REQUIRE_MAKEHUMAN();
  std::stringstream stream;
  writeTopology(stream, *body_topology_);
  EXPECT_EQ(stream.str().size(), 8 + 16 + 4 * body_topology_->full_vertex.size() +
                                     12 * body_topology_->triangles.rows());
  EXPECT_EQ(readTopology(stream, "body.model"), *body_topology_);
  std::istringstream truncated(stream.str().substr(0, stream.str().size() - 5));
  EXPECT_ERROR_HAS(readTopology(truncated, "body.model"), "body.model: truncated");
}
// ---- MakeHuman bodies -----------------------------------------------------------------

class BiometricsBodyTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (testing::haveMakehuman() && !topology_) {
      topology_ = &bodyTopology();
      landmarks_ = trackingLandmarks(data(), topology_->full_vertex);
    }
  }
  static const MakehumanData& data() { return testing::makehuman(); }
  static const TrackingTopology& topology() { return *topology_; }

  struct Body {
    std::string name;
    ShapedBody shaped;
    Vertices tracking;  // the tracking-resolution rest mesh
  };
  static Body body(const std::string& name, const ShapeParameters& shape) {
    Body b{name, shapeBody(data(), shape), {}};
    b.tracking = topology().select(b.shaped.rest_vertices);
    return b;
  }
  static ShapeParameters macro(double gender, double weight, double height = 0.5,
                               double muscle = 0.5, double breast = 0.5) {
    ShapeParameters s;
    s.macro.gender = gender;
    s.macro.weight = weight;
    s.macro.height = height;
    s.macro.muscle = muscle;
    s.macro.breast_size = breast;
    return s;
  }
  static BodyMeasurements full(const Body& b) {
    return measureBody(b.shaped.rest_vertices.topRows(data().mesh.body_vertex_count),
                       data().mesh.body_triangles, data().skeleton, b.shaped.joint_rest);
  }
  static BodyMeasurements tracking(const Body& b) {
    return measureTrackingBody(b.tracking, topology().triangles, landmarks_);
  }

  static const TrackingTopology* topology_;
  static TrackingLandmarks landmarks_;
};
const TrackingTopology* BiometricsBodyTest::topology_ = nullptr;
TrackingLandmarks BiometricsBodyTest::landmarks_;

TEST_F(BiometricsBodyTest, LandmarksAreNearTheFullBodyOnes) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const Vertices& base = data().mesh.vertices;
  const auto at = [&](int tracking_vertex) -> Eigen::RowVector3d {
    return base.row(topology().full_vertex[tracking_vertex]);
  };
  EXPECT_LT((at(landmarks_.nipple_left) - base.row(kNippleVertexLeft)).norm(), 0.015);
  EXPECT_LT((at(landmarks_.nipple_right) - base.row(kNippleVertexRight)).norm(), 0.015);
  EXPECT_LT((at(landmarks_.navel) - base.row(kNavelVertex)).norm(), 0.015);
  EXPECT_LT(std::abs(at(landmarks_.crotch).x()), 0.01) << "on the midline";
  EXPECT_LT(at(landmarks_.crotch).y(), at(landmarks_.navel).y() - 0.15);
  EXPECT_GT(at(landmarks_.hand_left).x(), 0.4);
  EXPECT_LT(at(landmarks_.hand_right).x(), -0.4);
  EXPECT_GT(at(landmarks_.foot_left).x(), 0.05);
  EXPECT_LT(at(landmarks_.foot_right).x(), -0.05);
  for (const int foot : {landmarks_.foot_left, landmarks_.foot_right}) {
    EXPECT_LT(at(foot).y(), base.topRows(data().mesh.body_vertex_count).col(1).minCoeff() + 0.01);
  }

  // JSON round trip and its errors.
  const nlohmann::json j = landmarks_.toJson();
  EXPECT_EQ(j.at("navel"), landmarks_.navel);
  EXPECT_EQ(TrackingLandmarks::fromJson(nlohmann::json::parse(j.dump())), landmarks_);
  nlohmann::json missing = j;
  missing.erase("foot_right");
  EXPECT_ERROR_HAS(TrackingLandmarks::fromJson(missing), "foot_right");
  nlohmann::json negative = j;
  negative["crotch"] = -3;
  EXPECT_ERROR_HAS(TrackingLandmarks::fromJson(negative), "'crotch' is -3");
  nlohmann::json text = j;
  text["hand_left"] = "12";
  EXPECT_ERROR_HAS(TrackingLandmarks::fromJson(text), "'hand_left'");
  nlohmann::json fraction = j;
  fraction["navel"] = 2.5;
  EXPECT_ERROR_HAS(TrackingLandmarks::fromJson(fraction), "'navel' is 2.5");

  EXPECT_ERROR_HAS(trackingLandmarks(data(), {}), "no tracking vertices");
  EXPECT_ERROR_HAS(trackingLandmarks(data(), {0, 13380}), "outside the body's 13380");
}

// The tracking mesh against the full body: decimation is the only difference.
TEST_F(BiometricsBodyTest, TrackingMeasurementsMatchTheFullBody) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const std::vector<Body> bodies = {
      body("default", ShapeParameters()),           body("heavy", macro(0.5, 1)),
      body("tall female", macro(0, 0.5, 1)),        body("small", macro(0.3, 0.2, 0)),
      body("heavy female", macro(0, 1, 0.5, 0, 1)),  // hands beside the buttocks
  };
  std::printf("%-13s %8s %8s %9s %9s %9s %9s\n", "body", "height", "weight", "weight", "chest",
              "waist", "hip");
  std::printf("%-13s %8s %8s %9s %9s %9s %9s\n", "", "mm", "kg", "%", "mm", "mm", "mm");
  for (const Body& b : bodies) {
    SCOPED_TRACE(b.name);
    const BodyMeasurements f = full(b), t = tracking(b);
    std::printf("%-13s %+8.2f %+8.3f %+9.2f %+9.2f %+9.2f %+9.2f\n", b.name.c_str(),
                1000 * (t.height_m - f.height_m), t.weight_kg - f.weight_kg,
                100 * (t.weight_kg - f.weight_kg) / f.weight_kg,
                1000 * (t.chest_girth_m - f.chest_girth_m),
                1000 * (t.waist_girth_m - f.waist_girth_m), 1000 * (t.hip_girth_m - f.hip_girth_m));
    EXPECT_NEAR(t.height_m, f.height_m, 0.005);
    // The tracking surface's vertices lie on the full one, and between them its flat
    // triangles cut chords across a body that is mostly convex: its volume is smaller,
    // by 1.2-2.0 % over 60 random adult shapes (0.3-2.6 kg), 2.14 % at most over the 64
    // corners of the gender/weight/height/muscle/breast/age box. A systematic bias of
    // the decimation; the bound leaves a margin on both sides.
    EXPECT_LT(t.weight_kg, f.weight_kg);
    EXPECT_GT(t.weight_kg, 0.975 * f.weight_kg);
    EXPECT_NEAR(t.weight_kg, kBodyDensityKgPerM3 * t.volume_m3, 1e-9);
    EXPECT_NEAR(t.chest_girth_m, f.chest_girth_m, 0.015);
    EXPECT_NEAR(t.waist_girth_m, f.waist_girth_m, 0.015);
    EXPECT_NEAR(t.hip_girth_m, f.hip_girth_m, 0.015);
    EXPECT_NEAR(t.chest_level_y_m, f.chest_level_y_m, 0.005);
    EXPECT_NEAR(t.waist_level_y_m, f.waist_level_y_m, 0.005);
    EXPECT_NEAR(t.hip_level_y_m, f.hip_level_y_m, 0.02);
  }
  // The heavy woman's finger tips reach the buttocks' level: the hip girth leaves them out.
  const Body& hf = bodies.back();
  const BodyMeasurements t = tracking(hf);
  const auto loops = horizontalSection(hf.tracking, topology().triangles, t.hip_level_y_m);
  ASSERT_GT(loops.size(), 1u);
  std::vector<Eigen::Vector2d> all;
  for (const auto& loop : loops) all.insert(all.end(), loop.begin(), loop.end());
  EXPECT_GT(convexHullPerimeter(all), 1.2 * t.hip_girth_m);
}

TEST_F(BiometricsBodyTest, ChestPlaneMovesBelowTheArmpits) {
  EMBODY_REQUIRE_MAKEHUMAN();
  int shoulder = -1;
  for (size_t n = 0; n < data().skeleton.nodes.size(); ++n) {
    if (data().skeleton.nodes[n].name == "upperarm01.L____head") shoulder = static_cast<int>(n);
  }
  ASSERT_GE(shoulder, 0);
  for (const Body& b : {body("male", macro(1, 0.5)), body("female", macro(0, 1))}) {
    SCOPED_TRACE(b.name);
    const BodyMeasurements normal = tracking(b);
    // Nipples moved up to the shoulder joints: a plane there runs through the arms.
    Body moved = b;
    const double shoulder_y = b.shaped.joint_rest(shoulder, 1);
    moved.tracking(landmarks_.nipple_left, 1) = moved.tracking(landmarks_.nipple_right, 1) =
        shoulder_y;
    const BodyMeasurements m = tracking(moved);
    EXPECT_LT(m.chest_level_y_m, shoulder_y - 0.03);
    EXPECT_GT(m.chest_level_y_m, normal.chest_level_y_m);
    EXPECT_GE(horizontalSection(moved.tracking, topology().triangles, m.chest_level_y_m).size(), 3u)
        << "torso and two arms";
    EXPECT_NEAR(m.chest_girth_m, normal.chest_girth_m, 0.1 * normal.chest_girth_m);
  }
}

TEST_F(BiometricsBodyTest, BadInputThrows) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const Body b = body("default", ShapeParameters());
  const Triangles& f = topology().triangles;
  const int n = topology().vertexCount();
  EXPECT_ERROR_HAS(measureTrackingBody(Vertices(0, 3), f, landmarks_), "empty mesh");
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, Triangles(0, 3), landmarks_), "empty mesh");
  Triangles bad = f;
  bad(10, 2) = n;
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, bad, landmarks_),
                   "triangle 10 uses vertex " + std::to_string(n));
  TrackingLandmarks out = landmarks_;
  out.foot_left = n;
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, f, out),
                   "landmark foot_left = " + std::to_string(n) + " is outside the " +
                       std::to_string(n) + " vertices");
  out = landmarks_;
  out.nipple_left = -1;
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, f, out), "landmark nipple_left = -1");
  // Landmarks of another mesh: the order of the planes is wrong.
  out = landmarks_;
  std::swap(out.navel, out.crotch);
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, f, out), "do not fit this mesh");
  Vertices nan = b.tracking;
  nan(7, 0) = NAN;
  EXPECT_ERROR_HAS(measureTrackingBody(nan, f, landmarks_), "vertex 7 is not finite");
  // A hole is capped (a triangle of the back, far from every section); a flipped
  // triangle leaves the mesh unclosable.
  const double volume = tracking(b).volume_m3;
  int back = 0;
  for (int t = 0; t < f.rows(); ++t) {
    if (b.tracking(f(t, 0), 2) < b.tracking(f(back, 0), 2)) back = t;
  }
  Triangles open(f.rows() - 1, 3);
  open << f.topRows(back), f.bottomRows(f.rows() - back - 1);
  const BodyMeasurements capped = measureTrackingBody(b.tracking, open, landmarks_);
  EXPECT_NEAR(capped.volume_m3, volume, 1e-4 * volume);
  EXPECT_NEAR(capped.hip_girth_m, tracking(b).hip_girth_m, 0.002) << "sections through the cap";
  Triangles flipped = f;
  std::swap(flipped(5, 0), flipped(5, 1));
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, flipped, landmarks_), "not closed");
}

// The seed's route end to end, without the bilinear model: a linear shape descriptor (PCA
// coefficients of the tracking rest vertices) regressed on measureBody's truth.
TEST_F(BiometricsBodyTest, RegressorPredictsHeldOutBodies) {
  EMBODY_REQUIRE_MAKEHUMAN();
  constexpr int kTrain = 40, kTest = 20, kComponents = 10;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  Eigen::MatrixXd V(kTrain + kTest, 3 * topology().vertexCount());
  std::vector<BodyMeasurements> truth;
  for (int i = 0; i < kTrain + kTest; ++i) {
    ShapeParameters s;  // adults of every build
    s.macro.gender = u(rng);
    s.macro.age = 0.5 + 0.3 * u(rng);
    s.macro.muscle = 0.2 + 0.6 * u(rng);
    s.macro.weight = 0.1 + 0.8 * u(rng);
    s.macro.height = 0.2 + 0.6 * u(rng);
    s.macro.proportions = 0.3 + 0.4 * u(rng);
    s.macro.breast_size = 0.2 + 0.6 * u(rng);
    const Body b = body("random", s);
    V.row(i) = Eigen::Map<const Eigen::RowVectorXd>(b.tracking.data(), b.tracking.size());
    truth.push_back(full(b));
  }
  const Eigen::RowVectorXd mean = V.topRows(kTrain).colwise().mean();
  const Eigen::MatrixXd centred = V.rowwise() - mean;
  PcaOptions options;
  options.components = kComponents;
  const PcaResult pca = principalComponents(Eigen::MatrixXd(centred.topRows(kTrain)), options);
  ASSERT_EQ(pca.components(), kComponents);
  const Eigen::MatrixXd X = centred * pca.basis;
  const MeasurementRegressor r =
      MeasurementRegressor::fit(X.topRows(kTrain), {truth.begin(), truth.begin() + kTrain});

  double height_mae = 0, weight_mae = 0, girth_mae = 0, height_spread = 0, weight_spread = 0;
  double mean_height = 0, mean_weight = 0;
  for (int i = kTrain; i < kTrain + kTest; ++i) {
    mean_height += truth[i].height_m / kTest;
    mean_weight += truth[i].weight_kg / kTest;
  }
  for (int i = kTrain; i < kTrain + kTest; ++i) {
    const BodyMeasurements p = r.predict(X.row(i).transpose());
    height_mae += std::abs(p.height_m - truth[i].height_m) / kTest;
    weight_mae += std::abs(p.weight_kg - truth[i].weight_kg) / kTest;
    girth_mae += (std::abs(p.chest_girth_m - truth[i].chest_girth_m) +
                  std::abs(p.waist_girth_m - truth[i].waist_girth_m) +
                  std::abs(p.hip_girth_m - truth[i].hip_girth_m)) /
                 (3 * kTest);
    height_spread += std::abs(truth[i].height_m - mean_height) / kTest;
    weight_spread += std::abs(truth[i].weight_kg - mean_weight) / kTest;
  }
  std::printf(
      "held-out MAE (%d training bodies, %d PCA coefficients): height %.2f mm "
      "(spread %.0f mm), weight %.2f kg (spread %.1f kg), girths %.1f mm\n",
      kTrain, kComponents, 1000 * height_mae, 1000 * height_spread, weight_mae, weight_spread,
      1000 * girth_mae);
  // Measured 0.5 mm, 1.5 kg and 4.8 mm. Height is nearly linear in the vertices (crown
  // minus sole); volume is cubic in them, which a linear map of 40 bodies only follows
  // to ~2 % of the weight.
  EXPECT_LT(height_mae, 0.002);
  EXPECT_LT(weight_mae, 3.0);
  EXPECT_LT(weight_mae, 0.3 * weight_spread);
  EXPECT_LT(girth_mae, 0.01);
}
// --- The MakeHuman body: the round trip mesh -> (R, D) -> maps -> mesh.

class PoissonMakehuman : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!testing::haveMakehuman()) return;
    data_ = &testing::makehuman();
    topology_ = &bodyTopology();
    body_ = data_->mesh.vertices.topRows(data_->mesh.body_vertex_count);
    ShapeParameters shape;
    shape.macro.gender = 0.2;
    shape.macro.weight = 0.75;
    shape.macro.height = 0.65;
    shape.macro.muscle = 0.6;
    const ShapedBody shaped = shapeBody(*data_, shape);
    posed_ = poseBody(*data_, shaped, data_->pose("run01")).topRows(data_->mesh.body_vertex_count);
  }
  static void TearDownTestSuite() {
    data_ = nullptr;
    topology_ = nullptr;
  }

  // Mean and max vertex distance (mm) of the round trip, translation removed.
  static void roundTrip(const Vertices& tmpl, const Triangles& triangles, const Vertices& target,
                        const std::string& name) {
    const TriangleTemplate t(tmpl, triangles);
    const PoissonRebuild poisson(t);
    Maps A;
    triangleMaps(t, target, A);
    TriangleParameters rot, def;
    decompose(A, rot, def);
    composeMaps(rot, def, A);
    Vertices out;
    poisson.solve(A, out);
    const Eigen::VectorXd d = (out - centred(target)).rowwise().norm();
    const double mean_mm = 1e3 * d.mean(), max_mm = 1e3 * d.maxCoeff();
    std::cout << "[ round trip ] " << name << ": " << tmpl.rows() << " vertices, "
              << poisson.componentCount() << " component(s), " << poisson.solverName() << ": mean "
              << mean_mm << " mm, max " << max_mm << " mm" << std::endl;
    EXPECT_LT(mean_mm, 0.01) << name;
    EXPECT_LT(max_mm, 0.01) << name;
  }

  static inline const MakehumanData* data_ = nullptr;
  static inline const TrackingTopology* topology_ = nullptr;
  static inline Vertices body_, posed_;
};

TEST_F(PoissonMakehuman, TrackingResolutionRoundTrip) {
  EMBODY_REQUIRE_MAKEHUMAN();
  roundTrip(topology_->select(body_), topology_->triangles, topology_->select(posed_),
            "tracking, shaped + run01");
}

TEST_F(PoissonMakehuman, FullResolutionRoundTrip) {
  EMBODY_REQUIRE_MAKEHUMAN();
  roundTrip(body_, data_->mesh.body_triangles, posed_, "full, shaped + run01");
}

TEST_F(PoissonMakehuman, TemplateRebuildsItself) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const Vertices tmpl = topology_->select(body_);
  roundTrip(tmpl, topology_->triangles, tmpl, "tracking, template");
}
// --- The MakeHuman tracking mesh, shaped and posed.

class TriangleFramesMakehuman : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!testing::haveMakehuman()) return;
    data_ = &testing::makehuman();
    topology_ = &bodyTopology();
    const Vertices body = data_->mesh.vertices.topRows(data_->mesh.body_vertex_count);
    template_ = topology_->select(body);
    ShapeParameters shape;
    shape.macro.gender = 0.9;
    shape.macro.weight = 0.8;
    shape.macro.height = 0.7;
    const ShapedBody shaped = shapeBody(*data_, shape);
    target_ = topology_->select(poseBody(*data_, shaped, data_->pose("run01")));
  }
  static void TearDownTestSuite() {
    data_ = nullptr;
    topology_ = nullptr;
  }
  static inline const MakehumanData* data_ = nullptr;
  static inline const TrackingTopology* topology_ = nullptr;
  static inline Vertices template_, target_;
};

TEST_F(TriangleFramesMakehuman, DecomposeComposeRoundTrip) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const TriangleTemplate t(template_, topology_->triangles);
  std::vector<Eigen::Matrix3d> A, back;
  triangleMaps(t, target_, A);
  TriangleParameters rot, def;
  decompose(A, rot, def);
  composeMaps(rot, def, back);
  double worst = 0;
  std::vector<double> area_ratio;
  for (size_t k = 0; k < A.size(); ++k) {
    worst = std::max(worst, (back[k] - A[k]).norm() / A[k].norm());
    ASSERT_GT(A[k].determinant(), 0) << k;
    area_ratio.push_back(def(k, 0) * def(k, 2) - def(k, 1) * def(k, 1));  // det S
  }
  EXPECT_LT(worst, 1e-12);
  EXPECT_TRUE(rot.allFinite());
  // det S is the triangle's area ratio: a heavier, taller body in a pose grows its skin
  // by tens of percent in the median (1.39 here), not by factors.
  std::sort(area_ratio.begin(), area_ratio.end());
  const double median = area_ratio[area_ratio.size() / 2];
  std::cout << "[ area ratio ] min " << area_ratio.front() << ", median " << median << ", max "
            << area_ratio.back() << std::endl;
  EXPECT_GT(median, 1.0);
  EXPECT_LT(median, 2.0);
  EXPECT_GT(area_ratio.front(), 0);
}

}  // namespace
}  // namespace embody
