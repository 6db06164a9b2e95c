// The bilinear pose/shape model (model/bilinear_model.h) and its helpers (model/pca.h,
// model/parts.h). A small database (8 subjects x 12 poses, tracking resolution) is built
// once per program from the MakeHuman data; subject 7 is held out of training. Checked:
// projection and rebuild of a training mesh, the rest pose in the pose space, shape and
// pose separating (pose transfer beats the vertex-offset baseline), 30 % missing pairs
// and a subject without the rest pose, every variant, the file format and its errors,
// wrong topologies, that synthesis allocates nothing once sized, the shape cache, and
// the keypoint regressor (the database's skeleton truth, convex weights, held-out
// accuracy, the file's keypoint block and version 2 files without one).
#include "model/bilinear_model.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "body/body.h"
#include "body/keypoints.h"
#include "core/binary_io.h"
#include "core/error.h"
#include "model/database.h"
#include "model/parts.h"
#include "model/pca.h"
#include "synth/database_builder.h"
#include "synth/shape_json.h"
#include "tests/support/errors.h"
#include "tests/support/test_data.h"

// Counting allocations: malloc (which operator new and Eigen call) is interposed in this
// test program, counting while g_count_allocations is set. glibc only, and not under
// AddressSanitizer, which owns malloc itself.
#if defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__)
#define EMBODY_COUNT_ALLOCATIONS 1
namespace {
std::atomic<bool> g_count_allocations{false};
std::atomic<long> g_allocations{0};
}  // namespace
extern "C" void* __libc_malloc(size_t size);
extern "C" void* malloc(size_t size) {
  if (g_count_allocations.load(std::memory_order_relaxed)) ++g_allocations;
  return __libc_malloc(size);
}
#endif

namespace embody {
namespace {

namespace fs = std::filesystem;

constexpr int kSubjects = 8, kPoses = 12, kHeldOut = 7;

// Mean vertex distance after removing each mesh's mean, mm.
double meanErrorMm(const Vertices& a, const Vertices& b) {
  const Eigen::RowVector3d ca = a.colwise().mean(), cb = b.colwise().mean();
  double sum = 0;
  for (Eigen::Index i = 0; i < a.rows(); ++i) sum += ((a.row(i) - ca) - (b.row(i) - cb)).norm();
  return 1000 * sum / a.rows();
}

DatabaseOptions smallDatabase(double drop) {
  DatabaseOptions o;
  o.subjects = kSubjects;
  o.poses = kPoses;
  o.seed = 1;
  o.drop_fraction = drop;
  return o;
}

// The shared databases and the default model, built on first use.
struct World {
  Database db, dropped;
  std::vector<int> train;  // 0..6
  BilinearModel model;     // default options, trained on `train` of db
  fs::path dir;
};

const World& world() {
  static const World* w = [] {
    auto* world = new World;
    world->dir = testing::scratchDir();
    buildDatabase(testing::makehuman(), smallDatabase(0.0), world->dir / "db.embodydb");
    buildDatabase(testing::makehuman(), smallDatabase(0.3), world->dir / "dropped.embodydb");
    world->db = readDatabase(world->dir / "db.embodydb");
    world->dropped = readDatabase(world->dir / "dropped.embodydb");
    for (int j = 0; j < kSubjects; ++j) {
      if (j != kHeldOut) world->train.push_back(j);
    }
    world->model = BilinearModel::learn(world->db, BilinearOptions{}, world->train);
    return world;
  }();
  return *w;
}

// Subject j's exact mesh in the given bone rotations (the database's ground truth).
Vertices skinnedSubject(const Database& db, int j,
                        const std::vector<Eigen::Quaterniond>& rotations) {
  const MakehumanData& data = testing::makehuman();
  const ShapedBody body = shapeBody(
      data, shapeFromJson(nlohmann::json::parse(db.header.subjects[j].parameters_json), "subject"));
  const int V = db.header.vertex_count;
  Vertices rest(V, 3), posed;
  for (int v = 0; v < V; ++v) rest.row(v) = body.rest_vertices.row(db.header.full_vertex[v]);
  BodyPose pose = BodyPose::rest(data.skeleton);
  pose.bone_rotations = rotations;
  skinPoints(rest, selectSkin(data.mesh.skin, db.header.full_vertex),
             skinningTransforms(data.skeleton, body.joint_rest, pose), posed);
  return posed;
}

double reconstructionMm(const BilinearModel& model, const Vertices& mesh) {
  BilinearModel::Workspace ws;
  ShapeCoefficients x;
  PoseCoefficients y;
  Eigen::Isometry3d G;
  model.project(mesh, ws, x, y, &G);
  Vertices out;
  model.synthesize(x, y, G, ws, out);
  return meanErrorMm(out, mesh);
}

// Pose transfer from subject a (pose p) onto subject b of `db`, against b's exact mesh
// in a's bone rotations; also the vertex-offset baseline b_rest + (a_p - a_rest).
void transferMm(const BilinearModel& model, const Database& db, int a, int b, int p,
                double& model_mm, double& offset_mm) {
  BilinearModel::Workspace ws;
  ShapeCoefficients xa, xb;
  PoseCoefficients ya, yb;
  Eigen::Isometry3d G;
  model.project(db.meshes[b][0], ws, xb, yb);
  model.project(db.meshes[a][p], ws, xa, ya, &G);
  Vertices out;
  model.synthesize(xb, ya, G, ws, out);
  const Vertices truth = skinnedSubject(db, b, db.poses[a][p]);
  model_mm = meanErrorMm(out, truth);
  offset_mm = meanErrorMm(db.meshes[b][0] + (db.meshes[a][p] - db.meshes[a][0]), truth);
}

TEST(BilinearModelTest, TrainingMeshProjectsAndRebuilds) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const BilinearModel& model = w.model;
  EXPECT_EQ(model.vertexCount(), w.db.header.vertex_count);
  EXPECT_EQ(model.triangleCount(), w.db.header.triangles.rows());
  EXPECT_GT(model.partCount(), 10);
  EXPECT_GT(model.poseExplainedVariance(), 0.9);
  EXPECT_GT(model.shapeExplainedVariance(), 0.99);  // 7 subjects, 6 components: all of it
  for (int p : {1, 5, 11}) {
    ShapeCoefficients x;
    PoseCoefficients y;
    Eigen::Isometry3d G;
    const ProjectionResult projection = model.project(w.db.meshes[2][p], ws, x, y, &G);
    EXPECT_TRUE(projection.converged);
    EXPECT_LT(projection.iterations, 30) << w.db.header.pose_names[p];
    Vertices out;
    model.synthesize(x, y, G, ws, out);
    EXPECT_LT(meanErrorMm(out, w.db.meshes[2][p]), 5.0) << w.db.header.pose_names[p];
    // The translation is the mesh's mean vertex.
    EXPECT_LT((out.colwise().mean() - w.db.meshes[2][p].colwise().mean()).norm(), 1e-9);
  }
  // A held-out subject in a database pose: a few mm (no exact fit expected).
  EXPECT_LT(reconstructionMm(model, w.db.meshes[kHeldOut][3]), 12.0);
}

TEST(BilinearModelTest, RestPoseIsInThePoseSpace) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const BilinearModel& model = w.model;
  EXPECT_TRUE(model.restPose().y.isZero());
  EXPECT_TRUE(model.meanShape().x.isZero());
  EXPECT_EQ(model.restPose().y.size(), model.poseComponentCount());
  Vertices out;
  model.synthesize(model.meanShape(), model.restPose(), ws, out);
  // The template is the training subjects' mean rest mesh.
  EXPECT_LT(meanErrorMm(out, model.templateVertices()), 4.0);
  // A subject's own rest mesh from its shape alone.
  for (int j : {0, kHeldOut}) {
    ShapeCoefficients x;
    model.projectShape(w.db.meshes[j][0], model.restPose(), ws, x);
    model.synthesize(x, model.restPose(), ws, out);
    EXPECT_LT(meanErrorMm(out, w.db.meshes[j][0]), j == kHeldOut ? 6.0 : 1.0) << "subject " << j;
  }
}

