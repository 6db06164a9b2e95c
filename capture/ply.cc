#include "capture/ply.h"

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.h"

namespace embody {
namespace {

static_assert(std::endian::native == std::endian::little,
              "ply.cc reads and writes little-endian data by memcpy");

enum class Type { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool parseType(const std::string& name, Type& type) {
  static const std::pair<const char*, Type> kTypes[] = {
      {"char", Type::kInt8},      {"int8", Type::kInt8},       {"uchar", Type::kUint8},
      {"uint8", Type::kUint8},    {"short", Type::kInt16},     {"int16", Type::kInt16},
      {"ushort", Type::kUint16},  {"uint16", Type::kUint16},   {"int", Type::kInt32},
      {"int32", Type::kInt32},    {"uint", Type::kUint32},     {"uint32", Type::kUint32},
      {"float", Type::kFloat32},  {"float32", Type::kFloat32}, {"double", Type::kFloat64},
      {"float64", Type::kFloat64}};
  for (const auto& [n, t] : kTypes)
    if (name == n) {
      type = t;
      return true;
    }
  return false;
}

size_t sizeOf(Type type) {
  switch (type) {
    case Type::kInt8:
    case Type::kUint8:
      return 1;
    case Type::kInt16:
    case Type::kUint16:
      return 2;
    case Type::kInt32:
    case Type::kUint32:
    case Type::kFloat32:
      return 4;
    case Type::kFloat64:
      return 8;
  }
  return 0;
}

struct Property {
  std::string name;
  bool is_list = false;
  Type count_type = Type::kUint8;  // lists only
  Type type = Type::kFloat32;      // the value, or a list's items
};

struct Element {
  std::string name;
  uint64_t count = 0;
  std::vector<Property> properties;
  size_t minItemBytes() const {
    size_t bytes = 0;
    for (const Property& p : properties) bytes += sizeOf(p.is_list ? p.count_type : p.type);
    return bytes;
  }
};

// Bounds-checked cursor over the binary body; every failure says where it stopped.
class Reader {
 public:
  Reader(const std::string& file, const std::string& data, size_t pos)
      : file_(file), data_(data), pos_(pos) {}

  double read(Type type, const std::string& where) {
    const size_t n = sizeOf(type);
    if (data_.size() - pos_ < n) throw Error(file_ + ": truncated: the data ends inside " + where);
    const char* p = data_.data() + pos_;
    pos_ += n;
    switch (type) {
      case Type::kInt8:
        return get<int8_t>(p);
      case Type::kUint8:
        return get<uint8_t>(p);
      case Type::kInt16:
        return get<int16_t>(p);
      case Type::kUint16:
        return get<uint16_t>(p);
      case Type::kInt32:
        return get<int32_t>(p);
      case Type::kUint32:
        return get<uint32_t>(p);
      case Type::kFloat32:
        return get<float>(p);
      case Type::kFloat64:
        return get<double>(p);
    }
    return 0;
  }
  size_t remaining() const { return data_.size() - pos_; }

 private:
  template <typename T>
  static double get(const char* p) {
    T value;
    std::memcpy(&value, p, sizeof(T));
    return static_cast<double>(value);
  }

  const std::string& file_;
  const std::string& data_;
  size_t pos_;
};

std::vector<Element> parseHeader(const std::string& file, const std::string& data,
                                 size_t& body_start) {
  const auto garbled = [&](const std::string& what) {
    return Error(file + ": not a valid PLY header: " + what);
  };
  if (data.rfind("ply\n", 0) != 0 && data.rfind("ply\r\n", 0) != 0)
    throw garbled("does not start with \"ply\"");
  const size_t end = data.find("end_header");
  if (end == std::string::npos) throw garbled("no end_header (truncated or not a PLY file)");
  size_t eol = data.find('\n', end);
  if (eol == std::string::npos) throw garbled("nothing after end_header");
  body_start = eol + 1;

  std::istringstream lines(data.substr(0, end));
  std::string line;
  std::getline(lines, line);  // "ply"
  std::vector<Element> elements;
  bool have_format = false;
  int line_number = 1;
  while (std::getline(lines, line)) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    const std::string at = " (header line " + std::to_string(line_number) + ": \"" + line + "\")";
    if (keyword.empty() || keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "format") {
      std::string format, version;
      words >> format >> version;
      if (format == "ascii" || format == "binary_big_endian")
        throw Error(file + ": PLY format " + format +
                    " is not supported (binary_little_endian only)");
      if (format != "binary_little_endian" || version != "1.0")
        throw garbled("unknown format" + at);
      have_format = true;
    } else if (keyword == "element") {
      Element element;
      long long count = -1;
      words >> element.name >> count;
      if (element.name.empty() || words.fail() || count < 0) throw garbled("bad element line" + at);
      element.count = static_cast<uint64_t>(count);
      elements.push_back(std::move(element));
    } else if (keyword == "property") {
      if (elements.empty()) throw garbled("property before any element" + at);
      Property property;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string count_type, item_type;
        words >> count_type >> item_type;
        property.is_list = true;
        if (!parseType(count_type, property.count_type) || !parseType(item_type, property.type) ||
            property.count_type == Type::kFloat32 || property.count_type == Type::kFloat64)
          throw garbled("bad list property types" + at);
      } else if (!parseType(type, property.type)) {
        throw garbled("unknown property type" + at);
      }
      words >> property.name;
      if (property.name.empty()) throw garbled("property without a name" + at);
      elements.back().properties.push_back(std::move(property));
    } else {
      throw garbled("unknown keyword" + at);
    }
  }
  if (!have_format) throw garbled("no format line");
  return elements;
}

}  // namespace

