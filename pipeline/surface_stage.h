/// @file surface_stage.h
/// @brief The surfacing stage: for each requested frame, read its particle
/// cache, build the field, write the OBJ mesh and the VDB volumes. Frames
/// are independent: this is what a farm runs in parallel.
#pragma once

#include "shot.h"

#include <optional>
#include <vector>

namespace sphfx {

struct SurfaceStageOptions {
    std::optional<std::vector<int>> frames;
    bool quiet = false;
};

struct SurfaceStageResult {
    int framesWritten = 0;
    double seconds = 0;
};

/// Throws IoError when a frame's particle cache is missing or unreadable
/// (frames before it are complete on disk).
SurfaceStageResult runSurfaceStage(const Shot& shot, const SurfaceStageOptions& opt);

} // namespace sphfx
