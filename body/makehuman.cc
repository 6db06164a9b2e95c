#include "body/makehuman.h"

#include <algorithm>
#include <array>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"

namespace embody {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

json readJson(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw Error("cannot open " + path.string() + " (is the MakeHuman cache set up?)");
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw Error("corrupt JSON in " + path.string() + ": " + e.what());
  }
}

const json& field(const json& object, const char* name, const fs::path& file) {
  if (!object.is_object() || !object.contains(name)) {
    throw Error(file.string() + ": missing field '" + name + "'");
  }
  return object[name];
}

template <typename T>
std::vector<T> numbers(const json& array, const char* name, const fs::path& file) {
  if (!array.is_array()) throw Error(file.string() + ": field '" + name + "' is not an array");
  try {
    return array.get<std::vector<T>>();
  } catch (const json::exception&) {
    throw Error(file.string() + ": field '" + name + "' holds non-numbers");
  }
}

Eigen::MatrixX2f cornerUvs(const Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>& ids,
                           const std::vector<float>& uvs, const std::string& what) {
  Eigen::MatrixX2f corners(ids.rows() * 3, 2);
  const int uv_count = static_cast<int>(uvs.size() / 2);
  for (int t = 0; t < ids.rows(); ++t) {
    for (int c = 0; c < 3; ++c) {
      const int id = ids(t, c);
      if (id < 0 || id >= uv_count) {
        if (id < 0) {
          corners.row(t * 3 + c).setZero();
          continue;
        }
        throw Error(what + ": uv index " + std::to_string(id) + " out of range");
      }
      corners(t * 3 + c, 0) = uvs[2 * id];
      corners(t * 3 + c, 1) = uvs[2 * id + 1];
    }
  }
  return corners;
}

BaseMesh loadBaseMesh(const fs::path& file, Skeleton& skeleton) {
  const json model = readJson(file);
  BaseMesh mesh;
  const auto xyz = numbers<double>(field(model, "vertices", file), "vertices", file);
  if (xyz.size() % 3 != 0 || xyz.empty()) throw Error(file.string() + ": bad 'vertices' size");
  const int vertex_count = static_cast<int>(xyz.size() / 3);
  mesh.vertices.resize(vertex_count, 3);
  for (int i = 0; i < vertex_count * 3; ++i) mesh.vertices.data()[i] = xyz[i] * kMakehumanUnitM;

  for (const json& material : field(model, "materials", file)) {
    mesh.material_names.push_back(material.value("DbgName", std::string()));
  }
  Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor> uv_ids;
  decodeThreeJsFaces(numbers<int>(field(model, "faces", file), "faces", file), vertex_count,
                     file.string(), mesh.triangles, mesh.triangle_material, uv_ids);
  const json& uv_layers = field(model, "uvs", file);
  if (!uv_layers.is_array() || uv_layers.empty()) throw Error(file.string() + ": no uv layer");
  mesh.corner_uvs = cornerUvs(uv_ids, numbers<float>(uv_layers[0], "uvs", file), file.string());

  // The body: material "body", which owns a contiguous block of vertices from 0.
  const auto body_it = std::find(mesh.material_names.begin(), mesh.material_names.end(), "body");
  if (body_it == mesh.material_names.end()) throw Error(file.string() + ": no 'body' material");
  const int body_material = static_cast<int>(body_it - mesh.material_names.begin());
  std::vector<int> body_rows;
  for (int t = 0; t < mesh.triangles.rows(); ++t) {
    if (mesh.triangle_material[t] == body_material) body_rows.push_back(t);
  }
  mesh.body_triangles.resize(static_cast<int>(body_rows.size()), 3);
  mesh.body_corner_uvs.resize(static_cast<int>(body_rows.size()) * 3, 2);
  for (size_t i = 0; i < body_rows.size(); ++i) {
    mesh.body_triangles.row(i) = mesh.triangles.row(body_rows[i]);
    mesh.body_corner_uvs.middleRows(i * 3, 3) = mesh.corner_uvs.middleRows(body_rows[i] * 3, 3);
  }
  mesh.body_vertex_count = mesh.body_triangles.maxCoeff() + 1;

  // Skeleton nodes and skin weights.
  const json& bones = field(model, "bones", file);
  const json& joints = field(field(model, "metadata", file), "joint_pos_idxs", file);
  for (const json& bone : bones) {
    Skeleton::Node node;
    node.name = bone.at("name").get<std::string>();
    node.parent = bone.at("parent").get<int>();
    if (node.parent >= static_cast<int>(skeleton.nodes.size())) {
      throw Error(file.string() + ": bone '" + node.name + "' comes before its parent");
    }
    const bool is_head = node.name.ends_with("____head");
    const std::string joint = is_head ? node.name : node.name + "____tail";
    if (!joints.contains(joint)) throw Error(file.string() + ": no joint_pos_idxs for " + joint);
    node.joint_vertices = joints[joint].get<std::vector<int>>();
    for (int v : node.joint_vertices) {
      if (v < 0 || v >= vertex_count) throw Error(file.string() + ": joint vertex out of range");
    }
    skeleton.nodes.push_back(std::move(node));
  }
  const int per_vertex = model.value("influencesPerVertex", 0);
  const auto skin_nodes = numbers<int>(field(model, "skinIndices", file), "skinIndices", file);
  const auto skin_weights = numbers<float>(field(model, "skinWeights", file), "skinWeights", file);
  if (per_vertex <= 0 || skin_nodes.size() != static_cast<size_t>(vertex_count * per_vertex) ||
      skin_weights.size() != skin_nodes.size()) {
    throw Error(file.string() + ": skinIndices/skinWeights do not match the vertex count");
  }
  for (int v = 0; v < vertex_count; ++v) {
    for (int k = 0; k < per_vertex; ++k) {
      const float w = skin_weights[v * per_vertex + k];
      const int n = skin_nodes[v * per_vertex + k];
      if (w == 0.0f) continue;
      if (n < 0 || n >= static_cast<int>(skeleton.nodes.size())) {
        throw Error(file.string() + ": skin index out of range at vertex " + std::to_string(v));
      }
      mesh.skin.node.push_back(n);
      mesh.skin.weight.push_back(w);
    }
    mesh.skin.offset.push_back(static_cast<int>(mesh.skin.node.size()));
  }
  return mesh;
}

