/// @file sim_stage.h
/// @brief The simulation stage of a shot: build the initial particles, run
/// the solver frame by frame, write one particle cache and one log line per
/// requested frame. Frames are sequential in time; the first frame of the
/// shot's range is the initial state (t = 0).
#pragma once

#include "comm.h"

#include "shot.h"

#include <optional>
#include <vector>

namespace sphfx {

struct SimStageOptions {
    std::optional<std::vector<int>> frames;  ///< subset of the shot's frames to write (default: all)
    bool quiet = false;
    bool force = false;         ///< recompute even frames whose manifest matches
    bool verbose = false;  ///< also print each frame's log record to stderr
    int checkpointEvery = 1;    ///< frames between checkpoints
    int checkpointsKept = 2;    ///< older checkpoints are deleted
    /// Several ranks (mpirun / srun): every rank calls runSimStage with the
    /// same shot; rank 0 alone takes the lock, reads the manifests, chooses
    /// where to start and writes caches, checkpoints and the log.
    Comm* comm = nullptr;
};

struct SimStageResult {
    int framesWritten = 0;
    int framesUpToDate = 0;     ///< skipped: cache and manifest match
    int resumedFromFrame = -1;  ///< checkpoint frame the run started from (-1: the initial state)
    std::size_t particles = 0;
    double seconds = 0;
    double peakRssBytes = 0;    ///< the stage's peak resident memory (peak_rss.h)
};

/// Another process holds the stage's lock (exit code 4).
class LockedError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// Hash of everything that determines the simulation's output (resolved
/// parameters and program version).
uint64_t simParamsHash(const Shot& shot);
/// A frame's cache exists, its manifest names these parameters and the
/// cache's bytes hash to what the manifest recorded.
bool simFrameUpToDate(const Shot& shot, int frame, uint64_t paramsHash);
/// The frame's last attempt failed (non-finite state, max_substeps); the
/// marker goes when the frame is written.
bool simFrameFailed(const Shot& shot, int frame);

/// Resolved numbers a user checks before a long run (`sphfx check`).
struct ShotSummary {
    std::size_t particles = 0;    ///< at the start (boxes and fills)
    std::size_t emittedMax = 0;   ///< most emitted particles alive at once (bound)
    std::vector<std::size_t> particlesPerFluid;
    std::vector<float> massPerFluid;
    float kernelRadius = 0;
    double estimatedDtSeconds = 0, substepsPerFrame = 0;
    double gridCellsPerAxis = 0;  ///< neighbour-grid cells along the longest axis (stored sparsely)
    double estimatedBytes = 0;
    double levelSetBytes = 0;       ///< of that: mesh level sets (built, or estimated before building)
    double loneParticleRadius = 0;  ///< surfacing: sphere a lone particle gives [m]
};
ShotSummary summarizeShot(const Shot& shot);

/// The initial particles (buildInitialParticles) and one warning per source
/// that overlapped fluid an earlier source placed (naming the shot file,
/// the fluid and the source); `check` prints them, `sim` prints and logs them.
ParticleFrame initialParticles(const Shot& shot, uint32_t& nextId, std::vector<std::string>& overlapWarnings);

/// Memory a run may use: 80 % of this machine's RAM (or `SPHFX_MEMORY_LIMIT`
/// bytes from the environment, for farm nodes shared with other jobs).
double memoryLimitBytes();
/// Throw ShotError (naming the shot) if the estimate exceeds the limit:
/// refused before anything is allocated.
void refuseIfTooBig(const Shot& shot, const ShotSummary& s);

/// Resumable: frames whose cache and manifest match are kept; the run
/// starts from the newest valid checkpoint before the first frame to
/// compute (bitwise the same result as an uninterrupted run), or from the
/// initial state. Throws SimulationError (frame/substep), IoError or
/// LockedError; frames before a failure stay on disk.
SimStageResult runSimStage(const Shot& shot, const SimStageOptions& opt);

} // namespace sphfx
