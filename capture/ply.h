// Public header of embody_capture.
// Rest meshes of recordings as binary little-endian PLY: vertices as float x y z
// (metres), faces as a uchar count followed by int indices. Readable by Blender and
// MeshLab.
#pragma once

#include <filesystem>

#include "core/mesh.h"

namespace embody {

// Throws embody::Error when the file cannot be written.
void writePly(const std::filesystem::path& path, const Vertices& vertices,
              const Triangles& triangles);

// Reads binary little-endian PLY with an x y z vertex element (any scalar types, extra
// properties skipped) and an optional face element (a list property vertex_indices or
// vertex_index; polygons are split into triangle fans). Throws embody::Error naming the
// file and what is wrong for anything else: ascii or big-endian files, a garbled
// header, truncated data, out-of-range indices, trailing bytes.
Mesh readPly(const std::filesystem::path& path);

}  // namespace embody
