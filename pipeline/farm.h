/// @file farm.h
/// @brief Farm submission (Slurm): one job simulates, then a job array
/// surfaces chunks of frames and draws their previews once the simulation
/// succeeded. Every task calls the same idempotent
/// `sphfx sim|surface|preview --frames ...` a user would,
/// so a resubmission after a failure only does the frames still missing.
#pragma once

#include "shot.h"

#include <optional>
#include <string>
#include <vector>

namespace sphfx {

struct FarmOptions {
    std::string engine = "slurm";
    std::optional<std::vector<int>> frames;
    int chunk = 10;              ///< frames per surfacing task
    bool dryRun = false;
    std::vector<std::string> sets;  ///< --set overrides passed on to every task
    int ranks = 1;               ///< MPI ranks of the simulation job (srun --mpi=pmix)
    int threadsPerRank = 1;      ///< TBB threads of each rank (--cpus-per-task)
};

struct FarmPlan {
    bool needSim = false;
    std::string simScript, surfaceScript;
    std::vector<std::string> chunks;  ///< frame list of each surfacing task
};

/// Work out what is still to do and write the job scripts' text.
FarmPlan planFarm(const Shot& shot, const FarmOptions& opt, const std::string& binary);

/// Submit with sbatch (or print with dryRun). Returns the text it printed.
/// Throws IoError if sbatch fails.
std::string submitFarm(const Shot& shot, const FarmOptions& opt, const std::string& binary);

} // namespace sphfx