TEST(BilinearModelTest, ShapeAndPoseSeparate) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  double model_sum = 0, offset_sum = 0;
  int n = 0;
  for (int a : {0, 3}) {
    for (int p : {2, 6, 9}) {
      double model_mm, offset_mm;
      transferMm(w.model, w.db, a, kHeldOut, p, model_mm, offset_mm);
      EXPECT_LT(model_mm, offset_mm) << "subject " << a << " pose " << w.db.header.pose_names[p];
      model_sum += model_mm;
      offset_sum += offset_mm;
      ++n;
    }
  }
  std::cout << "transfer to the held-out subject: model " << model_sum / n
            << " mm, offset baseline " << offset_sum / n << " mm\n";
  EXPECT_LT(model_sum, 0.75 * offset_sum);
}

// Shape evidence (information form): one mesh's evidence solved about its projected
// shape is that shape (the x-step's fixed point); the held-out subject's evidence summed
// over several poses gives one shape whose rest mesh is as good as the poses' own.
TEST(BilinearModelTest, ShapeEvidenceSumsOverPosesOfOnePerson) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const BilinearModel& model = w.model;
  ShapeEvidence all;
  double own_sum = 0;
  int n = 0;
  Vertices out;
  for (int p : {2, 6, 9}) {
    const Vertices& mesh = w.db.meshes[kHeldOut][p];
    ShapeCoefficients x;
    PoseCoefficients y;
    model.project(mesh, ws, x, y);
    ShapeEvidence one;
    model.addShapeEvidence(mesh, y, x, ws, one);
    EXPECT_EQ(one.meshes, 1);
    const ShapeCoefficients again = model.solveShape(one);
    EXPECT_LT((again.x - x.x).norm(), 0.02 * std::max(1.0, x.x.norm())) << p;
    model.addShapeEvidence(mesh, y, x, ws, all);
    model.synthesize(x, model.restPose(), ws, out);
    own_sum += meanErrorMm(out, w.db.meshes[kHeldOut][0]);
    ++n;
  }
  EXPECT_EQ(all.meshes, 3);
  model.synthesize(model.solveShape(all), model.restPose(), ws, out);
  const double shared_mm = meanErrorMm(out, w.db.meshes[kHeldOut][0]);
  std::cout << "held-out rest mesh from each pose's shape: " << own_sum / n
            << " mm, from the summed evidence: " << shared_mm << " mm\n";
  EXPECT_LT(shared_mm, own_sum / n + 0.5);
  // A strong prior pulls the shape to the mean.
  EXPECT_LT(model.solveShape(all, 1e12).x.norm(), 1e-3 * model.solveShape(all).x.norm());
  ShapeEvidence empty;
  empty.reset(model.shapeComponentCount());
  EXPECT_ERROR_HAS(model.solveShape(empty), "no mesh in the evidence");
  ShapeEvidence other;
  other.reset(model.shapeComponentCount() + 1);
  EXPECT_ERROR_HAS(all.add(other), "shape components added to");
  EXPECT_ERROR_HAS(
      model.addShapeEvidence(w.db.meshes[0][0], model.restPose(), model.meanShape(), ws, other),
      "evidence of");
}

TEST(BilinearModelTest, MissingPairsDegradeGracefully) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  Database dropped = w.dropped;
  // Make sure at least one training subject lacks the rest pose (the robust estimate).
  dropped.header.present[2][0] = 0;
  dropped.meshes[2][0].resize(0, 3);
  int missing = 0;
  for (int j : w.train) {
    for (int p = 0; p < kPoses; ++p) missing += !dropped.header.present[j][p];
  }
  EXPECT_GT(missing, 15);  // about 30 % of 84
  const BilinearModel model = BilinearModel::learn(dropped, BilinearOptions{}, w.train);
  // The held-out subject (complete in `db`), full and dropped training, same meshes.
  double full = 0, partial = 0;
  for (int p : {1, 4, 8, 10}) {
    full += reconstructionMm(w.model, w.db.meshes[kHeldOut][p]) / 4;
    partial += reconstructionMm(model, w.db.meshes[kHeldOut][p]) / 4;
  }
  std::cout << "held-out reconstruction: complete database " << full << " mm, 30 % dropped "
            << partial << " mm\n";
  EXPECT_LT(partial, 1.5 * full + 2.0);
  // The subject without its rest mesh: its estimated shape (in the training set) rebuilds
  // its true rest mesh better than the shape space fits a subject it never saw.
  const auto restMm = [&](int subject) {
    ShapeCoefficients x;
    model.projectShape(w.db.meshes[subject][0], model.restPose(), ws, x);
    Vertices out;
    model.synthesize(x, model.restPose(), ws, out);
    return meanErrorMm(out, w.db.meshes[subject][0]);
  };
  const double rest_mm = restMm(2), unseen_mm = restMm(kHeldOut);
  std::cout << "rest mesh of the subject whose rest was dropped, from its estimated shape: "
            << rest_mm << " mm (a held-out subject's: " << unseen_mm << " mm)\n";
  EXPECT_LT(rest_mm, unseen_mm);
  // Transfer still beats the offset baseline.
  double model_mm, offset_mm;
  transferMm(model, w.db, 0, kHeldOut, 6, model_mm, offset_mm);
  EXPECT_LT(model_mm, offset_mm);
}

TEST(BilinearModelTest, EveryVariantLearnsAndSynthesizes) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  for (ShapeDefinition sd : {ShapeDefinition::kSeedMean, ShapeDefinition::kReferencePose}) {
    for (PoseFrame pf : {PoseFrame::kFull, PoseFrame::kDeformationOnly, PoseFrame::kNone}) {
      for (PoseSpace ps : {PoseSpace::kGlobalPca, PoseSpace::kPartPca}) {
        BilinearOptions o;
        o.shape_definition = sd;
        o.pose_frame = pf;
        o.pose_space = ps;
        const std::string name = std::string(shapeDefinitionName(sd)) + "/" + poseFrameName(pf) +
                                 "/" + poseSpaceName(ps);
#if defined(__SANITIZE_ADDRESS__)
        // Under the sanitizer (ten times slower) every option value once, not every
        // combination: the seed's, the default's and no-conjugation with the mean shape.
        const bool seed = sd == ShapeDefinition::kSeedMean && pf == PoseFrame::kFull &&
                          ps == PoseSpace::kGlobalPca;
        const bool ours = sd == ShapeDefinition::kReferencePose &&
                          pf == PoseFrame::kDeformationOnly && ps == PoseSpace::kPartPca;
        const bool none =
            sd == ShapeDefinition::kSeedMean && pf == PoseFrame::kNone && ps == PoseSpace::kPartPca;
        if (!seed && !ours && !none) continue;
#endif
        const BilinearModel model = BilinearModel::learn(w.db, o, w.train);
        EXPECT_EQ(model.partCount() == 1, ps == PoseSpace::kGlobalPca) << name;
        Vertices out;
        model.synthesize(model.meanShape(), model.restPose(), ws, out);
        ASSERT_TRUE(out.allFinite()) << name;
        EXPECT_LT(meanErrorMm(out, model.templateVertices()), 15.0) << name;
        // A training mesh rebuilds (the global PCA keeps 40 of 84 samples' dimensions).
        EXPECT_LT(reconstructionMm(model, w.db.meshes[1][7]),
                  ps == PoseSpace::kGlobalPca ? 20.0 : 8.0)
            << name;
      }
    }
  }
}

