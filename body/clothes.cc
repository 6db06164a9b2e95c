#include "body/clothes.h"

#include <map>

#include "core/error.h"

namespace embody {
namespace {

Eigen::Vector3d bodyExtent(const Vertices& vertices, int body_vertex_count) {
  const auto body = vertices.topRows(body_vertex_count);
  return (body.colwise().maxCoeff() - body.colwise().minCoeff()).transpose();
}

}  // namespace

DressedGarment fitGarment(const MakehumanData& data, const ClothesProxy& clothes,
                          const Vertices& shaped) {
  if (shaped.rows() != data.mesh.vertices.rows()) {
    throw Error("fitGarment: body has " + std::to_string(shaped.rows()) +
                " vertices, expected all " + std::to_string(data.mesh.vertices.rows()));
  }
  const int body_count = data.mesh.body_vertex_count;
  const Eigen::Vector3d scale =
      bodyExtent(shaped, body_count).cwiseQuotient(bodyExtent(data.mesh.vertices, body_count));
  DressedGarment garment;
  const int n = static_cast<int>(clothes.ref_vertices.rows());
  garment.rest_vertices.resize(n, 3);
  const SkinWeights& body_skin = data.mesh.skin;
  std::map<int, float> blended;
  for (int i = 0; i < n; ++i) {
    Eigen::RowVector3d p = clothes.offsets.row(i).cwiseProduct(scale.transpose());
    blended.clear();
    for (int c = 0; c < 3; ++c) {
      const int v = clothes.ref_vertices(i, c);
      const double w = clothes.ref_weights(i, c);
      p += w * shaped.row(v);
      for (int k = body_skin.offset[v]; k < body_skin.offset[v + 1]; ++k) {
        blended[body_skin.node[k]] += static_cast<float>(w) * body_skin.weight[k];
      }
    }
    garment.rest_vertices.row(i) = p;
    for (const auto& [node, weight] : blended) {
      if (weight == 0.0f) continue;
      garment.skin.node.push_back(node);
      garment.skin.weight.push_back(weight);
    }
    garment.skin.offset.push_back(static_cast<int>(garment.skin.node.size()));
  }
  return garment;
}

void poseGarment(const DressedGarment& garment, const std::vector<Eigen::Isometry3d>& transforms,
                 Vertices& out) {
  skinPoints(garment.rest_vertices, garment.skin, transforms, out);
}

}  // namespace embody
