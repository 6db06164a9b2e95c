// `embody train`: learn a bilinear model (model/bilinear_model.h) from a registered
// database, holding the last subjects out for `embody eval model`.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>

#include "apps/commands.h"
#include "apps/progress.h"
#include "core/error.h"
#include "model/bilinear_model.h"
#include "model/database.h"
#include "synth/default_models.h"

namespace embody::apps {

Command addTrainCommand(CLI::App& app) {
  auto* sub =
      app.add_subcommand("train", "Learn a bilinear pose/shape model from a registered database");
  struct Args {
    std::string database = defaultDatabasePath().string();
    std::string out;
    int hold_out = 10;
    BilinearOptions options;
    bool quiet = false;
  };
  auto args = std::make_shared<Args>();
  const std::map<std::string, ShapeDefinition> shapes{
      {"seed-mean", ShapeDefinition::kSeedMean},
      {"reference-pose", ShapeDefinition::kReferencePose}};
  const std::map<std::string, PoseFrame> frames{{"full", PoseFrame::kFull},
                                                {"deformation-only", PoseFrame::kDeformationOnly},
                                                {"none", PoseFrame::kNone}};
  const std::map<std::string, PoseSpace> spaces{{"global-pca", PoseSpace::kGlobalPca},
                                                {"part-pca", PoseSpace::kPartPca}};
  sub->add_option("--database", args->database, "Registered database (.embodydb)")
      ->capture_default_str();
  sub->add_option("--out", args->out, "Model file to write (.embodymd)")->required();
  sub->add_option("--hold-out", args->hold_out,
                  "Leave the database's last N subjects out of training (for `embody eval model`)")
      ->capture_default_str();
  sub->add_option("--shape", args->options.shape_definition, "Shape definition")
      ->transform(CLI::CheckedTransformer(shapes))
      ->default_str("reference-pose");
  sub->add_option("--pose-frame", args->options.pose_frame,
                  "Which pose residuals the shape rotation conjugates")
      ->transform(CLI::CheckedTransformer(frames))
      ->default_str("deformation-only");
  sub->add_option("--pose-space", args->options.pose_space, "Pose basis")
      ->transform(CLI::CheckedTransformer(spaces))
      ->default_str("part-pca");
  sub->add_option("--shape-components", args->options.shape_components)->capture_default_str();
  sub->add_option("--pose-components", args->options.pose_components,
                  "Components of the global pose PCA")
      ->capture_default_str();
  sub->add_option("--parts", args->options.parts, "Body parts of the part-wise pose PCA")
      ->capture_default_str();
  sub->add_option("--components-per-part", args->options.components_per_part)
      ->capture_default_str();
  sub->add_option("--rebuild-rigidity", args->options.rebuild_rigidity,
                  "Poisson rebuild weight scale for rigid triangles (0: area weights only)")
      ->capture_default_str();
  sub->add_option("--reference-pose", args->options.reference_pose,
                  "Pose the reference-pose shape is taken from")
      ->capture_default_str();
  sub->add_option("--seed", args->options.seed, "Clustering and randomised-PCA seed")
      ->capture_default_str();
  sub->add_flag("--quiet", args->quiet, "No progress bar");
  Command command;
  command.app = sub;
  command.run = [args] {
    const auto start = std::chrono::steady_clock::now();
    const Database db = readDatabase(args->database);
    const int N = static_cast<int>(db.header.subjects.size());
    if (args->hold_out < 0 || args->hold_out >= N) {
      throw Error("train: --hold-out " + std::to_string(args->hold_out) +
                  " must leave at least one of the " + std::to_string(N) + " subjects of " +
                  args->database + " to train on");
    }
    std::vector<int> subjects;
    for (int j = 0; j < N - args->hold_out; ++j) subjects.push_back(j);
    ProgressBar bar(!args->quiet);
    const BilinearModel model = BilinearModel::learn(
        db, args->options, subjects,
        [&](const char* stage, int done, int total) { bar.update(stage, done, total); });
    std::filesystem::path out(args->out);
    if (out.has_parent_path()) std::filesystem::create_directories(out.parent_path());
    model.save(out);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf(
        "wrote %s: %s / %s / %s, %d subjects trained (%d held out), %d vertices, "
        "%d shape components (%.1f %% of variance), %d parts, %d pose components (%.1f %%); %.1f "
        "s\n",
        args->out.c_str(), shapeDefinitionName(model.options().shape_definition),
        poseFrameName(model.options().pose_frame), poseSpaceName(model.options().pose_space),
        static_cast<int>(subjects.size()), args->hold_out, model.vertexCount(),
        model.shapeComponentCount(), 100 * model.shapeExplainedVariance(), model.partCount(),
        model.poseComponentCount(), 100 * model.poseExplainedVariance(), seconds);
    return 0;
  };
  return command;
}

}  // namespace embody::apps