TEST(BilinearModelTest, SaveLoadRoundTripIsExact) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const fs::path file = testing::scratchDir() / "model.embodymd";
  w.model.save(file);
  const BilinearModel loaded = BilinearModel::load(file);
  EXPECT_EQ(loaded.vertexCount(), w.model.vertexCount());
  EXPECT_EQ(loaded.triangleParts(), w.model.triangleParts());
  EXPECT_EQ(loaded.poseNames(), w.db.header.pose_names);
  EXPECT_EQ(loaded.boneNames(), w.db.header.bone_names);
  EXPECT_EQ(loaded.fullVertex(), w.db.header.full_vertex);
  EXPECT_EQ(loaded.trainingSubjects().size(), w.train.size());
  EXPECT_EQ(loaded.markers().head_top, w.model.markers().head_top);
  EXPECT_EQ(loaded.options().parts, w.model.options().parts);
  EXPECT_EQ(loaded.options().rebuild_rigidity, w.model.options().rebuild_rigidity);
  EXPECT_DOUBLE_EQ(loaded.poseExplainedVariance(), w.model.poseExplainedVariance());
  ShapeCoefficients x;
  PoseCoefficients y;
  Eigen::Isometry3d G;
  w.model.project(w.db.meshes[4][5], ws, x, y, &G);
  Vertices a, b;
  w.model.synthesize(x, y, G, ws, a);
  loaded.synthesize(x, y, G, ws, b);
  EXPECT_EQ(a, b);  // bit-identical
  ShapeCoefficients x2;
  PoseCoefficients y2;
  loaded.project(w.db.meshes[4][5], ws, x2, y2);
  EXPECT_EQ(x.x, x2.x);
  EXPECT_EQ(y.y, y2.y);
  // The measurement regressor (the database has every subject's measurements).
  ASSERT_TRUE(w.model.hasMeasurementRegressor());
  ASSERT_TRUE(loaded.hasMeasurementRegressor());
  const BodyMeasurements ma = w.model.predictMeasurements(x), mb = loaded.predictMeasurements(x);
  EXPECT_EQ(ma.height_m, mb.height_m);
  EXPECT_EQ(ma.weight_kg, mb.weight_kg);
  EXPECT_EQ(ma.hip_girth_m, mb.hip_girth_m);
  const nlohmann::json truth = nlohmann::json::parse(w.db.header.subjects[4].measurements_json);
  EXPECT_NEAR(ma.height_m, truth.at("height_m").get<double>(), 0.03);  // a training subject
  EXPECT_THROW(w.model.predictMeasurements(ShapeCoefficients{Eigen::VectorXd::Zero(1)}), Error);
  // The stature's affine form, as the fits that hold a given stature use it.
  const BilinearModel::AffineHeight height = w.model.heightRegression();
  ASSERT_EQ(height.gradient.size(), x.x.size());
  EXPECT_GT(height.gradient.norm(), 0.0);
  EXPECT_NEAR(height.offset + height.gradient.dot(x.x), ma.height_m, 1e-9);
}

// Expects load(file) to throw an embody::Error whose message names the file and
// contains `what`.
void expectLoadError(const fs::path& file, const std::string& what) {
  try {
    BilinearModel::load(file);
    ADD_FAILURE() << "no error for " << file << " (" << what << ")";
  } catch (const Error& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find(file.string()), std::string::npos) << message;
    EXPECT_NE(message.find(what), std::string::npos) << message;
  }
}

TEST(BilinearModelTest, BadModelFilesGiveClearErrors) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const fs::path dir = testing::scratchDir();
  w.model.save(dir / "good.embodymd");
  std::string bytes;
  {
    std::ifstream in(dir / "good.embodymd", std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const auto write = [&](const std::string& name, const std::string& content) {
    std::ofstream(dir / name, std::ios::binary) << content;
    return dir / name;
  };
  std::string magic = bytes;
  magic[0] = 'X';
  expectLoadError(write("magic.embodymd", magic), "magic");
  std::string version = bytes;
  version[8] = static_cast<char>(kModelVersion + 1);  // uint32 version, little-endian
  expectLoadError(write("version.embodymd", version),
                  "version " + std::to_string(kModelVersion + 1));
  expectLoadError(write("truncated.embodymd", bytes.substr(0, bytes.size() / 2)), "truncated");
  expectLoadError(write("tiny.embodymd", bytes.substr(0, 10)), "truncated");
  std::string corrupt = bytes;
  corrupt[bytes.size() / 2] ^= 0x5a;
  expectLoadError(write("corrupt.embodymd", corrupt), "corrupt");
  expectLoadError(write("long.embodymd", bytes + "extra"), "unexpected bytes");
  expectLoadError(dir / "missing.embodymd", "cannot open");
}

TEST(BilinearModelTest, WrongTopologyMeshIsRejected) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const int V = w.model.vertexCount();
  const Vertices wrong = Vertices::Zero(V + 5, 3);
  ShapeCoefficients x;
  PoseCoefficients y;
  try {
    w.model.project(wrong, ws, x, y);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find(std::to_string(V + 5)), std::string::npos) << message;
    EXPECT_NE(message.find(std::to_string(V)), std::string::npos) << message;
  }
  EXPECT_THROW(w.model.projectShape(wrong, w.model.restPose(), ws, x), Error);
  EXPECT_THROW(w.model.projectPose(wrong, w.model.meanShape(), ws, y), Error);
  Vertices out;
  EXPECT_THROW(
      w.model.synthesize(w.model.meanShape(), PoseCoefficients{Eigen::VectorXd::Zero(3)}, ws, out),
      Error);
  EXPECT_THROW(
      w.model.synthesize(ShapeCoefficients{Eigen::VectorXd::Zero(99)}, w.model.restPose(), ws, out),
      Error);
}

TEST(BilinearModelTest, BadDatabasesAndOptionsAreRejected) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  Database empty_subject = w.db;
  for (int p = 0; p < kPoses; ++p) {
    empty_subject.header.present[3][p] = 0;
    empty_subject.meshes[3][p].resize(0, 3);
  }
  try {
    BilinearModel::learn(empty_subject, BilinearOptions{}, w.train);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no meshes"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(std::to_string(w.db.header.subjects[3].id)),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(BilinearModel::learn(w.db, BilinearOptions{}, {0, 99}), Error);
  BilinearOptions no_reference;
  no_reference.reference_pose = "no-such-pose";
  EXPECT_THROW(BilinearModel::learn(w.db, no_reference, w.train), Error);
  BilinearOptions bad;
  bad.components_per_part = 0;
  EXPECT_THROW(BilinearModel::learn(w.db, bad, w.train), Error);
  BilinearOptions negative_rigidity;
  negative_rigidity.rebuild_rigidity = -1;
  EXPECT_THROW(BilinearModel::learn(w.db, negative_rigidity, w.train), Error);
}

TEST(BilinearModelTest, SynthesizeAllocatesNothingAfterTheFirstCall) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const BilinearModel& model = w.model;
  ShapeCoefficients x;
  PoseCoefficients y;
  Eigen::Isometry3d G;
  model.project(w.db.meshes[5][4], ws, x, y, &G);
  Vertices out;
  model.synthesize(x, y, G, ws, out);
  const double* data = out.data();
