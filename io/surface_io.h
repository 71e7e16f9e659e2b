/// @file surface_io.h
/// @brief Per-frame surfacing outputs: an OBJ mesh (v, vn, f triangles) and
/// a VDB with the `density` fog volume, the `surface` level set and an
/// optional `vel` grid, all with frame/time/source metadata. Atomic writes.
#pragma once

#include "mesh.h"
#include "particles.h"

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

/// Every particle of a frame as a binary little-endian PLY point cloud (a
/// vertex element, no faces: Blender imports it as points with attributes,
/// where it cannot read the cache's VDB points), in the frame's order:
/// float x y z, vx vy vz [m/s], density [kg/m^3], pressure [Pa] (when the
/// frame has it), int id, then uchar fluid (several fluids) and float
/// life_left [s, -1 never] (an emitter with a lifetime) when the frame has
/// them; meta.timeSeconds is the frame's time (life_left = death - t).
void writePointsPly(const std::filesystem::path& path, const ParticleFrame& p, const SurfaceMetadata& meta);
/// Bytes a particle takes in that file (its header aside).
std::size_t pointsPlyBytesPerParticle(bool pressure, bool fluid, bool lifeLeft);
/// Read back what writePointsPly wrote (death from life_left and the time in
/// its header); IoError naming the file when it is not in that form.
ParticleFrame readPointsPly(const std::filesystem::path& path, double* timeSeconds = nullptr);

} // namespace sphfx
