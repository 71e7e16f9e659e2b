/// @file particle_cache.h
/// @brief Per-frame particle caches as OpenVDB points files (PointDataGrid
/// named "points"), the format Houdini's VDB nodes and vdb_print read.
///
/// Attributes: P (position), v (velocity, Houdini's name), density,
/// pressure (when present in the frame), id (int32), fluid (int32, only for
/// multi-fluid scenes), life_left (float seconds to the particle's death, -1
/// for one that never dies; only when an emitter has a lifetime). Grid metadata: frame, time (simulated seconds), plus
/// whatever the caller adds. Positions are stored uncompressed (NullCodec).
/// Written atomically (atomic_file.h). OpenVDB stays inside the .cpp.
#pragma once

#include "particles.h"

#include <filesystem>
#include <map>
#include <string>

namespace sphfx {

struct CacheMetadata {
    int frame = 0;
    double timeSeconds = 0;
    std::map<std::string, std::string> strings;  ///< extra string metadata
    std::map<std::string, double> numbers;       ///< extra float64 metadata
};

/// Write `p` to `path`. `voxelSize` is the points grid's voxel [m] (the
/// kernel radius is a good choice: ~8 points per voxel).
void writeParticleCache(const std::filesystem::path& path, const ParticleFrame& p, float voxelSize,
                        const CacheMetadata& meta);

/// Read a cache back (order is the file's leaf order; use `id` to match).
/// Throws IoError for a missing, unreadable or malformed file.
ParticleFrame readParticleCache(const std::filesystem::path& path, CacheMetadata* meta = nullptr);

} // namespace sphfx
