/// @file mesh_field.h
/// @brief A closed triangle mesh as a signed distance (`ShapeField`, sim/
/// scene.h): a narrow-band level set built once with OpenVDB's
/// meshToLevelSet, sampled trilinearly, normals from central differences.
/// Animated colliders do not rebuild it: the step loop moves the query
/// points into the collider's rest frame instead (rigid motion).
#pragma once

#include "mesh.h"
#include "scene.h"

#include <memory>

namespace sphfx {

struct MeshFieldInfo {
    double seconds = 0;  ///< build time
    double bytes = 0;    ///< grid memory
    std::size_t activeVoxels = 0;
};

/// `bandWidth` [m]: distances are exact at least this far from the surface
/// on both sides (rounded up to whole voxels, at least 3).
std::shared_ptr<const ShapeField> makeMeshLevelSet(const TriangleMesh& mesh, float voxelSize, float bandWidth,
                                                   MeshFieldInfo* info = nullptr);

} // namespace sphfx
