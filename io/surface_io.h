/// @file surface_io.h
/// @brief Per-frame surfacing outputs: an OBJ mesh (v, vn, f triangles) and
/// a VDB with the `density` fog volume, the `surface` level set and an
/// optional `vel` grid, all with frame/time/source metadata. Atomic writes.
#pragma once

#include "mesh.h"

#include <filesystem>
#include <string>

namespace sphfx {

struct SurfaceResult;

struct SurfaceMetadata {
    int frame = 0;
    double timeSeconds = 0;
    std::string sourceCache;
};

void writeObj(const std::filesystem::path& path, const TriangleMesh& mesh, const SurfaceMetadata& meta);
/// Binary little-endian PLY: vertex x y z nx ny nz (float), plus vx vy vz
/// [m/s] when the mesh has velocities; face vertex_indices (uchar count,
/// int indices); the frame, time and source cache as comments.
void writePly(const std::filesystem::path& path, const TriangleMesh& mesh, const SurfaceMetadata& meta);
/// OBJ or PLY by the path's extension (.obj, .ply).
void writeMesh(const std::filesystem::path& path, const TriangleMesh& mesh, const SurfaceMetadata& meta);
/// Read back what writeMesh wrote (OBJ with v/vn/f triangles, or the binary
/// PLY above, velocities included). IoError naming the file when it is
/// missing, truncated or not in that form.
TriangleMesh readMesh(const std::filesystem::path& path);
/// Mesh file formats writeMesh knows, by extension.
bool isMeshExtension(const std::string& ext);
void writeSurfaceVdb(const std::filesystem::path& path, const SurfaceResult& r, const SurfaceMetadata& meta);

} // namespace sphfx
