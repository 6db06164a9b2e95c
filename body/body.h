// Bodies of any shape in any pose from the MakeHuman assets: MakeHuman's macro modifiers
// blended exactly as MakeHuman blends its macrodetails targets, regional modifiers,
// the skeleton fitted to the shaped body, and linear blend skinning.
// Metres; y up, the body faces +z, its left is +x.
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "body/makehuman.h"

namespace embody {

// MakeHuman's macro variables, each in [0, 1]; the defaults are MakeHuman's.
// gender: 0 female .. 1 male. age: 0 = 1 year, 0.1875 = 11, 0.5 = 25, 1 = 90 years.
// muscle, weight: 0.5 average. height: 0.5 average for the age/gender. proportions: 0.5
// regular, 1 ideal, 0 uncommon. The three ethnic weights are normalised to sum to 1.
struct MacroParameters {
  double gender = 0.5;
  double age = 0.5;
  double muscle = 0.5;
  double weight = 0.5;
  double height = 0.5;
  double proportions = 0.5;
  double african = 1.0 / 3.0;
  double asian = 1.0 / 3.0;
  double caucasian = 1.0 / 3.0;
  double breast_size = 0.5;  // female breast cup, 0.5 average
  double breast_firmness = 0.5;
  void Check() const;  // throws embody::Error on a value outside [0, 1]

  static double ageInYears(double age);
  static double ageFromYears(double years);
};

struct ShapeParameters {
  MacroParameters macro;
  // Regional modifiers by name "group/target" with value in [-1, 1]: -1 applies the
  // "min" target fully, +1 the "max" one, e.g. "torso/torso-scale-depth" (decr|incr),
  // "stomach/stomach-pregnant", "hip/hip-scale-horiz", "armslegs/l-upperarm-scale-horiz".
  std::map<std::string, double> modifiers;
};

// The (target row, weight) pairs a shape applies. Throws on an unknown modifier.
std::vector<std::pair<int, double>> targetWeights(const Targets& targets,
                                                  const ShapeParameters& shape);
// The names of the regional modifiers the package defines (group/target).
std::vector<std::string> regionalModifierNames(const MakehumanData& data);

// The base mesh plus the weighted targets (all 19158 vertices); no target, the base mesh.
Vertices applyTargets(const MakehumanData& data,
                      const std::vector<std::pair<int, double>>& weights);

// All 19158 vertices of the shaped, unposed body (body and helpers).
Vertices shapeVertices(const MakehumanData& data, const ShapeParameters& shape);

// A shaped body with its skeleton, ready to pose.
struct ShapedBody {
  Vertices rest_vertices;  // #V x 3, metres, rest (A) pose, MakeHuman's placement
  Vertices joint_rest;     // #nodes x 3, skeleton fitted to the body
};
ShapedBody shapeBody(const MakehumanData& data, const ShapeParameters& shape);

// Global transforms of every skeleton node for a pose: node_from_rest[n] maps rest
// positions to posed positions for points that move rigidly with node n.
std::vector<Eigen::Isometry3d> skinningTransforms(const Skeleton& skeleton,
                                                  const Vertices& joint_rest, const BodyPose& pose);

// Posed positions of points with the given skin weights (linear blend skinning).
// `rest_points` and `skin` have one row per point. `out` is resized as needed.
void skinPoints(const Vertices& rest_points, const SkinWeights& skin,
                const std::vector<Eigen::Isometry3d>& transforms, Vertices& out);

// The skin weights of a subset of points (e.g. the tracking mesh's vertices), so posing
// a low-resolution mesh skins only its own vertices.
SkinWeights selectSkin(const SkinWeights& skin, const std::vector<int>& points);

// Posed vertices of a shaped body (all vertices, helpers included).
Vertices poseBody(const MakehumanData& data, const ShapedBody& body, const BodyPose& pose);

// Posed joint positions (#nodes x 3).
Vertices poseJoints(const std::vector<Eigen::Isometry3d>& transforms, const Vertices& joint_rest);

}  // namespace embody
