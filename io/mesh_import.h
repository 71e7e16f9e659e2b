/// @file mesh_import.h
/// @brief Triangle meshes from files (assimp: OBJ, PLY, STL, glTF/GLB, FBX
/// and whatever else it reads), placed by a shot transform and checked.
///
/// Import: all meshes of the file's scene with their node transforms baked
/// in, polygons triangulated, points and lines ignored; vertices welded by
/// exact position (formats such as STL, or OBJ with per-corner normals,
/// repeat a corner once per face), zero-area triangles dropped and counted.
/// Check (CGAL, mesh_check.cpp): boundary and non-manifold edges, whether
/// the mesh is closed, its volume, and orientation (an inside-out closed
/// mesh is reversed and reported).
#pragma once

#include "mesh.h"

#include <array>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace sphfx {

/// A mesh that cannot be used; what() names the file and the reason. The
/// shot reader prefixes the shot's file:line:col and key.
class MeshError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// world = T + R (S x), R from Euler degrees X then Y then Z (scene.h).
struct MeshTransform {
    std::array<float, 3> translate{0, 0, 0};
    std::array<float, 3> rotateDegrees{0, 0, 0};
    std::array<float, 3> scale{1, 1, 1};
};

struct MeshReport {
    std::size_t vertices = 0, triangles = 0;
    std::size_t degenerateDropped = 0;  ///< zero-area triangles removed
    std::size_t boundaryEdges = 0;      ///< edges with one triangle (CGAL border halfedges)
    std::size_t nonManifoldEdges = 0;   ///< edges with three or more triangles
    bool closed = false;                ///< no boundary and no non-manifold edge
    bool reversed = false;              ///< it was closed and inside-out: faces reversed
    double volume = 0;                  ///< [m^3], CGAL, when closed
};

struct ImportedMesh {
    TriangleMesh mesh;
    MeshReport report;
};

/// Throws MeshError for a missing or unreadable file, a format assimp
/// rejects, no triangles, a non-finite vertex, or (with `reach`) a placed
/// vertex absurdly far from it: more than kAbsurdReach x its diagonal away
/// (a broken export or a unit slip), checked before anything else runs on
/// the mesh. Any exception of assimp or CGAL (out of memory included) is a
/// MeshError naming the file.
ImportedMesh importMesh(const std::filesystem::path& file, const MeshTransform& transform = {},
                        const Box3* reach = nullptr);
constexpr double kAbsurdReach = 1000.0;

/// The part of a mesh inside a box (CGAL corefinement). `closed`: the mesh
/// bounds a volume and the result is closed too (capped on the box), so
/// inside and outside stay right; otherwise the surface is just cut.
TriangleMesh clipMeshToBox(const TriangleMesh& mesh, const Box3& box, bool closed);

/// Weld, drop degenerate triangles, then check (CGAL). Used by importMesh.
MeshReport cleanAndCheck(TriangleMesh& mesh);

/// CGAL part of cleanAndCheck: closedness, border edges, volume, orientation.
void checkWithCgal(TriangleMesh& mesh, MeshReport& r);

} // namespace sphfx
