#include "farm.h"

#include "atomic_file.h"
#include "errors.h"
#include "frame_range.h"
#include "sim_stage.h"
#include "preview_stage.h"
#include "shell.h"
#include "surface_stage.h"

#include <cstdio>
#include <fmt/format.h>
#include <set>

namespace sphfx {

namespace fs = std::filesystem;

namespace {
/// A log file pattern for an #SBATCH line: sbatch splits a directive at
/// spaces unless quoted (a shot in "my shot/" was refused: "Invalid
/// directive found in batch script: shot/out/logs/..."), reads \\ and \"
/// as escapes inside double quotes, and expands % (%% is a literal one).
std::string sbatchPath(const std::string& dir, const std::string& file) {
    if (dir.find('\n') != std::string::npos)
        throw ShotError(fmt::format("{}: a folder name with a line break cannot be given to sbatch", dir));
    std::string q = "\"";
    for (char c : dir) {
        if (c == '"' || c == '\\') q.push_back('\\');
        if (c == '%') q.push_back('%');
        q.push_back(c);
    }
    return q + "/" + file + "\"";
}

std::string setArgs(const FarmOptions& opt) {
    std::string a;
    for (const auto& s : opt.sets) a += " --set " + shellQuote(s);
    return a;
}
} // namespace

FarmPlan planFarm(const Shot& shot, const FarmOptions& opt, const std::string& binary) {
    if (opt.engine != "slurm") throw ShotError(fmt::format("--engine: unknown farm engine (got '{}', expected slurm)", opt.engine));
    if (opt.chunk < 1) throw ShotError(fmt::format("--chunk: must be >= 1 (got {})", opt.chunk));
    if (opt.ranks < 1) throw ShotError(fmt::format("--ranks: must be >= 1 (got {})", opt.ranks));
    if (opt.threadsPerRank < 1)
        throw ShotError(fmt::format("--threads-per-rank: must be >= 1 (got {})", opt.threadsPerRank));
    const std::vector<int> frames = opt.frames ? *opt.frames : shot.frames;
    const uint64_t simHash = simParamsHash(shot), surfHash = surfaceParamsHash(shot), prevHash = previewParamsHash(shot);
    FarmPlan plan;
    std::vector<int> surf;
    for (int f : frames) {
        const bool simOk = simFrameUpToDate(shot, f, simHash);
        plan.needSim = plan.needSim || !simOk;
        if (!simOk || !surfaceFrameUpToDate(shot, f, surfHash) || !previewFrameUpToDate(shot, f, prevHash))
            surf.push_back(f);
    }
    for (std::size_t i = 0; i < surf.size(); i += std::size_t(opt.chunk))
        plan.chunks.push_back(formatFrameList(
            std::vector<int>(surf.begin() + long(i), surf.begin() + long(std::min(surf.size(), i + std::size_t(opt.chunk))))));
    const std::string shotPath = fs::absolute(shot.file).string();
    const std::string logs = (shot.outputDir / "logs").string();
    const std::string all = formatFrameList(frames);
    if (opt.ranks == 1) {
        plan.simScript = fmt::format(
            "#!/bin/bash\n#SBATCH --job-name=sphfx-sim\n#SBATCH --output={}\n"
            "# simulate (resumes from its checkpoints; skips frames already done)\n"
            "exec {} sim {} --frames {} -q{}\n",
            sbatchPath(logs, "slurm-sim-%j.out"), shellQuote(binary), shellQuote(shotPath), shellQuote(all), setArgs(opt));
    } else {
        // One job of N tasks, the ranks started by srun through PMIx (OpenMPI
        // needs it: without --mpi=pmix it aborts); Slurm 22.05's srun does
        // not take -c from the job, hence SRUN_CPUS_PER_TASK. A rank that
        // exits with an error ends the others (--kill-on-bad-exit), as
        // mpirun does, instead of leaving them waiting for it.
        plan.simScript = fmt::format(
            "#!/bin/bash\n#SBATCH --job-name=sphfx-sim\n#SBATCH --output={}\n"
            "#SBATCH --ntasks={}\n#SBATCH --cpus-per-task={}\n"
            "# simulate over {} MPI ranks (resumes from its checkpoints, with any rank count;\n"
            "# skips frames already done)\n"
            "export SRUN_CPUS_PER_TASK=$SLURM_CPUS_PER_TASK\n"
            "exec srun --mpi=pmix --kill-on-bad-exit=1 -n {} {} sim {} --frames {} -q --threads {}{}\n",
            sbatchPath(logs, "slurm-sim-%j.out"), opt.ranks, opt.threadsPerRank, opt.ranks, opt.ranks, shellQuote(binary), shellQuote(shotPath),
            shellQuote(all), opt.threadsPerRank, setArgs(opt));
    }
    std::string list;
    for (const auto& c : plan.chunks) {
        if (!list.empty()) list.push_back(' ');
        list.append(shellQuote(c));
    }
    plan.surfaceScript = fmt::format(
        "#!/bin/bash\n#SBATCH --job-name=sphfx-surface\n#SBATCH --output={}\n"
        "#SBATCH --array=0-{}\n"
        "# one chunk of frames per task, listed here (not derived from SLURM_ARRAY_TASK_MAX);\n"
        "# surface it, then draw its previews (the last task to finish makes the contact sheet)\n"
        "CHUNKS=({})\nF=\"${{CHUNKS[$SLURM_ARRAY_TASK_ID]}}\"\n"
        "{} surface {} --frames \"$F\" -q{} && exec {} preview {} --frames \"$F\" -q{}\n",
        sbatchPath(logs, "slurm-surface-%A_%a.out"), plan.chunks.empty() ? 0 : plan.chunks.size() - 1, list, shellQuote(binary), shellQuote(shotPath), setArgs(opt),
        shellQuote(binary), shellQuote(shotPath), setArgs(opt));
    return plan;
}

std::string submitFarm(const Shot& shot, const FarmOptions& opt, const std::string& binary) {
    const FarmPlan plan = planFarm(shot, opt, binary);
    std::string out;
    if (!plan.needSim && plan.chunks.empty()) return "farm: every frame is up to date; nothing submitted\n";
    const fs::path dir = shot.outputDir / ".sphfx" / "farm";
    const fs::path simFile = dir / "sim.sbatch", surfFile = dir / "surface.sbatch";
    if (opt.dryRun) {
        if (plan.needSim) out += fmt::format("# {}\n{}\n", simFile.string(), plan.simScript);
        if (!plan.chunks.empty()) out += fmt::format("# {}\n{}\n", surfFile.string(), plan.surfaceScript);
        out += fmt::format("# would run: {}sbatch --parsable{} {}\n", plan.needSim ? "sbatch --parsable " + simFile.string() + " && " : "",
                           plan.needSim ? " --dependency=afterok:<sim job> --kill-on-invalid-dep=yes" : "",
                           surfFile.string());
        return out;
    }
    fs::create_directories(shot.outputDir / "logs");
    std::string simId;
    if (plan.needSim) {
        writeTextAtomically(simFile, plan.simScript);
        simId = runCommand("sbatch --parsable " + shellQuote(simFile.string()));
        out += fmt::format("submitted simulation job {}\n", simId);
    }
    if (!plan.chunks.empty()) {
        writeTextAtomically(surfFile, plan.surfaceScript);
        const std::string dep =
            simId.empty() ? "" : fmt::format(" --dependency=afterok:{} --kill-on-invalid-dep=yes", simId);
        const std::string arr = runCommand("sbatch --parsable" + dep + " " + shellQuote(surfFile.string()));
        out += fmt::format("submitted surfacing array {} ({} task(s): {})\n", arr, plan.chunks.size(),
                           fmt::join(plan.chunks, " "));
    }
    return out;
}

} // namespace sphfx
