/// @file sim_stage.h
/// @brief The simulation stage of a shot: build the initial particles, run
/// the solver frame by frame, write one particle cache and one log line per
/// requested frame. Frames are sequential in time; the first frame of the
/// shot's range is the initial state (t = 0).
#pragma once

#include "shot.h"

#include <optional>
#include <vector>

namespace sphfx {

struct SimStageOptions {
    std::optional<std::vector<int>> frames;  ///< subset of the shot's frames to write (default: all)
    bool quiet = false;
};

struct SimStageResult {
    int framesWritten = 0;
    std::size_t particles = 0;
    double seconds = 0;
};

/// Resolved numbers a user checks before a long run (`sphfx check`).
struct ShotSummary {
    std::size_t particles = 0;
    std::vector<std::size_t> particlesPerFluid;
    std::vector<float> massPerFluid;
    float kernelRadius = 0, soundSpeed = 0;
    double estimatedDtSeconds = 0, substepsPerFrame = 0;
    double gridCells = 0;
    double estimatedBytes = 0;
    double loneParticleRadius = 0;  ///< surfacing: sphere a lone particle gives [m]
};
ShotSummary summarizeShot(const Shot& shot);

/// Throws SimulationError (frame/substep) or IoError; frames before the
/// failure stay on disk.
SimStageResult runSimStage(const Shot& shot, const SimStageOptions& opt);

} // namespace sphfx