Targets loadTargets(const fs::path& list_file, const fs::path& bin_file, int vertex_count) {
  const json list = readJson(list_file);
  std::vector<std::string> paths;
  for (const auto& [path, tags] : field(list, "targets", list_file).items()) {
    std::string lower = path;
    std::transform(lower.begin(), lower.end(), lower.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    paths.push_back(lower);
  }
  // Rows follow the lower-cased full paths in byte order (strip only after sorting:
  // dropping ".target" first would reorder "a-b" and "a").
  std::sort(paths.begin(), paths.end());
  Targets targets;
  targets.vertex_count = vertex_count;
  for (const std::string& path : paths) {
    std::string name = path;
    if (name.starts_with("data/targets/")) name = name.substr(13);
    if (name.ends_with(".target")) name.resize(name.size() - 7);
    targets.index[name] = static_cast<int>(targets.names.size());
    targets.names.push_back(name);
  }
  const size_t expected = targets.names.size() * static_cast<size_t>(vertex_count) * 3;
  std::ifstream in(bin_file, std::ios::binary | std::ios::ate);
  if (!in) throw Error("cannot open " + bin_file.string());
  const auto bytes = static_cast<size_t>(in.tellg());
  if (bytes != expected * sizeof(int16_t)) {
    std::ostringstream message;
    message << bin_file.string() << ": " << bytes << " bytes, expected " << expected * 2 << " ("
            << targets.names.size() << " targets x " << vertex_count
            << " vertices x 3 int16): truncated or from another package version";
    throw Error(message.str());
  }
  targets.data.resize(expected);
  in.seekg(0);
  in.read(reinterpret_cast<char*>(targets.data.data()), static_cast<std::streamsize>(bytes));
  if (!in) throw Error(bin_file.string() + ": read failed");
  return targets;
}

void loadRig(const fs::path& file, Skeleton& skeleton) {
  const json rig = readJson(file);
  const json& bones = field(rig, "bones", file);
  std::map<std::string, int> node_index;
  for (size_t i = 0; i < skeleton.nodes.size(); ++i) node_index[skeleton.nodes[i].name] = i;
  // Order bones parents-first by walking down from the roots.
  std::map<std::string, std::string> parent_of;
  for (const auto& [name, bone] : bones.items()) {
    parent_of[name] = bone.at("parent").is_null() ? "" : bone.at("parent").get<std::string>();
  }
  std::vector<std::string> order;
  std::function<void(const std::string&)> visit = [&](const std::string& parent) {
    for (const auto& [name, p] : parent_of) {
      if (p == parent) {
        order.push_back(name);
        visit(name);
      }
    }
  };
  visit("");
  if (order.size() != parent_of.size()) throw Error(file.string() + ": bones with no root");
  for (const std::string& name : order) {
    Skeleton::Bone bone;
    bone.name = name;
    bone.parent = parent_of[name].empty() ? -1 : skeleton.bone_index.at(parent_of[name]);
    const auto head = node_index.find(name + "____head");
    const auto tail = node_index.find(name);
    if (head == node_index.end() || tail == node_index.end()) {
      throw Error(file.string() + ": bone '" + name + "' has no nodes in the base mesh");
    }
    bone.head_node = head->second;
    bone.tail_node = tail->second;
    skeleton.nodes[bone.head_node].bone = static_cast<int>(skeleton.bones.size());
    skeleton.bone_index[name] = static_cast<int>(skeleton.bones.size());
    skeleton.bones.push_back(bone);
  }
}

std::map<std::string, BodyPose> loadPoses(const fs::path& file, const Skeleton& skeleton) {
  const json poses = readJson(file);
  std::map<std::string, BodyPose> out;
  for (const auto& [name, rotations] : poses.items()) {
    BodyPose pose = BodyPose::rest(skeleton);
    for (const auto& [bone, q] : rotations.items()) {
      const int b = skeleton.findBone(bone);
      if (b < 0) {
        if (bone.starts_with("metatarsal")) continue;  // the rig has no metatarsals
        throw Error(file.string() + ": pose '" + name + "' names unknown bone '" + bone + "'");
      }
      const auto v = q.get<std::vector<double>>();
      if (v.size() != 4) throw Error(file.string() + ": pose '" + name + "' bad quaternion");
      pose.bone_rotations[b] = Eigen::Quaterniond(v[3], v[0], v[1], v[2]).normalized();
    }
    out[name] = std::move(pose);
  }
  return out;
}

std::vector<std::string> listNamedJson(const fs::path& dir) {
  std::vector<std::string> names;
  if (!fs::is_directory(dir)) return names;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (!entry.is_directory()) continue;
    for (const auto& file : fs::directory_iterator(entry.path())) {
      if (file.path().extension() == ".json") names.push_back(file.path().stem().string());
    }
  }
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

void decodeThreeJsFaces(const std::vector<int>& faces, int vertex_count, const std::string& what,
                        Triangles& triangles, std::vector<int>& materials,
                        Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>& corner_uv_ids) {
  std::vector<std::array<int, 3>> tris, uv_tris;
  materials.clear();
  size_t i = 0;
  auto next = [&]() {
    if (i >= faces.size()) throw Error(what + ": faces array ends inside a face");
    return faces[i++];
  };
  while (i < faces.size()) {
    const int type = next();
    const int corners = (type & 1) ? 4 : 3;
    int v[4], uv[4] = {-1, -1, -1, -1}, material = 0;
    for (int c = 0; c < corners; ++c) {
      v[c] = next();
      if (v[c] < 0 || v[c] >= vertex_count) {
        throw Error(what + ": face vertex " + std::to_string(v[c]) + " out of range");
      }
    }
    if (type & 2) material = next();
    if (type & 4) next();  // face uv: unused
    if (type & 8) {
      for (int c = 0; c < corners; ++c) uv[c] = next();
    }
    if (type & 16) next();
    if (type & 32) i += corners;
    if (type & 64) next();
    if (type & 128) i += corners;
    tris.push_back({v[0], v[1], v[2]});
    uv_tris.push_back({uv[0], uv[1], uv[2]});
    materials.push_back(material);
    if (corners == 4) {
      tris.push_back({v[0], v[2], v[3]});
      uv_tris.push_back({uv[0], uv[2], uv[3]});
      materials.push_back(material);
    }
  }
  if (i != faces.size()) throw Error(what + ": faces array ends inside a face");
  triangles.resize(static_cast<int>(tris.size()), 3);
  corner_uv_ids.resize(static_cast<int>(tris.size()), 3);
  for (size_t t = 0; t < tris.size(); ++t) {
    for (int c = 0; c < 3; ++c) {
      triangles(t, c) = tris[t][c];
      corner_uv_ids(t, c) = uv_tris[t][c];
    }
  }
}

int Targets::find(const std::string& name) const {
  const auto it = index.find(name);
  return it == index.end() ? -1 : it->second;
}

int Skeleton::findBone(const std::string& name) const {
  const auto it = bone_index.find(name);
  return it == bone_index.end() ? -1 : it->second;
}

Vertices Skeleton::jointPositions(const Vertices& body_vertices) const {
  Vertices positions(static_cast<int>(nodes.size()), 3);
  for (size_t n = 0; n < nodes.size(); ++n) {
    Eigen::RowVector3d sum = Eigen::RowVector3d::Zero();
    for (int v : nodes[n].joint_vertices) sum += body_vertices.row(v);
    positions.row(n) = sum / static_cast<double>(nodes[n].joint_vertices.size());
  }
  return positions;
}

BodyPose BodyPose::rest(const Skeleton& skeleton) {
  BodyPose pose;
  pose.bone_rotations.assign(skeleton.bones.size(), Eigen::Quaterniond::Identity());
  return pose;
}

MakehumanData MakehumanData::load(const fs::path& root) {
  if (!fs::is_directory(root / "public") || !fs::is_directory(root / "src")) {
    throw Error("MakeHuman data not found at " + root.string() +
                ": run scripts/setup.sh, or set EMBODY_CACHE to the cache that holds it");
  }
  MakehumanData data;
  data.root_ = root;
  data.mesh = loadBaseMesh(root / "public/data/models/human_full_size.json", data.skeleton);
  data.targets = loadTargets(root / "src/json/targets/target-list.json",
                             root / "public/data/targets/targets.bin",
                             static_cast<int>(data.mesh.vertices.rows()));
  loadRig(root / "src/json/rigs/default.json", data.skeleton);
  data.poses = loadPoses(root / "src/json/poses/poses.json", data.skeleton);
  data.clothes_names = listNamedJson(root / "public/data/proxies/clothes");
  data.hair_names = listNamedJson(root / "public/data/proxies/hair");
  data.skin_names = listNamedJson(root / "public/data/skins");
  return data;
}

const BodyPose& MakehumanData::pose(const std::string& name) const {
  const auto it = poses.find(name);
  if (it == poses.end()) {
    std::string known;
    for (const auto& [n, p] : poses) known += (known.empty() ? "" : ", ") + n;
    throw Error("unknown pose '" + name + "'; known: " + known);
  }
  return it->second;
}

ClothesProxy MakehumanData::loadClothes(const std::string& name) const {
  if (std::find(clothes_names.begin(), clothes_names.end(), name) == clothes_names.end()) {
    throw Error("unknown clothes '" + name + "' (see `embody info --clothes`)");
  }
  return loadProxy(root_ / "public/data/proxies/clothes", name);
}

ClothesProxy MakehumanData::loadHair(const std::string& name) const {
  if (std::find(hair_names.begin(), hair_names.end(), name) == hair_names.end()) {
    std::string known;
    for (const std::string& n : hair_names) known += (known.empty() ? "" : ", ") + n;
    throw Error("unknown hair '" + name + "'; known: " + known);
  }
  return loadProxy(root_ / "public/data/proxies/hair", name);
}

ClothesProxy MakehumanData::loadProxy(const fs::path& dir, const std::string& name) const {
  fs::path file;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (fs::exists(entry.path() / (name + ".json"))) file = entry.path() / (name + ".json");
  }
  const json proxy = readJson(file);
  ClothesProxy clothes;
  clothes.name = name;
  const int body_vertices = static_cast<int>(mesh.vertices.rows());
  const auto refs = field(proxy, "ref_vIdxs", file);
  const auto weights = field(proxy, "weights", file);
  const auto offsets = field(proxy, "offsets", file);
  const int n = static_cast<int>(refs.size());
  if (static_cast<int>(weights.size()) != n || static_cast<int>(offsets.size()) != n) {
    throw Error(file.string() + ": ref_vIdxs, weights and offsets differ in length");
  }
  clothes.ref_vertices.resize(n, 3);
  clothes.ref_weights.resize(n, 3);
  clothes.offsets.resize(n, 3);
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      clothes.ref_vertices(i, c) = refs[i].at(c).get<int>();
      if (clothes.ref_vertices(i, c) < 0 || clothes.ref_vertices(i, c) >= body_vertices) {
        throw Error(file.string() + ": ref_vIdxs out of range at vertex " + std::to_string(i));
      }
      clothes.ref_weights(i, c) = weights[i].at(c).get<double>();
      clothes.offsets(i, c) = offsets[i].at(c).get<double>() * kMakehumanUnitM;
    }
  }
  std::vector<int> materials;
  Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor> uv_ids;
  decodeThreeJsFaces(numbers<int>(field(proxy, "faces", file), "faces", file), n, file.string(),
                     clothes.triangles, materials, uv_ids);
  const json& uv_layers = field(proxy, "uvs", file);
  if (uv_layers.is_array() && !uv_layers.empty() && !uv_layers[0].empty()) {
    clothes.corner_uvs =
        cornerUvs(uv_ids, numbers<float>(uv_layers[0], "uvs", file), file.string());
  }
  const json& proxy_materials = field(proxy, "materials", file);
  if (proxy_materials.is_array() && !proxy_materials.empty() &&
      proxy_materials[0].contains("mapDiffuse")) {
    clothes.texture = file.parent_path() / proxy_materials[0]["mapDiffuse"].get<std::string>();
  }
  return clothes;
}

fs::path MakehumanData::skinTexture(const std::string& name) const {
  for (const auto& entry : fs::directory_iterator(root_ / "public/data/skins")) {
    const fs::path file = entry.path() / (name + ".json");
    if (!entry.is_directory() || !fs::exists(file)) continue;
    const json skin = readJson(file);
    if (!skin.contains("mapDiffuse")) return {};
    return entry.path() / skin["mapDiffuse"].get<std::string>();
  }
  throw Error("unknown skin '" + name + "'");
}

}  // namespace embody