#ifdef EMBODY_COUNT_ALLOCATIONS
  g_allocations = 0;
  g_count_allocations = true;
#endif
  for (int i = 0; i < 5; ++i) {
    y.y(i) += 0.01;               // a new pose
    x.x(i % x.x.size()) += 0.01;  // and a new shape
    model.synthesize(x, y, G, ws, out);
    model.synthesize(x, y, ws, out);  // the same shape again: cached
  }
#ifdef EMBODY_COUNT_ALLOCATIONS
  g_count_allocations = false;
  EXPECT_EQ(g_allocations.load(), 0);
#endif
  EXPECT_EQ(out.data(), data);
  EXPECT_TRUE(out.allFinite());
}

// The vertex Jacobian against central differences of synthesis itself, at a posed body
// of a training subject, for shape and pose columns (a leading and a minor pose
// component, and the parts they move), with the errors of a wrong column checked too.
TEST(BilinearModelTest, VertexJacobianMatchesDifferencesOfSynthesis) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const BilinearModel& model = w.model;
  ShapeCoefficients x;
  PoseCoefficients y;
  model.project(w.db.meshes[3][5], ws, x, y);
  const std::vector<int> leading = model.leadingPoseComponents(2);
  ASSERT_EQ(static_cast<int>(leading.size()), 2 * model.partCount());
  const std::vector<int> shape_columns{0, model.shapeComponentCount() - 1};
  const std::vector<int> pose_columns{leading[0], leading[9], model.poseComponentCount() - 1};
  std::vector<int> rows;
  for (int v = 0; v < model.vertexCount(); v += 37) rows.push_back(v);
  Eigen::MatrixXd J;
  model.vertexJacobian(x, y, shape_columns, pose_columns, rows, ws, J);
  ASSERT_EQ(J.rows(), 3 * static_cast<Eigen::Index>(rows.size()));
  ASSERT_EQ(J.cols(), 5);
  Vertices plus, minus;
  for (int j = 0; j < 5; ++j) {
    ShapeCoefficients xp = x, xm = x;
    PoseCoefficients yp = y, ym = y;
    double step;
    if (j < 2) {
      step = 0.05 * std::sqrt(model.shapeVariances()(shape_columns[j]));
      xp.x(shape_columns[j]) += step;
      xm.x(shape_columns[j]) -= step;
    } else {
      const int c = pose_columns[j - 2];
      step = 0.05 * std::sqrt(model.poseVariances()(c));
      yp.y(c) += step;
      ym.y(c) -= step;
    }
    model.synthesize(xp, yp, ws, plus);
    model.synthesize(xm, ym, ws, minus);
    Eigen::VectorXd difference(J.rows());
    for (size_t r = 0; r < rows.size(); ++r) {
      difference.segment<3>(3 * r) =
          (plus.row(rows[r]) - minus.row(rows[r])).transpose() / (2 * step);
    }
    SCOPED_TRACE("column " + std::to_string(j));
    EXPECT_GT(difference.norm(), 1e-4);  // the coefficient moves the body
    EXPECT_LT((J.col(j) - difference).norm(), 0.02 * difference.norm());
  }
  EXPECT_THROW(model.vertexJacobian(x, y, {model.shapeComponentCount()}, {}, rows, ws, J), Error);
  EXPECT_THROW(model.vertexJacobian(x, y, {}, {-1}, rows, ws, J), Error);
  EXPECT_THROW(model.vertexJacobian(x, y, {}, {}, {model.vertexCount()}, ws, J), Error);
  EXPECT_THROW(
      model.vertexJacobian(x, PoseCoefficients{Eigen::VectorXd::Zero(3)}, {}, {0}, {0}, ws, J),
      Error);
}

// The last two shapes stay cached: synthesising or projecting another body in between
// leaves a known body's synthesis bit-identical (and a stale cache would not be).
TEST(BilinearModelTest, TwoBodiesAlternateWithoutStaleShapes) {
  BilinearModel::Workspace ws;
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const BilinearModel& model = w.model;
  ShapeCoefficients xa, xb, xc;
  PoseCoefficients ya, yb, yc;
  model.project(w.db.meshes[1][3], ws, xa, ya);
  model.project(w.db.meshes[2][3], ws, xb, yb);
  Vertices a, b, again;
  model.synthesize(xa, ya, ws, a);
  model.synthesize(xb, ya, ws, b);
  EXPECT_GT(meanErrorMm(a, b), 1.0);  // different bodies
  model.synthesize(xa, ya, ws, again);
  EXPECT_EQ(again, a);
  model.project(w.db.meshes[3][4], ws, xc, yc);  // a third body, many intermediate shapes
  model.synthesize(xb, ya, ws, again);
  EXPECT_EQ(again, b);
  model.synthesize(xa, ya, ws, again);
  EXPECT_EQ(again, a);
}

// One model shared by two threads, each with its own workspace, synthesising and
// projecting at once: every result equals the single-threaded one exactly.
TEST(BilinearModelTest, ThreadsShareOneModelWithTheirOwnWorkspaces) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const BilinearModel& model = w.model;
  struct Job {
    int subject, pose;
    ShapeCoefficients x;
    PoseCoefficients y;
    Eigen::Isometry3d world_from_body;
    std::vector<Vertices> meshes;
  };
  const auto run = [&](Job& job) {
    BilinearModel::Workspace ws;
    model.project(w.db.meshes[job.subject][job.pose], ws, job.x, job.y, &job.world_from_body);
    Vertices out;
    PoseCoefficients y = job.y;
    for (int i = 0; i < 20; ++i) {
      y.y(i % y.y.size()) += 0.01;  // a new pose of the known body each call
      model.synthesize(job.x, y, job.world_from_body, ws, out);
      job.meshes.push_back(out);
    }
  };
  Job single[2] = {{1, 3, {}, {}, {}, {}}, {2, 5, {}, {}, {}, {}}};
  Job parallel[2] = {{1, 3, {}, {}, {}, {}}, {2, 5, {}, {}, {}, {}}};
  for (Job& job : single) run(job);
  std::thread other([&] { run(parallel[1]); });
  run(parallel[0]);
  other.join();
  for (int t = 0; t < 2; ++t) {
    EXPECT_EQ(parallel[t].x.x, single[t].x.x);
    EXPECT_EQ(parallel[t].y.y, single[t].y.y);
    ASSERT_EQ(parallel[t].meshes.size(), single[t].meshes.size());
    for (size_t i = 0; i < single[t].meshes.size(); ++i) {
      EXPECT_EQ(parallel[t].meshes[i], single[t].meshes[i]) << "thread " << t << ", call " << i;
    }
  }
}

TEST(BilinearModelTest, ProjectionOptionsAreCheckedAndTheResultSaysWhetherItConverged) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  BilinearModel::Workspace ws;
  ShapeCoefficients x;
  PoseCoefficients y;
  ProjectionOptions bad;
  bad.max_iterations = 0;
  EXPECT_THROW(bad.Check(), Error);
  EXPECT_THROW(w.model.project(w.db.meshes[2][3], ws, x, y, nullptr, bad), Error);
  bad = {};
  bad.tolerance = -1;
  EXPECT_THROW(bad.Check(), Error);
  ProjectionOptions one;
  one.max_iterations = 1;
  const ProjectionResult short_run = w.model.project(w.db.meshes[2][3], ws, x, y, nullptr, one);
  EXPECT_EQ(short_run.iterations, 1);
  EXPECT_FALSE(short_run.converged);
  EXPECT_GT(short_run.last_change, one.tolerance);
  const ProjectionResult full = w.model.project(w.db.meshes[2][3], ws, x, y);
  EXPECT_TRUE(full.converged);
  EXPECT_LT(full.last_change, ProjectionOptions{}.tolerance);
  const ProjectionResult shape = w.model.projectShape(w.db.meshes[2][0], w.model.restPose(), ws, x);
  EXPECT_TRUE(shape.converged);
  EXPECT_GE(shape.iterations, 1);
}

