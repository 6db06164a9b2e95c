#include "body/body.h"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"

namespace embody {
namespace {

// MakeHuman's piecewise-linear split of a [0, 1] variable into min/average/max weights.
struct ThreeWay {
  double min, average, max;
};
ThreeWay threeWay(double x) {
  const double lo = std::max(0.0, 1.0 - 2.0 * x);
  const double hi = std::max(0.0, 2.0 * x - 1.0);
  return {lo, 1.0 - lo - hi, hi};
}

// Weight of every token a macro target name is built from ("female", "young", ...).
std::map<std::string, double> macroTokenValues(const MacroParameters& m) {
  std::map<std::string, double> v;
  const double ethnic_sum = m.african + m.asian + m.caucasian;
  const double norm = ethnic_sum > 0 ? 1.0 / ethnic_sum : 1.0 / 3.0;
  v["african"] = ethnic_sum > 0 ? m.african * norm : norm;
  v["asian"] = ethnic_sum > 0 ? m.asian * norm : norm;
  v["caucasian"] = ethnic_sum > 0 ? m.caucasian * norm : norm;
  v["universal"] = 1.0;
  v["female"] = 1.0 - m.gender;
  v["male"] = m.gender;
  // Age: 0 -> baby (1 y), 0.1875 -> child (11 y), 0.5 -> young (25 y), 1 -> old (90 y).
  if (m.age < 0.5) {
    v["old"] = 0.0;
    v["baby"] = std::max(0.0, 1.0 - m.age / 0.1875);
    v["young"] = std::max(0.0, (m.age - 0.1875) / (0.5 - 0.1875));
    v["child"] = std::max(0.0, std::min(1.0, m.age / 0.1875) - v["young"]);
  } else {
    v["baby"] = v["child"] = 0.0;
    v["old"] = std::max(0.0, 2.0 * m.age - 1.0);
    v["young"] = 1.0 - v["old"];
  }
  const ThreeWay muscle = threeWay(m.muscle), weight = threeWay(m.weight);
  v["minmuscle"] = muscle.min;
  v["averagemuscle"] = muscle.average;
  v["maxmuscle"] = muscle.max;
  v["minweight"] = weight.min;
  v["averageweight"] = weight.average;
  v["maxweight"] = weight.max;
  const ThreeWay height = threeWay(m.height), proportions = threeWay(m.proportions);
  v["minheight"] = height.min;
  v["maxheight"] = height.max;
  v["uncommonproportions"] = proportions.min;
  v["idealproportions"] = proportions.max;
  const ThreeWay cup = threeWay(m.breast_size);
  v["mincup"] = cup.min;
  v["averagecup"] = cup.average;
  v["maxcup"] = cup.max;
  v["minfirmness"] = 1.0 - m.breast_firmness;
  v["maxfirmness"] = m.breast_firmness;
  return v;
}

bool isMacroTarget(const std::string& name) {
  return name.starts_with("macrodetails/") ||
         (name.starts_with("breast/") &&
          (name.find("female-") != std::string::npos || name.find("/male-") != std::string::npos));
}

// Product of the token values of a macro target, or -1 if a token is not a macro one.
double macroWeight(const std::string& name, const std::map<std::string, double>& values) {
  const std::string leaf = name.substr(name.rfind('/') + 1);
  double weight = 1.0;
  std::stringstream tokens(leaf);
  std::string token;
  while (std::getline(tokens, token, '-')) {
    const auto it = values.find(token);
    if (it == values.end()) return -1.0;
    weight *= it->second;
  }
  return weight;
}

struct RegionalModifier {
  int min_row = -1;  // target applied for negative values (or -1)
  int max_row = -1;  // target applied for positive values
};

// "group/target-min|max" (or "group/target" for one-sided) -> rows, from
// modeling_modifiers.json. Read once per package root.
const std::map<std::string, RegionalModifier>& regionalModifiers(const MakehumanData& data) {
  static std::map<std::string, std::map<std::string, RegionalModifier>> cache;
  auto& modifiers = cache[data.root().string()];
  if (!modifiers.empty()) return modifiers;
  const auto file = data.root() / "src/json/modifiers/modeling_modifiers.json";
  std::ifstream in(file);
  if (!in) throw Error("cannot open " + file.string());
  nlohmann::json groups;
  try {
    groups = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw Error("corrupt JSON in " + file.string() + ": " + e.what());
  }
  for (const auto& group : groups) {
    const std::string g = group.value("group", "");
    if (g.starts_with("macrodetails")) continue;
    for (const auto& m : group.value("modifiers", nlohmann::json::array())) {
      if (!m.contains("target")) continue;  // macro variables (breast size) are handled above
      const std::string target = m["target"].get<std::string>();
      RegionalModifier modifier;
      std::string name;
      if (m.contains("min") && m.contains("max")) {
        const std::string lo = m["min"].get<std::string>(), hi = m["max"].get<std::string>();
        name = g + "/" + target + "-" + lo + "|" + hi;
        modifier.min_row = data.targets.find(g + "/" + target + "-" + lo);
        modifier.max_row = data.targets.find(g + "/" + target + "-" + hi);
        if (modifier.min_row < 0 || modifier.max_row < 0) continue;
      } else {
        name = g + "/" + target;
        modifier.max_row = data.targets.find(name);
        if (modifier.max_row < 0) continue;
      }
      modifiers[name] = modifier;
    }
  }
  return modifiers;
}

}  // namespace

void MacroParameters::Check() const {
  const std::pair<const char*, double> values[] = {{"gender", gender},
                                                   {"age", age},
                                                   {"muscle", muscle},
                                                   {"weight", weight},
                                                   {"height", height},
                                                   {"proportions", proportions},
                                                   {"african", african},
                                                   {"asian", asian},
                                                   {"caucasian", caucasian},
                                                   {"breast_size", breast_size},
                                                   {"breast_firmness", breast_firmness}};
  for (const auto& [name, value] : values) {
    if (!(value >= 0.0 && value <= 1.0)) {
      throw Error(std::string("macro parameter '") + name + "' = " + std::to_string(value) +
                  " is outside [0, 1]");
    }
  }
}

double MacroParameters::ageInYears(double age) {
  if (age < 0.1875) return 1.0 + age / 0.1875 * 10.0;
  if (age < 0.5) return 11.0 + (age - 0.1875) / (0.5 - 0.1875) * 14.0;
  return 25.0 + (age - 0.5) / 0.5 * 65.0;
}

double MacroParameters::ageFromYears(double years) {
  if (years < 11.0) return std::max(0.0, (years - 1.0) / 10.0 * 0.1875);
  if (years < 25.0) return 0.1875 + (years - 11.0) / 14.0 * (0.5 - 0.1875);
  return std::min(1.0, 0.5 + (years - 25.0) / 65.0 * 0.5);
}

std::vector<std::pair<int, double>> targetWeights(const Targets& targets,
                                                  const ShapeParameters& shape) {
  shape.macro.Check();
  std::vector<std::pair<int, double>> weights;
  const auto values = macroTokenValues(shape.macro);
  for (size_t row = 0; row < targets.names.size(); ++row) {
    if (!isMacroTarget(targets.names[row])) continue;
    const double w = macroWeight(targets.names[row], values);
    if (w > 0.0) weights.emplace_back(static_cast<int>(row), w);
  }
  return weights;
}

std::vector<std::string> regionalModifierNames(const MakehumanData& data) {
  std::vector<std::string> names;
  for (const auto& [name, modifier] : regionalModifiers(data)) names.push_back(name);
  return names;
}

Vertices shapeVertices(const MakehumanData& data, const ShapeParameters& shape) {
  auto weights = targetWeights(data.targets, shape);
  const auto& modifiers = regionalModifiers(data);
  for (const auto& [name, value] : shape.modifiers) {
    const auto it = modifiers.find(name);
    if (it == modifiers.end()) {
      throw Error("unknown modifier '" + name + "' (names are group/target-min|max, e.g. " +
                  "torso/torso-scale-depth-decr|incr; see `embody info --modifiers`)");
    }
    if (!(value >= -1.0 && value <= 1.0)) {
      throw Error("modifier '" + name + "' = " + std::to_string(value) + " is outside [-1, 1]");
    }
    if (value < 0 && it->second.min_row >= 0) weights.emplace_back(it->second.min_row, -value);
    if (value > 0) weights.emplace_back(it->second.max_row, value);
  }
  return applyTargets(data, weights);
}

Vertices applyTargets(const MakehumanData& data,
                      const std::vector<std::pair<int, double>>& weights) {
  Vertices vertices = data.mesh.vertices;
  double* out = vertices.data();  // row-major: x0 y0 z0 x1 ...
  const size_t n = static_cast<size_t>(vertices.size());
  for (const auto& [row, weight] : weights) {
    if (row < 0 || row >= static_cast<int>(data.targets.names.size())) {
      throw Error("target row " + std::to_string(row) + " out of range");
    }
    if (weight == 0.0) continue;
    const int16_t* offsets = data.targets.data.data() + static_cast<size_t>(row) * n;
    const double scale = weight * 1e-3 * kMakehumanUnitM;
    for (size_t i = 0; i < n; ++i) out[i] += scale * offsets[i];
  }
  return vertices;
}

ShapedBody shapeBody(const MakehumanData& data, const ShapeParameters& shape) {
  ShapedBody body;
  body.rest_vertices = shapeVertices(data, shape);
  body.joint_rest = data.skeleton.jointPositions(body.rest_vertices);
  return body;
}

std::vector<Eigen::Isometry3d> skinningTransforms(const Skeleton& skeleton,
                                                  const Vertices& joint_rest,
                                                  const BodyPose& pose) {
  if (pose.bone_rotations.size() != skeleton.bones.size()) {
    throw Error("pose has " + std::to_string(pose.bone_rotations.size()) +
                " bone rotations, the skeleton " + std::to_string(skeleton.bones.size()));
  }
  const size_t n = skeleton.nodes.size();
  std::vector<Eigen::Isometry3d> global(n), skinning(n);
  for (size_t i = 0; i < n; ++i) {
    const Skeleton::Node& node = skeleton.nodes[i];
    const Eigen::Vector3d p = joint_rest.row(i).transpose();
    Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
    if (node.parent < 0) {
      local.translation() = p + pose.root_offset_m;
    } else {
      local.translation() = p - joint_rest.row(node.parent).transpose();
    }
    if (node.bone >= 0) local.linear() = pose.bone_rotations[node.bone].toRotationMatrix();
    global[i] = node.parent < 0 ? local : global[node.parent] * local;
    skinning[i] = global[i] * Eigen::Translation3d(-p);
  }
  return skinning;
}

void skinPoints(const Vertices& rest_points, const SkinWeights& skin,
                const std::vector<Eigen::Isometry3d>& transforms, Vertices& out) {
  if (skin.size() != rest_points.rows()) {
    throw Error("skin weights for " + std::to_string(skin.size()) + " points, given " +
                std::to_string(rest_points.rows()));
  }
  out.resize(rest_points.rows(), 3);
  for (int p = 0; p < rest_points.rows(); ++p) {
    Eigen::Matrix<double, 3, 4> blend = Eigen::Matrix<double, 3, 4>::Zero();
    double total = 0.0;
    for (int k = skin.offset[p]; k < skin.offset[p + 1]; ++k) {
      blend += skin.weight[k] * transforms[skin.node[k]].matrix().topRows<3>();
      total += skin.weight[k];
    }
    const Eigen::Vector3d x = rest_points.row(p).transpose();
    if (total <= 0.0) {
      out.row(p) = x.transpose();  // unweighted points stay put
      continue;
    }
    out.row(p) = ((blend.leftCols<3>() * x + blend.col(3)) / total).transpose();
  }
}

SkinWeights selectSkin(const SkinWeights& skin, const std::vector<int>& points) {
  SkinWeights subset;
  for (int p : points) {
    if (p < 0 || p >= skin.size())
      throw Error("selectSkin: point " + std::to_string(p) + " out of range");
    for (int k = skin.offset[p]; k < skin.offset[p + 1]; ++k) {
      subset.node.push_back(skin.node[k]);
      subset.weight.push_back(skin.weight[k]);
    }
    subset.offset.push_back(static_cast<int>(subset.node.size()));
  }
  return subset;
}

Vertices poseBody(const MakehumanData& data, const ShapedBody& body, const BodyPose& pose) {
  Vertices posed;
  skinPoints(body.rest_vertices, data.mesh.skin,
             skinningTransforms(data.skeleton, body.joint_rest, pose), posed);
  return posed;
}

Vertices poseJoints(const std::vector<Eigen::Isometry3d>& transforms, const Vertices& joint_rest) {
  Vertices posed(joint_rest.rows(), 3);
  for (int i = 0; i < joint_rest.rows(); ++i) {
    posed.row(i) = (transforms[i] * Eigen::Vector3d(joint_rest.row(i).transpose())).transpose();
  }
  return posed;
}

}  // namespace embody
