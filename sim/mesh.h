/// @file mesh.h
/// @brief The plain triangle mesh stages exchange (surfacing output, imported
/// collider, source and emitter geometry):
/// shared vertices, per-vertex normals, counter-clockwise (outward) triangles.
#pragma once

#include "particles.h"

#include <algorithm>
#include <array>
#include <limits>
#include <cstdint>
#include <vector>

namespace sphfx {

struct TriangleMesh {
    std::vector<std::array<float, 3>> vertices;  ///< world space [m]
    std::vector<std::array<float, 3>> normals;   ///< unit, outward, one per vertex
    std::vector<std::array<uint32_t, 3>> triangles;
    bool empty() const { return triangles.empty(); }
};

/// Axis-aligned bounds of the vertices (inverted, min > max, when there are none).
inline Box3 boundsOf(const TriangleMesh& m) {
    Box3 b;
    for (int a = 0; a < 3; ++a) {
        b.min[a] = std::numeric_limits<float>::max();
        b.max[a] = -std::numeric_limits<float>::max();
    }
    for (const auto& v : m.vertices)
        for (int a = 0; a < 3; ++a) {
            b.min[a] = std::min(b.min[a], v[a]);
            b.max[a] = std::max(b.max[a], v[a]);
        }
    return b;
}

} // namespace sphfx