TEST(BilinearModelTest, MarkersAreWhereTheyShouldBe) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const BilinearModel& model = world().model;
  const Vertices& V = model.templateVertices();
  const ModelMarkers& m = model.markers();
  for (int id : {m.head_top, m.left_hand, m.right_hand, m.left_foot, m.right_foot, m.pelvis}) {
    ASSERT_GE(id, 0);
    ASSERT_LT(id, V.rows());
  }
  const double ymin = V.col(1).minCoeff(), height = V.col(1).maxCoeff() - ymin;
  EXPECT_DOUBLE_EQ(V(m.head_top, 1), V.col(1).maxCoeff());
  EXPECT_GT(V(m.left_hand, 0), 0.5);  // the person's left is +x; arms out in the A-pose
  EXPECT_LT(V(m.right_hand, 0), -0.5);
  EXPECT_GT(V(m.left_foot, 0), 0);
  EXPECT_LT(V(m.right_foot, 0), 0);
  EXPECT_LT(V(m.left_foot, 1), ymin + 0.05);
  EXPECT_GT(V(m.left_foot, 2), 0.05);  // the toes, in front
  EXPECT_NEAR(V(m.pelvis, 1), ymin + 0.55 * height, 0.025);
  EXPECT_GT(V(m.pelvis, 2), 0.05);
  EXPECT_FALSE(model.coreTriangles().empty());
}

// --- Keypoints ----------------------------------------------------------------------

// The database's keypoints are the skeleton's truth: in the rest pose the fitted
// skeleton's nodes of the bones body/keypoints.h names, in a pose those nodes posed.
TEST(KeypointTest, DatabaseKeypointsAreSkeletonTruth) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const MakehumanData& data = testing::makehuman();
  ASSERT_EQ(w.db.header.version, kDatabaseVersion);
  ASSERT_GE(w.db.header.keypoint_names.size(), 17u);  // COCO's, then the rig's nodes
  ASSERT_EQ(std::vector<std::string>(w.db.header.keypoint_names.begin(),
                                     w.db.header.keypoint_names.begin() + 17),
            cocoKeypointNames());
  const int s = 2, p = 5;
  const ShapedBody body = shapeBody(
      data, shapeFromJson(nlohmann::json::parse(w.db.header.subjects[s].parameters_json), "s"));
  BodyPose pose = BodyPose::rest(data.skeleton);
  pose.bone_rotations = w.db.poses[s][p];
  const Vertices joints =
      poseJoints(skinningTransforms(data.skeleton, body.joint_rest, pose), body.joint_rest);
  const auto node = [&](const char* bone, bool tail) {
    const auto& b = data.skeleton.bones[data.skeleton.findBone(bone)];
    return tail ? b.tail_node : b.head_node;
  };
  const std::vector<std::pair<int, int>> expected = {
      {0, node("special03", true)},      {5, node("upperarm01.L", false)},
      {8, node("lowerarm01.R", false)},  {9, node("wrist.L", false)},
      {12, node("upperleg01.R", false)}, {13, node("lowerleg01.L", false)},
      {16, node("foot.R", false)}};
  for (const auto& [k, n] : expected) {
    // Float storage: within 1e-6 m.
    EXPECT_LT((w.db.keypoints[s][p].row(k) - joints.row(n)).norm(), 1e-6) << k;
    EXPECT_LT((w.db.keypoints[s][0].row(k) - body.joint_rest.row(n)).norm(), 1e-6) << k;
  }
  // In the rest pose (y up, facing +z, left +x): left is +x, the face is in front of the
  // ears, the nose in front of the eyes, the head above the shoulders above the hips.
  const Vertices& r = w.db.keypoints[s][0];
  for (int k = 1; k < 17; k += 2) EXPECT_GT(r(k, 0), r(k + 1, 0)) << cocoKeypointNames()[k];
  EXPECT_GT(r(0, 2), r(1, 2));
  EXPECT_GT(r(1, 2), r(3, 2) + 0.05);
  EXPECT_GT(r(1, 1), r(0, 1) + 0.01);  // the eyes above the nose tip
  // The eyes are the eyeball helpers' vertices, skinned like the body.
  const CocoKeypoints definition(data);
  for (int k : {1, 2}) {
    ASSERT_EQ(definition.vertices(k).size(), 1u);
    const int v = definition.vertices(k)[0];
    EXPECT_GE(v, data.mesh.body_vertex_count);  // a helper vertex
    EXPECT_LT((r.row(k) - body.rest_vertices.row(v)).norm(), 1e-6);
  }
  EXPECT_GT(r(3, 1), r(5, 1) + 0.1);
  EXPECT_GT(r(5, 1), r(11, 1) + 0.3);
  // The eyes' and ears' points are on the face and the outer ear: near the body's
  // surface (the eyes' a little behind the lids).
  const Vertices& full = body.rest_vertices;
  for (int k : {1, 2, 3, 4}) {
    double nearest = 1e9;
    for (int v = 0; v < data.mesh.body_vertex_count; ++v)
      nearest = std::min(nearest, (full.row(v) - r.row(k)).norm());
    std::printf("  %s: %.1f mm from the body's surface\n", cocoKeypointNames()[k].c_str(),
                1000 * nearest);
    EXPECT_LT(nearest, 0.015) << k;
  }
}

// Regressed keypoints on every database mesh of subject j, vs the truth.
struct KeypointErrors {
  std::vector<double> mean_mm, max_mm;  // per keypoint
  double overall_mean_mm = 0;
};
KeypointErrors heldOutKeypointErrors(const BilinearModel& model, const Database& db, int j) {
  const int K = static_cast<int>(model.keypointNames().size());
  KeypointErrors e;
  e.mean_mm.assign(K, 0);
  e.max_mm.assign(K, 0);
  int meshes = 0;
  for (int p = 0; p < kPoses; ++p) {
    if (db.meshes[j][p].rows() == 0) continue;
    ++meshes;
    for (int k = 0; k < K; ++k) {
      const double mm =
          1000 *
          (model.keypoint(db.meshes[j][p], k) - db.keypoints[j][p].row(k).transpose()).norm();
      e.mean_mm[k] += mm;
      e.max_mm[k] = std::max(e.max_mm[k], mm);
    }
  }
  for (int k = 0; k < K; ++k) {
    e.mean_mm[k] /= meshes;
    e.overall_mean_mm += e.mean_mm[k] / K;
  }
  return e;
}

