/// @file mesh.h
/// @brief The plain triangle mesh stages exchange (surfacing output, imported
/// collider, source and emitter geometry):
/// shared vertices, per-vertex normals, counter-clockwise (outward) triangles.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace sphfx {

struct TriangleMesh {
    std::vector<std::array<float, 3>> vertices;  ///< world space [m]
    std::vector<std::array<float, 3>> normals;   ///< unit, outward, one per vertex
    std::vector<std::array<uint32_t, 3>> triangles;
    bool empty() const { return triangles.empty(); }
};

} // namespace sphfx
