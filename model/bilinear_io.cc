// BilinearModel::save and load: the "EMBODYMD" file (docs/bilinear-model.md has the
// layout), little-endian through core/binary_io.h, FNV-1a hash at the end.
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/binary_io.h"
#include "core/error.h"
#include "model/bilinear_model_internal.h"

namespace embody {
namespace {

using json = nlohmann::json;
using bilinear::kShapeDims;
using bilinear::ModelState;

constexpr FormatTag kModelTag{"EMBODYMD", kModelVersion, "embody model", 2};

template <typename E>
E enumFromName(const std::string& name, std::initializer_list<E> values, const char* (*namer)(E),
               const std::string& what) {
  for (E v : values) {
    if (name == namer(v)) return v;
  }
  throw Error(what + ": unknown value '" + name + "'");
}

json optionsJson(const BilinearOptions& o) {
  return {{"shape_definition", shapeDefinitionName(o.shape_definition)},
          {"pose_frame", poseFrameName(o.pose_frame)},
          {"pose_space", poseSpaceName(o.pose_space)},
          {"shape_components", o.shape_components},
          {"pose_components", o.pose_components},
          {"parts", o.parts},
          {"components_per_part", o.components_per_part},
          {"part_position_weight", o.part_position_weight},
          {"reference_pose", o.reference_pose},
          {"rebuild_rigidity", o.rebuild_rigidity},
          {"seed", o.seed}};
}

// The JSON header, its keys in the order nlohmann::json sorts them.
std::string headerText(const ModelState& m) {
  json header;
  header["options"] = optionsJson(m.options);
  header["resolution"] = m.resolution;
  header["vertex_count"] = m.template_vertices.rows();
  header["triangle_count"] = m.F();
  header["core_triangle_count"] = m.core.size();
  header["pose_dims"] = m.pose_dims;
  header["shape_components"] = m.shape_basis.cols();
  header["part_count"] = m.parts.size();
  std::vector<int> part_components, part_triangles;
  std::vector<double> part_total;
  for (const auto& part : m.parts) {
    part_components.push_back(static_cast<int>(part.basis.cols()));
    part_triangles.push_back(static_cast<int>(part.triangles.size()));
    part_total.push_back(part.total_variance);
  }
  header["part_components"] = part_components;
  header["part_triangles"] = part_triangles;
  header["part_total_variance"] = part_total;
  header["shape_total_variance"] = m.shape_total_variance;
  header["rebuild_weights"] = !m.rebuild_weight.empty();
  header["bone_names"] = m.bone_names;
  header["pose_names"] = m.pose_names;
  header["training_subjects"] = m.training_subjects;
  header["markers"] = {{"head_top", m.markers.head_top},     {"left_hand", m.markers.left_hand},
                       {"right_hand", m.markers.right_hand}, {"left_foot", m.markers.left_foot},
                       {"right_foot", m.markers.right_foot}, {"pelvis", m.markers.pelvis}};
  header["measurement_regressor"] = m.measurements.toJson();
  std::vector<int> keypoint_counts;
  for (const auto& w : m.keypoints.weights) keypoint_counts.push_back(static_cast<int>(w.size()));
  header["keypoint_names"] = m.keypoints.names;
  header["keypoint_weight_counts"] = keypoint_counts;
  if (m.rig.empty()) {
    header["rig"] = nullptr;
  } else {
    header["rig"] = rigToJson(m.rig);
    header["rig"]["node_weights"] = m.rig_nodes.weights;  // [[vertex, weight], ...] per node
  }
  return header.dump();
}

// The arrays after the header, in the file's order.
void putArrays(const ModelState& m, ByteWriter& w) {
  const int V = static_cast<int>(m.template_vertices.rows()), F = m.F();
  w.putArray(m.template_vertices.data(), static_cast<size_t>(V) * 3);  // row-major
  w.putArray(m.triangles.data(), static_cast<size_t>(F) * 3);
  std::vector<int32_t> full(V, -1);
  for (int v = 0; v < V && v < static_cast<int>(m.full_vertex.size()); ++v)
    full[v] = m.full_vertex[v];
  w.putArray(full.data(), full.size());
  w.putArray(m.triangle_part.data(), m.triangle_part.size());
  w.putArray(m.core.data(), m.core.size());
  w.putArray(m.shape_mean.data(), m.shape_mean.size());
  w.putArray(m.shape_basis.data(), m.shape_basis.size());  // column-major
  w.putArray(m.shape_variances.data(), m.shape_variances.size());
  w.putArray(m.pose_centre.data(), m.pose_centre.size());
  for (const auto& part : m.parts) {
    w.putArray(part.basis.data(), part.basis.size());
    w.putArray(part.variances.data(), part.variances.size());
  }
  w.putArray(m.rebuild_weight.data(), m.rebuild_weight.size());
  for (const auto& weights : m.keypoints.weights) {
    for (const auto& [v, x] : weights) w.put<int32_t>(v);
    for (const auto& [v, x] : weights) w.put<double>(x);
  }
}

// The counts the header declares; the arrays are read against them.
struct HeaderCounts {
  int V = 0, F = 0, C = 0, Ks = 0, K = 0;
  std::vector<int> part_components, part_triangles;
  std::vector<double> part_total;
  bool rebuild_weights = false;
  std::vector<int> keypoint_counts;  // version 3: weights per keypoint
};

BilinearOptions parseOptions(const json& o, const std::string& what) {
  BilinearOptions opt;
  opt.shape_definition =
      enumFromName<ShapeDefinition>(o.at("shape_definition").get<std::string>(),
                                    {ShapeDefinition::kSeedMean, ShapeDefinition::kReferencePose},
                                    shapeDefinitionName, what + ": options.shape_definition");
  opt.pose_frame =
      enumFromName<PoseFrame>(o.at("pose_frame").get<std::string>(),
                              {PoseFrame::kFull, PoseFrame::kDeformationOnly, PoseFrame::kNone},
                              poseFrameName, what + ": options.pose_frame");
  opt.pose_space = enumFromName<PoseSpace>(o.at("pose_space").get<std::string>(),
                                           {PoseSpace::kGlobalPca, PoseSpace::kPartPca},
                                           poseSpaceName, what + ": options.pose_space");
  opt.shape_components = o.at("shape_components").get<int>();
  opt.pose_components = o.at("pose_components").get<int>();
  opt.parts = o.at("parts").get<int>();
  opt.components_per_part = o.at("components_per_part").get<int>();
  opt.part_position_weight = o.at("part_position_weight").get<double>();
  opt.reference_pose = o.at("reference_pose").get<std::string>();
  opt.rebuild_rigidity = o.at("rebuild_rigidity").get<double>();
  opt.seed = o.at("seed").get<uint64_t>();
  return opt;
}

// The header's fields into m and the counts; json errors become "header field" errors.
HeaderCounts parseHeader(const json& header, uint32_t version, const std::string& what,
                         ModelState& m) {
  HeaderCounts n;
  try {
    if (version >= 3) {
      m.keypoints.names = header.at("keypoint_names").get<std::vector<std::string>>();
      n.keypoint_counts = header.at("keypoint_weight_counts").get<std::vector<int>>();
    }
    m.options = parseOptions(header.at("options"), what);
    m.resolution = header.at("resolution").get<std::string>();
    m.bone_names = header.at("bone_names").get<std::vector<std::string>>();
    m.pose_names = header.at("pose_names").get<std::vector<std::string>>();
    m.training_subjects = header.at("training_subjects").get<std::vector<int>>();
    const json& mk = header.at("markers");
    m.markers = {mk.at("head_top").get<int>(),   mk.at("left_hand").get<int>(),
                 mk.at("right_hand").get<int>(), mk.at("left_foot").get<int>(),
                 mk.at("right_foot").get<int>(), mk.at("pelvis").get<int>()};
    n.V = header.at("vertex_count").get<int>();
    n.F = header.at("triangle_count").get<int>();
    n.C = header.at("core_triangle_count").get<int>();
    m.pose_dims = header.at("pose_dims").get<int>();
    n.Ks = header.at("shape_components").get<int>();
    n.K = header.at("part_count").get<int>();
    n.part_components = header.at("part_components").get<std::vector<int>>();
    n.part_triangles = header.at("part_triangles").get<std::vector<int>>();
    n.part_total = header.at("part_total_variance").get<std::vector<double>>();
    m.shape_total_variance = header.at("shape_total_variance").get<double>();
    n.rebuild_weights = header.at("rebuild_weights").get<bool>();
    if (version >= 4 && !header.at("rig").is_null()) {
      const int V = header.at("vertex_count").get<int>();
      m.rig = rigFromJson(header.at("rig"), V, static_cast<int>(m.bone_names.size()), what);
      m.rig_nodes.weights = header.at("rig")
                                .at("node_weights")
                                .get<std::vector<std::vector<std::pair<int, double>>>>();
      for (const SkeletonRig::Node& node : m.rig.nodes)
        m.rig_nodes.names.push_back(nodeKeypointName(node.name));
      if (m.rig_nodes.weights.size() != m.rig.nodes.size())
        throw Error(what + ": the rig has " + std::to_string(m.rig.nodes.size()) + " nodes and " +
                    std::to_string(m.rig_nodes.weights.size()) + " node_weights");
      m.rig_nodes.check(V, what + ": rig.node_weights");
    }
    if (header.contains("measurement_regressor")) {
      try {
        m.measurements = MeasurementRegressor::fromJson(header.at("measurement_regressor"));
      } catch (const Error& e) {
        throw Error(what + ": measurement_regressor: " + e.what());
      }
    }
  } catch (const json::exception& e) {
    throw Error(what + ": header field: " + e.what());
  }
  return n;
}

// The stored options and the counts agree with each other.
void checkHeader(const ModelState& m, const HeaderCounts& n, const std::string& what) {
  if (!m.measurements.empty() && m.measurements.inputSize() != n.Ks) {
    throw Error(what + ": the measurement regressor takes " +
                std::to_string(m.measurements.inputSize()) + " coefficients, the model has " +
                std::to_string(n.Ks));
  }
  if (n.V <= 0 || n.F <= 0 || n.C <= 0 || n.C > n.F || n.Ks < 0 || n.K <= 0 ||
      static_cast<int>(n.part_components.size()) != n.K ||
      static_cast<int>(n.part_triangles.size()) != n.K ||
      static_cast<int>(n.part_total.size()) != n.K ||
      m.pose_dims != bilinear::poseDims(m.options.pose_frame)) {
    throw Error(what + ": inconsistent header (counts or pose_dims)");
  }
  try {
    m.options.Check();
  } catch (const Error& e) {
    throw Error(what + ": stored options: " + e.what());
  }
  if (n.keypoint_counts.size() != m.keypoints.names.size()) {
    throw Error(what + ": inconsistent header (" + std::to_string(m.keypoints.names.size()) +
                " keypoint names, " + std::to_string(n.keypoint_counts.size()) +
                " keypoint weight counts)");
  }
  for (size_t k = 0; k < n.keypoint_counts.size(); ++k) {
    if (n.keypoint_counts[k] < 1 || n.keypoint_counts[k] > n.V) {
      throw Error(what + ": inconsistent header (keypoint '" + m.keypoints.names[k] + "' has " +
                  std::to_string(n.keypoint_counts[k]) + " weights, 1 to " + std::to_string(n.V) +
                  " allowed)");
    }
  }
  // At most the stored component counts (fewer when there were fewer samples).
  const int pose_limit = m.options.pose_space == PoseSpace::kGlobalPca
                             ? m.options.pose_components
                             : m.options.components_per_part;
  if (n.Ks > m.options.shape_components) {
    throw Error(what + ": inconsistent header (" + std::to_string(n.Ks) +
                " shape components, the stored options ask for at most " +
                std::to_string(m.options.shape_components) + ")");
  }
  for (int q = 0; q < n.K; ++q) {
    if (n.part_components[q] > pose_limit) {
      throw Error(what + ": inconsistent header (part " + std::to_string(q) + " has " +
                  std::to_string(n.part_components[q]) +
                  " components, the stored options ask for at most " + std::to_string(pose_limit) +
                  ")");
    }
  }
}

// The size the header implies, then the hash: a short file is "truncated", a wrong
// byte "corrupt", before any field is read.
void checkSizeAndHash(const std::string& data, uint64_t header_end, int pose_dims,
                      const HeaderCounts& n, const std::string& what) {
  uint64_t expected = header_end;
  expected += 8ull * 3 * n.V + 4ull * 3 * n.F + 4ull * n.V + 4ull * n.F + 4ull * n.C;
  expected += 8ull * kShapeDims * n.F * (1 + static_cast<uint64_t>(n.Ks)) + 8ull * n.Ks;
  expected += 8ull * pose_dims * n.F;
  int64_t triangle_sum = 0;
  for (int q = 0; q < n.K; ++q) {
    if (n.part_components[q] < 0 || n.part_triangles[q] <= 0) {
      throw Error(what + ": inconsistent header (part " + std::to_string(q) + ")");
    }
    triangle_sum += n.part_triangles[q];
    expected +=
        8ull * (static_cast<uint64_t>(pose_dims) * n.part_triangles[q] + 1) * n.part_components[q];
  }
  if (n.rebuild_weights) expected += 8ull * n.F;
  for (int count : n.keypoint_counts) expected += 12ull * count;  // int32 vertex, float64 weight
  expected += 8;                                                  // the hash
  if (triangle_sum != n.F) throw Error(what + ": inconsistent header (part sizes)");
  if (data.size() < expected) {
    throw Error(what + ": truncated (" + std::to_string(data.size()) + " bytes, the header needs " +
                std::to_string(expected) + ")");
  }
  if (data.size() > expected) {
    throw Error(what + ": " + std::to_string(data.size() - expected) +
                " unexpected bytes after the model");
  }
  uint64_t stored;
  std::memcpy(&stored, data.data() + data.size() - 8, 8);
  if (fnv1a(data.data(), data.size() - 8) != stored) {
    throw Error(what + ": corrupt (content hash mismatch)");
  }
}

// The arrays up to the parts' bases.
void readMeshArrays(ByteReader& r, const HeaderCounts& n, ModelState& m) {
  const int F = n.F;
  m.template_vertices.resize(n.V, 3);
  r.getArray(m.template_vertices.data(), static_cast<size_t>(n.V) * 3, "template vertices");
  m.triangles.resize(F, 3);
  r.getArray(m.triangles.data(), static_cast<size_t>(F) * 3, "triangles");
  m.full_vertex.resize(n.V);
  r.getArray(m.full_vertex.data(), n.V, "full_vertex");
  m.triangle_part.resize(F);
  r.getArray(m.triangle_part.data(), F, "triangle parts");
  m.core.resize(n.C);
  r.getArray(m.core.data(), n.C, "core triangles");
  m.shape_mean.resize(kShapeDims * F);
  r.getArray(m.shape_mean.data(), m.shape_mean.size(), "shape mean");
  m.shape_basis.resize(kShapeDims * F, n.Ks);
  r.getArray(m.shape_basis.data(), m.shape_basis.size(), "shape basis");
  m.shape_variances.resize(n.Ks);
  r.getArray(m.shape_variances.data(), n.Ks, "shape variances");
  m.pose_centre.resize(static_cast<Eigen::Index>(m.pose_dims) * F);
  r.getArray(m.pose_centre.data(), m.pose_centre.size(), "pose centre");
}

// The parts (their triangles checked against the header), their bases, the rebuild
// weights; then the indices and the markers.
void readParts(ByteReader& r, const HeaderCounts& n, const std::string& what, ModelState& m) {
  m.parts.assign(n.K, {});
  for (int k = 0; k < n.F; ++k) {
    if (m.triangles.row(k).minCoeff() < 0 || m.triangles.row(k).maxCoeff() >= n.V) {
      throw Error(what + ": triangle " + std::to_string(k) + " has a vertex index out of range");
    }
    if (m.triangle_part[k] < 0 || m.triangle_part[k] >= n.K) {
      throw Error(what + ": triangle " + std::to_string(k) + " has a part out of range");
    }
    m.parts[m.triangle_part[k]].triangles.push_back(k);
  }
  for (int c : m.core) {
    if (c < 0 || c >= n.F) throw Error(what + ": a core triangle is out of range");
  }
  for (int q = 0; q < n.K; ++q) {
    auto& part = m.parts[q];
    if (static_cast<int>(part.triangles.size()) != n.part_triangles[q]) {
      throw Error(what + ": part " + std::to_string(q) + " has " +
                  std::to_string(part.triangles.size()) + " triangles, the header says " +
                  std::to_string(n.part_triangles[q]));
    }
    part.basis.resize(m.pose_dims * static_cast<Eigen::Index>(part.triangles.size()),
                      n.part_components[q]);
    r.getArray(part.basis.data(), part.basis.size(), "pose basis");
    part.variances.resize(n.part_components[q]);
    r.getArray(part.variances.data(), n.part_components[q], "pose variances");
    part.total_variance = n.part_total[q];
  }
  if (n.rebuild_weights) {
    m.rebuild_weight.resize(n.F);
    r.getArray(m.rebuild_weight.data(), n.F, "rebuild weights");
  }
}

// The keypoint regressor's weights (version 3), checked: vertices in range and
// increasing, weights >= 0 summing to 1.
void readKeypoints(ByteReader& r, const HeaderCounts& n, const std::string& what, ModelState& m) {
  m.keypoints.weights.assign(n.keypoint_counts.size(), {});
  std::vector<int32_t> vertices;
  std::vector<double> weights;
  for (size_t k = 0; k < n.keypoint_counts.size(); ++k) {
    vertices.resize(n.keypoint_counts[k]);
    weights.resize(n.keypoint_counts[k]);
    r.getArray(vertices.data(), vertices.size(), "keypoint vertices");
    r.getArray(weights.data(), weights.size(), "keypoint weights");
    for (size_t i = 0; i < vertices.size(); ++i)
      m.keypoints.weights[k].emplace_back(vertices[i], weights[i]);
  }
  m.keypoints.check(n.V, what);
}

}  // namespace

void BilinearModel::save(const std::filesystem::path& file) const {
  const ModelState& m = *impl_;
  const std::string text = headerText(m);
  ByteWriter w;
  w.putTag(kModelTag);
  w.put<uint32_t>(static_cast<uint32_t>(text.size()));
  w.putBytes(text);
  putArrays(m, w);
  const uint64_t hash = fnv1a(w.buffer().data(), w.buffer().size());
  w.put<uint64_t>(hash);

  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  if (!out) throw Error("model file " + file.string() + ": cannot open for writing");
  out.write(w.buffer().data(), static_cast<std::streamsize>(w.buffer().size()));
  out.close();
  if (!out) throw Error("model file " + file.string() + ": write failed");
}

BilinearModel BilinearModel::load(const std::filesystem::path& file) {
  const std::string what = "model file " + file.string();
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error(what + ": cannot open");
  const std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ByteReader r(data, what);
  const uint32_t version = r.getTag(kModelTag);
  const uint32_t header_bytes = r.get<uint32_t>("header size");
  const std::string text = r.getBytes(header_bytes, "JSON header");
  json header;
  try {
    header = json::parse(text);
  } catch (const std::exception& e) {
    throw Error(what + ": bad JSON header: " + e.what());
  }

  BilinearModel model;
  ModelState& m = *model.impl_;
  const HeaderCounts n = parseHeader(header, version, what, m);
  checkHeader(m, n, what);
  checkSizeAndHash(data, r.pos(), m.pose_dims, n, what);
  readMeshArrays(r, n, m);
  readParts(r, n, what, m);
  readKeypoints(r, n, what, m);
  if (r.pos() + 8 != data.size()) {
    throw Error(what + ": " + std::to_string(data.size() - r.pos() - 8) +
                " unexpected bytes before the hash");
  }
  for (int mv : {m.markers.head_top, m.markers.left_hand, m.markers.right_hand, m.markers.left_foot,
                 m.markers.right_foot, m.markers.pelvis}) {
    if (mv < -1 || mv >= n.V) throw Error(what + ": a marker vertex is out of range");
  }
  try {
    m.buildDerived();
  } catch (const Error& e) {
    throw Error(what + ": " + e.what());
  }
  return model;
}

}  // namespace embody