TEST(KeypointTest, RegressorIsConvexAndHoldsOnAHeldOutSubject) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const BilinearModel& model = w.model;
  ASSERT_TRUE(model.hasKeypointRegressor());
  ASSERT_EQ(model.keypointNames(), cocoKeypointNames());
  EXPECT_EQ(model.keypointIndex("left_knee"), 13);
  EXPECT_EQ(model.keypointIndex("tail"), -1);
  for (int k = 0; k < 17; ++k) {
    const auto& weights = model.keypointWeights(k);
    ASSERT_FALSE(weights.empty());
    EXPECT_LE(weights.size(), 96u);  // KeypointRegressorOptions::candidates
    double sum = 0;
    for (const auto& [v, x] : weights) {
      EXPECT_GE(x, 0.0);
      EXPECT_GE(v, 0);
      EXPECT_LT(v, model.vertexCount());
      sum += x;
    }
    EXPECT_NEAR(sum, 1.0, 1e-12);
  }
  EXPECT_ERROR_HAS(model.keypointWeights(17), "out of range");
  EXPECT_ERROR_HAS(model.keypoint(Vertices::Zero(5, 3), 0), "mesh has 5 vertices");
  const KeypointErrors e = heldOutKeypointErrors(model, w.db, kHeldOut);
  for (int k = 0; k < 17; ++k) {
    std::printf("  %-15s mean %5.1f mm  max %5.1f mm\n", cocoKeypointNames()[k].c_str(),
                e.mean_mm[k], e.max_mm[k]);
  }
  std::printf("  all keypoints mean %.1f mm (held-out subject, %d poses)\n", e.overall_mean_mm,
              kPoses);
  {
    // Timing printouts (no bound): the fit alone over the training pairs, and all 17
    // keypoints of one mesh.
    std::vector<const Vertices*> meshes, truth;
    std::vector<Vertices> coco;  // the database's first 17 keypoints; the rig's nodes follow
    coco.reserve(w.train.size() * kPoses);
    for (int j : w.train) {
      for (int p = 0; p < kPoses; ++p) {
        meshes.push_back(&w.db.meshes[j][p]);
        coco.push_back(w.db.keypoints[j][p].topRows(17));
        truth.push_back(&coco.back());
      }
    }
    const auto t0 = std::chrono::steady_clock::now();
    const KeypointRegressor refit = fitKeypointRegressor(cocoKeypointNames(), meshes, truth);
    const auto t1 = std::chrono::steady_clock::now();
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int i = 0; i < 1000; ++i) {
      for (int k = 0; k < 17; ++k) sum += model.keypoint(w.db.meshes[kHeldOut][i % kPoses], k);
    }
    const auto t2 = std::chrono::steady_clock::now();
    std::printf("  fit: %.1f ms for 17 keypoints over %zu pairs; 17 keypoints of a mesh: %.2f us\n",
                std::chrono::duration<double, std::milli>(t1 - t0).count(), meshes.size(),
                std::chrono::duration<double, std::micro>(t2 - t1).count() / 1000);
    EXPECT_EQ(refit.weights, model.keypointRegressor().weights);  // learn() fits the same
    EXPECT_TRUE(sum.allFinite());
  }
  const KeypointErrors trained = heldOutKeypointErrors(model, w.db, 0);
  std::printf("  a training subject: all keypoints mean %.1f mm, eyes %.1f mm, hips %.1f mm\n",
              trained.overall_mean_mm, trained.mean_mm[1], trained.mean_mm[11]);
  // Measured: 4.6 mm overall; the worst keypoint means 14 mm (hips), 10 mm (shoulders),
  // the worst single error 20 mm (a hip).
  EXPECT_LT(e.overall_mean_mm, 10.0);
  for (int k = 0; k < 17; ++k) {
    EXPECT_LT(e.mean_mm[k], 20.0) << cocoKeypointNames()[k];
    EXPECT_LT(e.max_mm[k], 30.0) << cocoKeypointNames()[k];
  }
  // The regressor holds in any frame: a rigidly moved mesh moves its keypoints with it.
  const Eigen::Isometry3d T = Eigen::Translation3d(0.3, 1, -2) *
                              Eigen::AngleAxisd(2.0, Eigen::Vector3d(0, 1, 1).normalized());
  const Vertices& mesh = w.db.meshes[kHeldOut][3];
  const Vertices moved = (mesh * T.linear().transpose()).rowwise() + T.translation().transpose();
  EXPECT_LT((model.keypoint(moved, 6) - T * model.keypoint(mesh, 6)).norm(), 1e-12);
}

TEST(KeypointTest, NoKeypointTruthMeansNoRegressor) {
  EMBODY_REQUIRE_MAKEHUMAN();
  Database db = world().db;
  db.header.keypoint_names.clear();
  db.keypoints.clear();
  BilinearOptions small;
  small.parts = 4;
  small.components_per_part = 4;
  const BilinearModel model = BilinearModel::learn(db, small, {0, 1});
  EXPECT_FALSE(model.hasKeypointRegressor());
  EXPECT_TRUE(model.keypointNames().empty());
  EXPECT_ERROR_HAS(model.keypointWeights(0), "out of range (0 keypoints)");
  EXPECT_ERROR_HAS(model.keypoint(db.meshes[0][0], 0), "out of range");
  // A database that names keypoints but lacks them for a pair is an error.
  Database broken = world().db;
  broken.keypoints[1][2].resize(0, 3);
  EXPECT_ERROR_HAS(BilinearModel::learn(broken, small, {0, 1}), "lacks them");
}

// A model file's parts: the JSON header and the bytes between it and the hash.
struct ModelBytes {
  uint32_t version = 0;
  nlohmann::json header;
  std::string arrays;
  static ModelBytes parse(const std::string& bytes) {
    ModelBytes m;
    std::memcpy(&m.version, bytes.data() + 8, 4);
    uint32_t header_bytes;
    std::memcpy(&header_bytes, bytes.data() + 12, 4);
    m.header = nlohmann::json::parse(bytes.substr(16, header_bytes));
    m.arrays = bytes.substr(16 + header_bytes, bytes.size() - 16 - header_bytes - 8);
    return m;
  }
  std::string bytes() const {
    const std::string text = header.dump();
    const uint32_t size = static_cast<uint32_t>(text.size());
    std::string out = "EMBODYMD";
    out.append(reinterpret_cast<const char*>(&version), 4);
    out.append(reinterpret_cast<const char*>(&size), 4);
    out += text + arrays;
    const uint64_t hash = fnv1a(out.data(), out.size());
    out.append(reinterpret_cast<const char*>(&hash), 8);
    return out;
  }
};

std::string fileBytes(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

TEST(KeypointTest, ModelFileKeepsTheRegressorExactlyAndVersion2LoadsWithout) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const fs::path dir = testing::scratchDir();
  w.model.save(dir / "v4.embodymd");
  const BilinearModel loaded = BilinearModel::load(dir / "v4.embodymd");
  ASSERT_TRUE(loaded.hasKeypointRegressor());
  EXPECT_EQ(loaded.keypointNames(), w.model.keypointNames());
  for (int k = 0; k < 17; ++k) {
    EXPECT_EQ(loaded.keypointWeights(k), w.model.keypointWeights(k)) << k;  // bit-exact
    EXPECT_EQ(loaded.keypoint(w.db.meshes[kHeldOut][4], k),
              w.model.keypoint(w.db.meshes[kHeldOut][4], k));
  }
  // Version 3: the same model without the rig; version 2 without the keypoint fields and
  // arrays too.
  ModelBytes m = ModelBytes::parse(fileBytes(dir / "v4.embodymd"));
  EXPECT_EQ(m.version, 4u);
  m.version = 3;
  m.header.erase("rig");
  std::ofstream(dir / "v3.embodymd", std::ios::binary) << m.bytes();
  const BilinearModel v3 = BilinearModel::load(dir / "v3.embodymd");
  EXPECT_FALSE(v3.hasRig());
  EXPECT_EQ(v3.keypointWeights(16), w.model.keypointWeights(16));
  size_t keypoint_bytes = 0;
  for (int count : m.header.at("keypoint_weight_counts")) keypoint_bytes += 12 * count;
  ModelBytes v2 = m;
  v2.version = 2;
  v2.header.erase("keypoint_names");
  v2.header.erase("keypoint_weight_counts");
  v2.arrays.resize(m.arrays.size() - keypoint_bytes);
  std::ofstream(dir / "v2.embodymd", std::ios::binary) << v2.bytes();
  const BilinearModel old = BilinearModel::load(dir / "v2.embodymd");
  EXPECT_FALSE(old.hasKeypointRegressor());
  EXPECT_EQ(old.vertexCount(), w.model.vertexCount());
  BilinearModel::Workspace ws;
  Vertices a, b;
  w.model.synthesize(w.model.meanShape(), w.model.restPose(), ws, a);
  old.synthesize(old.meanShape(), old.restPose(), ws, b);
  EXPECT_EQ(a, b);
  // Version 2 bytes that carry keypoint arrays are too long for version 2.
  ModelBytes long_v2 = m;
  long_v2.version = 2;
  std::ofstream(dir / "long.embodymd", std::ios::binary) << long_v2.bytes();
  expectLoadError(dir / "long.embodymd", "unexpected bytes");
}