void writePly(const std::filesystem::path& path, const Vertices& vertices,
              const Triangles& triangles) {
  const std::string file = path.string();
  if (triangles.size() > 0 && (triangles.minCoeff() < 0 || triangles.maxCoeff() >= vertices.rows()))
    throw Error(file + ": writePly: a triangle index is outside 0.." +
                std::to_string(vertices.rows() - 1));
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw Error(file + ": cannot create the PLY file");
  out << "ply\nformat binary_little_endian 1.0\ncomment embody rest mesh, metres\n"
      << "element vertex " << vertices.rows() << "\nproperty float x\nproperty float y\n"
      << "property float z\nelement face " << triangles.rows()
      << "\nproperty list uchar int vertex_indices\nend_header\n";
  std::vector<char> body;
  body.reserve(static_cast<size_t>(vertices.rows()) * 12 +
               static_cast<size_t>(triangles.rows()) * 13);
  const auto put = [&body](const auto& value) {
    const char* p = reinterpret_cast<const char*>(&value);
    body.insert(body.end(), p, p + sizeof(value));
  };
  for (Eigen::Index v = 0; v < vertices.rows(); ++v)
    for (int k = 0; k < 3; ++k) put(static_cast<float>(vertices(v, k)));
  for (Eigen::Index f = 0; f < triangles.rows(); ++f) {
    put(uint8_t{3});
    for (int k = 0; k < 3; ++k) put(static_cast<int32_t>(triangles(f, k)));
  }
  out.write(body.data(), static_cast<std::streamsize>(body.size()));
  out.flush();
  if (!out) throw Error(file + ": write failed (disk full?)");
}

Mesh readPly(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(file + ": cannot open the PLY file (missing?)");
  const std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());

  size_t body_start = 0;
  const std::vector<Element> elements = parseHeader(file, data, body_start);
  Reader reader(file, data, body_start);
  Mesh mesh;
  bool have_vertices = false;
  std::vector<int> indices;
  for (const Element& element : elements) {
    // A garbled count must not make us allocate gigabytes before noticing the truncation.
    if (element.minItemBytes() > 0 && element.count > reader.remaining() / element.minItemBytes())
      throw Error(file + ": truncated: element '" + element.name + "' declares " +
                  std::to_string(element.count) + " items, more than the " +
                  std::to_string(reader.remaining()) + " bytes left can hold");
    const bool is_vertex = element.name == "vertex";
    const bool is_face = element.name == "face";
    int xyz[3] = {-1, -1, -1};
    int face_list = -1;
    for (size_t p = 0; p < element.properties.size(); ++p) {
      const Property& property = element.properties[p];
      if (is_vertex && !property.is_list) {
        if (property.name == "x") xyz[0] = static_cast<int>(p);
        if (property.name == "y") xyz[1] = static_cast<int>(p);
        if (property.name == "z") xyz[2] = static_cast<int>(p);
      }
      if (is_face && property.is_list &&
          (property.name == "vertex_indices" || property.name == "vertex_index"))
        face_list = static_cast<int>(p);
    }
    if (is_vertex) {
      if (xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0)
        throw Error(file + ": PLY vertex element lacks an x, y or z property");
      mesh.vertices.resize(static_cast<Eigen::Index>(element.count), 3);
      have_vertices = true;
    }
    if (is_face && face_list < 0)
      throw Error(file + ": PLY face element lacks a vertex_indices list");

    for (uint64_t item = 0; item < element.count; ++item) {
      const std::string where = "element '" + element.name + "' item " + std::to_string(item) +
                                " of " + std::to_string(element.count);
      for (size_t p = 0; p < element.properties.size(); ++p) {
        const Property& property = element.properties[p];
        if (!property.is_list) {
          const double value = reader.read(property.type, where);
          for (int k = 0; k < 3; ++k)
            if (is_vertex && xyz[k] == static_cast<int>(p)) {
              if (!std::isfinite(value))
                throw Error(file + ": vertex " + std::to_string(item) + " is not finite");
              mesh.vertices(static_cast<Eigen::Index>(item), k) = value;
            }
          continue;
        }
        const double n = reader.read(property.count_type, where);
        if (n < 0) throw Error(file + ": negative list length in " + where);
        const bool keep = is_face && face_list == static_cast<int>(p);
        if (keep && n < 3)
          throw Error(file + ": face " + std::to_string(item) + " has " +
                      std::to_string(static_cast<int>(n)) + " vertices (at least 3 needed)");
        std::vector<int> polygon;
        for (int k = 0; k < static_cast<int>(n); ++k) {
          const double index = reader.read(property.type, where);
          if (keep && !(index >= 0 && index <= INT32_MAX))
            throw Error(file + ": face " + std::to_string(item) + " has vertex index " +
                        std::to_string(index));
          if (keep) polygon.push_back(static_cast<int>(index));
        }
        for (size_t k = 1; keep && k + 1 < polygon.size(); ++k)  // fan
          indices.insert(indices.end(), {polygon[0], polygon[k], polygon[k + 1]});
      }
    }
  }
  if (reader.remaining() != 0)
    throw Error(file + ": " + std::to_string(reader.remaining()) +
                " bytes after the data the header declares (garbled file)");
  if (!have_vertices) throw Error(file + ": PLY file has no vertex element");

  mesh.triangles.resize(static_cast<Eigen::Index>(indices.size() / 3), 3);
  for (size_t i = 0; i < indices.size(); ++i) {
    if (indices[i] < 0 || indices[i] >= mesh.vertices.rows())
      throw Error(file + ": a face refers to vertex " + std::to_string(indices[i]) +
                  ", but there are only " + std::to_string(mesh.vertices.rows()) + " vertices");
    mesh.triangles(static_cast<Eigen::Index>(i / 3), static_cast<Eigen::Index>(i % 3)) = indices[i];
  }
  return mesh;
}

}  // namespace embody
