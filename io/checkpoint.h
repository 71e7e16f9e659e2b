/// @file checkpoint.h
/// @brief Full simulation state on disk, for resuming bitwise-identically:
/// particle arrays in the solver's order, ids, fluid indices, death times
/// (emitter lifetimes), the solver's per-particle state (DFSPH warm starts), frame and time (double), plus the id counter (the
/// emitters' only other state: emission is a pure function of time). A trailing xxHash64 of the whole
/// file makes truncation or a flipped byte an error, never data.
#pragma once

#include "particles.h"

#include <cstdint>
#include <filesystem>
#include <string>

namespace sphfx {

struct SimCheckpoint {
    ParticleFrame particles;  ///< frame and timeSeconds set
    uint32_t nextId = 0;
    uint64_t paramsHash = 0;  ///< hash of the simulation parameters it was made with
};

void writeCheckpoint(const std::filesystem::path& path, const SimCheckpoint& c);
/// Throws IoError (with the reason) for a missing, truncated or corrupt file.
SimCheckpoint readCheckpoint(const std::filesystem::path& path);

} // namespace sphfx