TEST(KeypointTest, BadKeypointBlocksGiveClearErrors) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const fs::path dir = testing::scratchDir();
  w.model.save(dir / "good.embodymd");
  const ModelBytes good = ModelBytes::parse(fileBytes(dir / "good.embodymd"));
  const int n_last = good.header.at("keypoint_weight_counts").back().get<int>();
  const size_t last_vertices = good.arrays.size() - 12 * n_last;  // right_ankle's block
  const size_t last_weights = good.arrays.size() - 8 * n_last;
  const auto expectBad = [&](const ModelBytes& bad, const std::string& what) {
    std::ofstream(dir / "bad.embodymd", std::ios::binary) << bad.bytes();
    expectLoadError(dir / "bad.embodymd", what);
  };
  ModelBytes bad = good;
  bad.header["keypoint_names"].erase(0);
  expectBad(bad, "16 keypoint names, 17 keypoint weight counts");
  bad = good;
  bad.header["keypoint_weight_counts"][16] = 0;
  expectBad(bad, "'right_ankle' has 0 weights");
  bad = good;
  bad.header["keypoint_weight_counts"][16] = n_last + 1;
  expectBad(bad, "truncated");
  bad = good;
  bad.header["keypoint_names"][3] = "nose";
  expectBad(bad, "'nose' appears twice");
  bad = good;
  bad.header.erase("keypoint_names");
  expectBad(bad, "keypoint_names");
  const auto setWeight = [](ModelBytes& m, size_t at, double value) {
    std::memcpy(m.arrays.data() + at, &value, 8);
  };
  bad = good;
  setWeight(bad, last_weights, -0.5);
  expectBad(bad, "negative or not finite");
  bad = good;
  setWeight(bad, last_weights, std::nan(""));
  expectBad(bad, "negative or not finite");
  bad = good;
  setWeight(bad, last_weights, 3.0);
  expectBad(bad, "'right_ankle': weights sum to");
  bad = good;
  const int32_t far = w.model.vertexCount() + 5;
  std::memcpy(bad.arrays.data() + last_vertices, &far, 4);
  expectBad(bad, "out of range");
}

// --- The skeleton rig ---------------------------------------------------------------

// The rig the database carries posed its meshes: skinning a subject's rest mesh with its
// true node positions gives every pose's mesh (float storage aside); with the nodes the
// model regresses from the rest mesh, a held-out subject's poses within a few mm.
TEST(RigTest, SkinningTheRestMeshReproducesTheDatabasePoses) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  ASSERT_TRUE(w.model.hasRig());
  const SkeletonRig& rig = w.model.rig();
  EXPECT_EQ(rig.bone_count, static_cast<int>(w.db.header.bone_names.size()));
  EXPECT_EQ(rig.vertexCount(), w.model.vertexCount());
  EXPECT_EQ(w.model.keypointNames(), cocoKeypointNames()) << "the nodes are not marker names";
  ASSERT_EQ(w.db.header.pose_names[0], "rest");
  const int j = kHeldOut;
  const Vertices& rest = w.db.meshes[j][0];
  const int N = static_cast<int>(rig.nodes.size());
  Vertices true_nodes(N, 3), regressed;
  for (int n = 0; n < N; ++n)
    true_nodes.row(n) = w.db.keypoints[j][0].row(17 + n);  // the builder's order
  w.model.rigNodeRest(rest, regressed);
  ASSERT_EQ(regressed.rows(), N);
  double node_mm = 0;
  for (int n = 0; n < N; ++n) node_mm += 1000 * (regressed.row(n) - true_nodes.row(n)).norm() / N;
  std::printf("  rig nodes regressed from the held-out rest mesh: %.2f mm mean\n", node_mm);
  EXPECT_LT(node_mm, 3.0);  // 1.7 measured
  std::vector<Eigen::Isometry3d> transforms;
  Vertices posed;
  double exact_max_mm = 0, regressed_mean_mm = 0;
  for (int p = 1; p < kPoses; ++p) {
    const RigPose pose{w.db.poses[j][p], Eigen::Vector3d::Zero()};
    rigTransforms(rig, true_nodes, pose, transforms);
    skinVertices(rig, rest, transforms, posed);
    exact_max_mm =
        std::max(exact_max_mm, 1000 * (posed - w.db.meshes[j][p]).rowwise().norm().maxCoeff());
    rigTransforms(rig, regressed, pose, transforms);
    skinVertices(rig, rest, transforms, posed);
    regressed_mean_mm += meanErrorMm(posed, w.db.meshes[j][p]) / (kPoses - 1);
  }
  std::printf("  skinned poses: %.4f mm max with the true nodes, %.2f mm mean regressed\n",
              exact_max_mm, regressed_mean_mm);
  EXPECT_LT(exact_max_mm, 0.05);
  EXPECT_LT(regressed_mean_mm, 6.0);  // 4.3 measured
  // The root offset moves everything; sizes are checked.
  RigPose moved{w.db.poses[j][3], Eigen::Vector3d(0.5, 0, -1)};
  Vertices shifted;
  rigTransforms(rig, true_nodes, moved, transforms);
  skinVertices(rig, rest, transforms, shifted);
  EXPECT_LT((shifted.rowwise() - Eigen::RowVector3d(0.5, 0, -1) - w.db.meshes[j][3])
                .rowwise()
                .norm()
                .maxCoeff(),
            1e-4);
  EXPECT_ERROR_HAS(rigTransforms(rig, true_nodes.topRows(3), moved, transforms),
                   "3 node positions");
  EXPECT_ERROR_HAS(skinVertices(rig, rest.topRows(5), transforms, posed), "5 vertices");
  EXPECT_ERROR_HAS(w.model.rigNodeRest(rest.topRows(5), regressed), "5 vertices");
}

TEST(RigTest, TheModelFileKeepsTheRig) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const World& w = world();
  const fs::path dir = testing::scratchDir();
  const fs::path file = dir / "rig.embodymd";
  w.model.save(file);
  const BilinearModel loaded = BilinearModel::load(file);
  ASSERT_TRUE(loaded.hasRig());
  EXPECT_EQ(loaded.rig().skin_weight, w.model.rig().skin_weight);
  EXPECT_EQ(loaded.rig().skin_node, w.model.rig().skin_node);
  ASSERT_EQ(loaded.rig().nodes.size(), w.model.rig().nodes.size());
  for (size_t n = 0; n < loaded.rig().nodes.size(); ++n) {
    EXPECT_EQ(loaded.rig().nodes[n].name, w.model.rig().nodes[n].name);
    EXPECT_EQ(loaded.rig().nodes[n].parent, w.model.rig().nodes[n].parent);
    EXPECT_EQ(loaded.rig().nodes[n].bone, w.model.rig().nodes[n].bone);
  }
  Vertices a, b;
  w.model.rigNodeRest(w.db.meshes[kHeldOut][0], a);
  loaded.rigNodeRest(w.db.meshes[kHeldOut][0], b);
  EXPECT_EQ(a, b) << "the node regressor is kept exactly";
  // A model trained on a database without a rig has none, and says so.
  Database plain = w.db;
  plain.header.rig = {};
  BilinearOptions small;
  small.parts = 4;
  small.components_per_part = 4;
  const BilinearModel without = BilinearModel::learn(plain, small, {0, 1});
  EXPECT_FALSE(without.hasRig());
  EXPECT_ERROR_HAS(without.rigNodeRest(w.db.meshes[0][0], a), "no rig");
  // A file whose rig is broken is refused naming the file.
  ModelBytes bad = ModelBytes::parse(fileBytes(file));
  EXPECT_EQ(bad.version, kModelVersion);
  bad.header["rig"]["node_weights"].erase(0);
  std::ofstream(dir / "bad_rig.embodymd", std::ios::binary) << bad.bytes();
  expectLoadError(dir / "bad_rig.embodymd", "node_weights");
}

// --- PCA ----------------------------------------------------------------------------

// n x d samples of rank r plus small noise.
Eigen::MatrixXd lowRankSamples(int n, int d, int r, uint64_t seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd A(n, r), B(r, d), N(n, d);
  for (int i = 0; i < A.size(); ++i) A.data()[i] = normal(gen) * (1.0 + i % r);
  for (int i = 0; i < B.size(); ++i) B.data()[i] = normal(gen);
  for (int i = 0; i < N.size(); ++i) N.data()[i] = 0.01 * normal(gen);
  return A * B + N;
}

TEST(PcaTest, RandomisedMatchesExact) {
  const Eigen::MatrixXd X = lowRankSamples(400, 300, 12, 5);
  PcaOptions exact, randomised;
  exact.components = randomised.components = 10;
  exact.exact_limit = 1000;
  randomised.exact_limit = 10;
  const PcaResult a = principalComponents(X, exact), b = principalComponents(X, randomised);
  ASSERT_TRUE(a.exact);
  ASSERT_FALSE(b.exact);
  ASSERT_EQ(a.components(), 10);
  ASSERT_EQ(b.components(), 10);
  EXPECT_NEAR(a.total_variance, b.total_variance, 1e-9 * a.total_variance);
  for (int i = 0; i < 10; ++i) EXPECT_NEAR(a.variances(i), b.variances(i), 1e-6 * a.variances(0));
  // Same subspace: the singular values of A^T B (cosines of the principal angles) are 1.
  const Eigen::VectorXd cosines = (a.basis.transpose() * b.basis).jacobiSvd().singularValues();
  EXPECT_GT(cosines.minCoeff(), 1 - 1e-6);
  EXPECT_LT((b.basis.transpose() * b.basis - Eigen::MatrixXd::Identity(10, 10)).norm(), 1e-9);
  // Float samples give the same to float precision.
  const PcaResult c = principalComponents(Eigen::MatrixXf(X.cast<float>()), randomised);
  EXPECT_NEAR(c.explained(), b.explained(), 1e-5);
}

TEST(PcaTest, GramAndCovarianceAgreeAndCountsAreCapped) {
  const Eigen::MatrixXd wide = lowRankSamples(20, 200, 5, 7);  // Gram matrix (n < d)
  PcaOptions o;
  o.components = 50;
  const PcaResult g = principalComponents(wide, o);
  EXPECT_LE(g.components(), 20);
  EXPECT_NEAR(g.explained(), 1.0, 1e-9);  // rank <= 20: all of it
  const PcaResult c = principalComponents(Eigen::MatrixXd(wide.transpose()), o);  // covariance
  EXPECT_LE(c.components(), 20);
  EXPECT_NEAR(c.explained(), 1.0, 1e-9);
  // Zero samples: no components, explained 1 by convention.
  const PcaResult z = principalComponents(Eigen::MatrixXd(Eigen::MatrixXd::Zero(5, 8)), o);
  EXPECT_EQ(z.components(), 0);
  EXPECT_DOUBLE_EQ(z.explained(), 1.0);
  EXPECT_THROW(principalComponents(Eigen::MatrixXd(0, 3), o), Error);
  o.components = 0;
  EXPECT_THROW(principalComponents(wide, o), Error);
}

// --- parts --------------------------------------------------------------------------

// An n x m grid of quads in the xy-plane, two triangles each.
Triangles gridTriangles(int n, int m) {
  Triangles t(2 * n * m, 3);
  int k = 0;
  const auto id = [&](int i, int j) { return i * (m + 1) + j; };
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < m; ++j) {
      t.row(k++) << id(i, j), id(i + 1, j), id(i + 1, j + 1);
      t.row(k++) << id(i, j), id(i + 1, j + 1), id(i, j + 1);
    }
  }
  return t;
}

TEST(PartsTest, NeighboursOfAClosedMesh) {
  Triangles tet(4, 3);
  tet << 0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2;
  const auto nb = triangleNeighbours(tet);
  for (int k = 0; k < 4; ++k) {
    std::vector<int> seen(nb[k].begin(), nb[k].end());
    std::sort(seen.begin(), seen.end());
    std::vector<int> others;
    for (int o = 0; o < 4; ++o) {
      if (o != k) others.push_back(o);
    }
    EXPECT_EQ(seen, others) << "triangle " << k;
  }
  const auto grid = triangleNeighbours(gridTriangles(2, 2));
  int boundary = 0;
  for (const auto& n : grid) boundary += std::count(n.begin(), n.end(), -1);
  EXPECT_EQ(boundary, 8);  // the grid's boundary edges
}

TEST(PartsTest, ClustersAreConnectedAndFollowFeatures) {
  // A 20 x 40 grid whose triangles move in three bands (j < 13, 13..26, > 26) plus
  // noise; the two outer bands move alike, so k-means (k = 2) gives them one cluster,
  // which connectivity must split into two parts, and asking for 4 bisects the largest.
  const int n = 20, m = 40;
  const Triangles tris = gridTriangles(n, m);
  Eigen::MatrixXf features(tris.rows(), 8);
  std::mt19937_64 gen(3);
  std::normal_distribution<float> noise(0, 0.05f);
  for (int k = 0; k < tris.rows(); ++k) {
    const int j = (k / 2) % m;
    const float band = j < 13 || j > 26 ? 1.0f : -1.0f;
    for (int c = 0; c < 8; ++c) features(k, c) = band * (c % 2 ? 1 : -1) + noise(gen);
  }
  PartOptions o;
  o.parts = 2;
  std::vector<int> labels = clusterTriangles(features, tris, o);
  int count = *std::max_element(labels.begin(), labels.end()) + 1;
  EXPECT_EQ(count, 3);
  const auto nb = triangleNeighbours(tris);
  int components = 0;
  labelComponents(nb, labels, &components);
  EXPECT_EQ(components, count);            // each part one connected region
  for (int k = 0; k < tris.rows(); ++k) {  // bands separated
    const int j = (k / 2) % m;
    EXPECT_EQ(labels[k], labels[j < 13 ? 0 : j > 26 ? 2 * m - 1 : 40]) << k;
  }
  o.parts = 4;
  labels = clusterTriangles(features, tris, o);
  count = *std::max_element(labels.begin(), labels.end()) + 1;
  EXPECT_GE(count, 4);
  labelComponents(nb, labels, &components);
  EXPECT_EQ(components, count);
  EXPECT_THROW(clusterTriangles(features.topRows(5), tris, o), Error);
}

}  // namespace
}  // namespace embody
