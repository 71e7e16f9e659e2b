// sphfx command line. Only this file catches errors and chooses exit codes:
//   0 done, 2 bad input (shot file, options), 3 failed frame(s), 4 locked by
//   another run or interrupted (SIGINT/SIGTERM, at a frame boundary), 1 anything else.
// Under an MPI launcher (mpirun, srun --mpi=pmix) every rank runs this; errors
// every rank meets alike (the shot, a failed substep, an interrupt) are
// printed by rank 0 and end all ranks normally with their code; an error of
// one rank alone (I/O, the lock) ends all of them through MPI_Abort with it.
#include "content_hash.h"
#include "errors.h"
#include "farm.h"
#include "interrupt.h"
#include "frame_range.h"
#include "huge_pages.h"
#include "mesh_field.h"
#include "mpi_comm.h"
#include "shot.h"
#include "shot_keys.h"
#include "peak_rss.h"
#include "preview_stage.h"
#include "scene.h"
#include "sim_stage.h"
#include "study.h"
#include "surface_io.h"
#include "surface_stage.h"
#include "solver.h"
#include "version.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <fmt/format.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>

using namespace sphfx;

namespace {

struct Common {
    std::string shot;
    std::vector<std::string> sets;
    std::string frames;
    int threads = 0;
    bool quiet = false;
    bool force = false;
    bool verbose = false;
    bool allKeys = false;
    int checkpointEvery = 1, checkpointsKept = 2;
};

Comm* gComm = nullptr;          // several ranks (mpi_comm.h), or null
bool gCollectiveError = false;  // the error that ended main is every rank's
bool rankZero() { return !gComm || gComm->rank() == 0; }
std::string rankPrefix() { return gComm && gComm->size() > 1 ? fmt::format("rank {}: ", gComm->rank()) : ""; }

void addShotOptions(CLI::App* sub, Common& c, bool withFrames) {
    sub->add_option("shot", c.shot, "Shot file (YAML)")->required();
    sub->add_option("--set", c.sets, "Override a shot key, e.g. --set particle_spacing=0.01 "
                                     "--set fluids.water.viscosity=0.1 (same validation as the file)")
        ->take_all();
    if (withFrames) {
        sub->add_option("--frames", c.frames, "Frames to write: 1-100, 1-100x2, 5,7,9-12 (default: the shot's)");
        sub->add_option("--threads", c.threads, "Worker threads (default: all cores)")->check(CLI::PositiveNumber);
        sub->add_flag("-q,--quiet", c.quiet, "No progress output");
        sub->add_flag("--force", c.force, "Recompute frames even when their manifest matches");
        sub->add_flag("-v,--verbose", c.verbose, "Also print each frame's full log record");
        sub->add_option("--checkpoint-every", c.checkpointEvery, "Simulation frames between checkpoints (default 1)")
            ->check(CLI::PositiveNumber);
        sub->add_option("--keep-checkpoints", c.checkpointsKept, "Newest checkpoints kept (default 2)")
            ->check(CLI::PositiveNumber);
    }
}

int runCheck(const Common& c) {
    const Shot shot = loadShot(c.shot, c.sets);
    // Refuse by the estimate first: a level set that cannot fit is never
    // started. Then build them (their real memory goes into the summary).
    refuseIfTooBig(shot, summarizeShot(shot));
    for (const auto& m : shot.meshes)
        if (m.field) m.field->get();
    ShotSummary s = summarizeShot(shot);
    // Several sources may overlap (they are a union, sources.h): count the
    // particles the run will start with and name the overlaps. One source
    // (a 10M-particle flood) keeps the summary's count.
    std::size_t sources = 0;
    for (const auto& f : shot.sim.fluids) sources += f.boxSources.size() + f.fills.size();
    // Fluid filled inside a collider is removed when the run starts
    // (SphCore): count it the same way, so that check's particle count is
    // the run's and the TD learns which collider took how much.
    const bool colliders = std::any_of(shot.sim.scene.colliders.begin(), shot.sim.scene.colliders.end(),
                                       [](const ColliderParams& c) { return c.shape != nullptr; });
    std::vector<std::string> overlapWarnings;
    std::size_t filled = 0;
    if (sources > 1 || (colliders && s.particles > 0)) {
        uint32_t nextId = 0;
        ParticleFrame init = initialParticles(shot, nextId, overlapWarnings);
        filled = init.size();
        if (colliders) {
            const SceneDynamics scene(shot.sim);
            const double t0 = -shot.sim.solver.prerollSeconds;  // where the run starts (SphCore removes them there)
            const std::vector<uint64_t> inside = scene.countInsideColliders(init, t0);
            for (std::size_t i = 0; i < inside.size(); ++i)
                if (inside[i])
                    overlapWarnings.push_back(fmt::format(
                        "{}: collider '{}': {} of the {} particles the sources fill ({:.1f} %) start inside it and are "
                        "removed when the simulation starts (the first frame's log: removed_inside_collider)",
                        shot.file.string(), shot.sim.scene.colliders[i].name, inside[i], filled,
                        100.0 * double(inside[i]) / double(filled)));
            scene.removeInsideColliders(init, t0);
        }
        s.particles = init.size();
        std::fill(s.particlesPerFluid.begin(), s.particlesPerFluid.end(), 0);
        for (std::size_t i = 0; i < init.size(); ++i) ++s.particlesPerFluid[init.fluid.empty() ? 0 : init.fluid[i]];
    }
    fmt::print("shot            {}\n", c.shot);
    fmt::print("frames          {} ({} frames at {} fps, {:.4g} s)\n", shot.framesText, shot.frames.size(),
               shot.sim.fps, shot.frameTime(shot.lastFrame()));
    if (const double T = shot.sim.solver.prerollSeconds; T > 0)
        fmt::print("pre-roll        {:.4g} s simulated before frame {} (~{:.0f} substeps at rest, in {} advances of a "
                   "frame; the first frame's cache is its end)\n",
                   T, shot.firstFrame(), std::ceil(T / s.estimatedDtSeconds), long(std::ceil(T * shot.sim.fps - 1e-9)));
    fmt::print("output          {}\n", shot.outputDir.string());
    fmt::print("particles       {}{}\n", s.particles,
               filled > s.particles ? fmt::format(" ({} filled, {} inside colliders removed)", filled, filled - s.particles)
                                    : "");
    for (std::size_t i = 0; i < shot.sim.fluids.size(); ++i) {
        const auto& f = shot.sim.fluids[i];
        fmt::print("  fluid '{}'    {} particles, mass {:.6g} kg, rest density {} kg/m^3, viscosity {} Pa s{}\n", f.name,
                   s.particlesPerFluid[i], s.massPerFluid[i], f.restDensity, f.viscosity,
                   solverMethod(shot.sim.solver.method).usesStiffness
                       ? fmt::format(", stiffness {} m^2/s^2 (sound speed {:.4g} m/s)", f.stiffness, std::sqrt(f.stiffness))
                       : "");
    }
    if (s.emittedMax)
        fmt::print("  emitters      {} emitter(s), up to {} particles alive at once\n", shot.sim.scene.emitters.size(),
                   s.emittedMax);
    for (std::size_t i = 0; i < shot.sim.scene.emitters.size(); ++i) {
        // where an emitter's particles start (scene.cpp, emit)
        const EmitterParams& e = shot.sim.scene.emitters[i];
        const float sp = shot.sim.particleSpacing;
        const auto lattice = emitterLattice(e, sp);
        if (!(e.rate > 0))
            fmt::print("  emitter {}     emits nothing (rate 0)\n", i);
        else if (!lattice.empty())
            fmt::print("  emitter {}     disc on a lattice of {} points: a point's particles {:.3g} spacings apart "
                       "along the stream\n",
                       i, lattice.size(), std::fabs(e.normalSpeed()) * double(lattice.size()) / e.rate / sp);
        else
            fmt::print("  emitter {}     {} on random points{}\n", i,
                       e.shape == EmitterParams::Shape::Box    ? "box"
                       : e.shape == EmitterParams::Shape::Mesh ? "mesh surface"
                                                               : "disc",
                       e.shape == EmitterParams::Shape::Disc ? " (its velocity does not leave the disc)"
                                                             : ": pairs can start closer than the spacing");
    }
    for (const auto& m : shot.meshes) {
        fmt::print("mesh            {}: {} ({} triangles, {}{}, volume {:.6g} m^3{})\n", m.key, m.file, m.triangles,
                   m.closed ? "closed" : fmt::format("open: {} boundary edges", m.boundaryEdges),
                   m.degenerateDropped ? fmt::format(", {} zero-area dropped", m.degenerateDropped) : "", m.volume,
                   m.field ? fmt::format(", level set {:.2f} s, {:.1f} MiB (estimated {:.1f}){}", m.field->info().seconds,
                                         m.field->info().bytes / (1024.0 * 1024.0),
                                         m.field->estimatedBytes() / (1024.0 * 1024.0),
                                         m.clipped ? fmt::format(", cut to the {} triangles within reach of the domain",
                                                                 m.trianglesInReach)
                                                   : "")
                           : ", no level set (out of reach of the domain)");
    }
    for (const auto& c : shot.sim.scene.colliders)
        fmt::print("collider        '{}'{}, restitution {}, friction {}\n", c.name,
                   c.motion.animated() ? " (animated)" : "", c.restitution, c.friction);
    if (!shot.sim.scene.forces.empty()) fmt::print("forces          {}\n", shot.sim.scene.forces.size());
    if (shot.sim.scene.openFaces) fmt::print("open faces      {}: fluid crossing them is removed\n", faceList(shot.sim.scene.openFaces));
    {
        const SolverParams& sp = shot.sim.solver;
        fmt::print("solver          {}\n", solverMethod(sp.method).describe(sp));
    }
    fmt::print("spacing         {} m\n", shot.sim.particleSpacing);
    fmt::print("kernel radius   {:.6g} m ({} x spacing)\n", s.kernelRadius, shot.sim.solver.kernelRatio);
    fmt::print("time step       ~{:.4g} s at rest (~{:.1f} substeps per frame)\n", s.estimatedDtSeconds,
               s.substepsPerFrame);
    fmt::print("grid            sparse: only cells holding particles are stored ({:.0f} cells along the longest axis)\n",
               s.gridCellsPerAxis);
    fmt::print("memory          ~{:.1f} MiB estimated\n", s.estimatedBytes / (1024.0 * 1024.0));
    fmt::print("surface         voxel {:.4g} m, metaball radius {:.4g} m, lone-particle sphere radius {:.4g} m\n",
               shot.surface.voxelSize, shot.surface.kernelRadius, s.loneParticleRadius);
    {
        const Camera cam = previewCamera(shot);
        fmt::print("preview         {}x{}, camera at ({:.4g}, {:.4g}, {:.4g}) looking at ({:.4g}, {:.4g}, {:.4g}), fov {} deg, "
                   "red at {:.3g} m/s -> {}\n",
                   shot.preview.width, shot.preview.height, cam.eye[0], cam.eye[1], cam.eye[2], cam.target[0],
                   cam.target[1], cam.target[2], cam.fovDegrees, shot.preview.speedMax,
                   shot.previewPath(shot.firstFrame()).string());
        const Box3 st = previewStage(shot);
        if (stagedInDomain(shot, st) && !shot.preview.hasPosition)
            fmt::print("                framed on the shot's stage [{:.4g}, {:.4g}, {:.4g}] to [{:.4g}, {:.4g}, {:.4g}], "
                       "not the whole domain (what the shot puts in it reaches across less than a third of it)\n",
                       st.min[0], st.min[1], st.min[2], st.max[0], st.max[1], st.max[2]);
    }
    fmt::print("particle cache  {}\n", shot.particlePath(shot.firstFrame()).string());
    for (const std::string& part : shot.surfaceParts())
        fmt::print("mesh / volume   {} / {}{}\n", shot.meshPath(shot.firstFrame(), part).string(),
                   shot.volumePath(shot.firstFrame(), part).string(),
                   part.empty() ? "" : fmt::format(" (fluid '{}')", part));
    if (!shot.outputs.points.empty()) {
        // Exact but for the header: a fixed row per particle. Solvers keep
        // pressure; several fluids add `fluid`, death times `life_left`.
        const std::size_t row =
            pointsPlyBytesPerParticle(true, shot.sim.fluids.size() > 1, carriesDeathTimes(shot.sim.scene));
        auto size = [](double bytes) {
            const char* units[] = {"KiB", "MiB", "GiB", "TiB"};
            int u = 0;
            for (bytes /= 1024; bytes >= 1024 && u < 3; ++u) bytes /= 1024;
            return fmt::format("{:.3g} {}", bytes, units[u]);
        };
        const double first = double(s.particles) * row, most = double(s.particles + s.emittedMax) * row;
        fmt::print("points          {} (PLY, written with the surfaces): {} bytes a particle, {} a frame at the "
                   "start{}, at most {} for the {} frames\n",
                   shot.pointsPath(shot.firstFrame()).string(), row, size(first),
                   s.emittedMax ? ", up to " + size(most) + " with the emitted particles" : "",
                   size(most * double(shot.frames.size())), shot.frames.size());
    }
    fmt::print("log             {}\n", shot.logPath().string());
    if (s.particles == 0 && s.emittedMax == 0) fmt::print("warning: the shot has no particles\n");
    for (const auto& w : shot.warnings) fmt::print("warning: {}\n", w);
    for (const auto& w : overlapWarnings) fmt::print("warning: {}\n", w);
    // The keys the shot gives (all of them with --keys), from the key table:
    // what each decides is what `status` and the stages invalidate on.
    fmt::print("keys            {} read, {} given; params hash sim {} surface {}\n", shot.keys.size(),
               std::count_if(shot.keys.begin(), shot.keys.end(), [](const KeyValue& k) { return k.given; }),
               hex64(simParamsHash(shot)), hex64(surfaceParamsHash(shot)));
    for (const auto& k : shot.keys)
        if (k.given || c.allKeys)
            fmt::print("  {:<44} {:<24} ({}{})\n", k.path, k.value, affectsName(k.spec->affects),
                       k.given ? "" : ", default");
    refuseIfTooBig(shot, s);
    fmt::print("memory limit    {:.1f} GiB: fits\n", memoryLimitBytes() / double(1 << 30));
    return 0;
}

int runKeys(bool markdown) {
    if (markdown) {
        fmt::print("{}", keyTableMarkdown(shotKeyTable()));
        return 0;
    }
    for (const auto& k : shotKeyTable().keys())
        fmt::print("{:<48} {:<22} {:<14} {}\n", k.path, k.type, k.kind == KeyKind::Value ? affectsName(k.affects) : "",
                   k.dflt);
    return 0;
}

std::optional<std::vector<int>> framesOption(const Common& c) {
    if (c.frames.empty()) return std::nullopt;
    try {
        return parseFrameRange(c.frames);
    } catch (const std::invalid_argument& e) {
        throw ShotError(fmt::format("--frames: {} (got '{}', expected e.g. 1-48, 1-48x2 or 5,7,9-12)", e.what(), c.frames));
    }
}

std::unique_ptr<tbb::global_control> threadLimit(const Common& c) {
    if (c.threads <= 0) return nullptr;
    return std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, c.threads);
}

SimStageOptions simOptions(const Common& c) {
    SimStageOptions opt;
    opt.quiet = c.quiet;
    opt.verbose = c.verbose;
    opt.force = c.force;
    opt.checkpointEvery = c.checkpointEvery;
    opt.checkpointsKept = c.checkpointsKept;
    opt.frames = framesOption(c);
    opt.comm = gComm;
    return opt;
}

SurfaceStageOptions surfaceOptions(const Common& c) {
    SurfaceStageOptions opt;
    opt.quiet = c.quiet;
    opt.verbose = c.verbose;
    opt.force = c.force;
    opt.frames = framesOption(c);
    return opt;
}

int runSurface(const Common& c) {
    const Shot shot = loadShot(c.shot, c.sets);
    const auto threads = threadLimit(c);
    const SurfaceStageResult r = runSurfaceStage(shot, surfaceOptions(c));
    if (!c.quiet)
        fmt::print(stderr, "surface: {} frame(s) written, {} up to date, {:.2f} s, peak RSS {:.0f} MiB -> {}\n",
                   r.framesWritten, r.framesUpToDate, r.seconds, r.peakRssBytes / kMiB,
                   shot.meshPath(shot.firstFrame()).parent_path().string());
    return 0;
}

int runPreview(const Common& c, bool noMovie) {
    const Shot shot = loadShot(c.shot, c.sets);
    PreviewStageOptions opt;
    opt.quiet = c.quiet;
    opt.verbose = c.verbose;
    opt.force = c.force;
    opt.frames = framesOption(c);
    opt.movie = !noMovie;
    const PreviewStageResult r = runPreviewStage(shot, opt);
    if (!c.quiet) {
        fmt::print(stderr, "preview: {} frame(s) written, {} up to date, {:.2f} s ({:.3f} s per frame drawing), peak RSS "
                           "{:.0f} MiB -> {}\n",
                   r.framesWritten, r.framesUpToDate, r.seconds,
                   r.framesWritten ? r.renderSeconds / r.framesWritten : 0.0, r.peakRssBytes / kMiB,
                   shot.previewPath(shot.firstFrame()).parent_path().string());
        if (!r.contactSheet.empty()) fmt::print(stderr, "contact sheet: {}\n", r.contactSheet);
        if (!r.movie.empty()) fmt::print(stderr, "movie: {}\n", r.movie);
        if (!r.note.empty()) fmt::print(stderr, "{}\n", r.note);
    }
    return 0;
}

int runStatus(const Common& c, bool asJson) {
    const Shot shot = loadShot(c.shot, c.sets);
    const uint64_t simHash = simParamsHash(shot), surfHash = surfaceParamsHash(shot), prevHash = previewParamsHash(shot);
    nlohmann::json j;
    j["shot"] = c.shot;
    for (const std::string stage : {"sim", "surface", "preview"}) {
        std::vector<int> done, stale, missing, failed;
        for (int f : shot.frames) {
            namespace fs = std::filesystem;
            bool ok = false, bad = false, exists = false;
            if (stage == "sim") {
                ok = simFrameUpToDate(shot, f, simHash);
                bad = simFrameFailed(shot, f);
                exists = fs::exists(shot.particlePath(f));
            } else if (stage == "surface") {
                ok = surfaceFrameUpToDate(shot, f, surfHash);
                bad = surfaceFrameFailed(shot, f);
                for (const std::string& part : shot.surfaceParts())
                    exists = exists || fs::exists(shot.meshPath(f, part)) || fs::exists(shot.volumePath(f, part));
                exists = exists || (!shot.outputs.points.empty() && fs::exists(shot.pointsPath(f)));
            } else {
                ok = previewFrameUpToDate(shot, f, prevHash);
                exists = fs::exists(shot.previewPath(f));
            }
            (ok ? done : bad ? failed : exists ? stale : missing).push_back(f);
        }
        j[stage] = {{"done", formatFrameList(done)},       {"stale", formatFrameList(stale)},
                    {"missing", formatFrameList(missing)}, {"failed", formatFrameList(failed)},
                    {"done_count", done.size()},           {"stale_count", stale.size()},
                    {"missing_count", missing.size()},     {"failed_count", failed.size()}};
        if (!asJson)
            fmt::print("{:8} done {:>5} [{}]  stale {:>5} [{}]  missing {:>5} [{}]  failed {:>5} [{}]\n", stage,
                       done.size(), formatFrameList(done), stale.size(), formatFrameList(stale), missing.size(),
                       formatFrameList(missing), failed.size(), formatFrameList(failed));
    }
    if (asJson) fmt::print("{}\n", j.dump(2));
    return 0;
}

int runShot(const Common& c, const std::string& stage) {
    const Shot shot = loadShot(c.shot, c.sets);
    const auto threads = threadLimit(c);
    if (stage == "sim" || stage == "all") {
        const SimStageResult r = runSimStage(shot, simOptions(c));
        if (!c.quiet)
            fmt::print(stderr, "sim: {} frame(s) written, {} up to date, {:.2f} s, peak RSS {:.0f} MiB\n",
                       r.framesWritten, r.framesUpToDate, r.seconds, r.peakRssBytes / kMiB);
    }
    if (stage == "surface" || stage == "all") {
        const SurfaceStageResult r = runSurfaceStage(shot, surfaceOptions(c));
        if (!c.quiet)
            fmt::print(stderr, "surface: {} frame(s) written, {} up to date, {:.2f} s, peak RSS {:.0f} MiB\n",
                       r.framesWritten, r.framesUpToDate, r.seconds, r.peakRssBytes / kMiB);
    }
    return 0;
}

int runSim(const Common& c) {
    const Shot shot = loadShot(c.shot, c.sets);
    const auto threads = threadLimit(c);
    const SimStageResult r = runSimStage(shot, simOptions(c));
    if (!c.quiet && rankZero())
        fmt::print(stderr, "sim: {} frame(s) written, {} up to date{}, {} particles, {:.2f} s, peak RSS {:.0f} MiB -> {}\n",
                   r.framesWritten, r.framesUpToDate,
                   r.resumedFromFrame >= 0 ? fmt::format(", resumed from the checkpoint of frame {}", r.resumedFromFrame) : "",
                   r.particles, r.seconds, r.peakRssBytes / kMiB,
                   shot.particlePath(shot.firstFrame()).parent_path().string());
    return 0;
}

} // namespace

int runMain(int argc, char** argv) {
    CLI::App app{"sphfx: SPH fluid simulation for visual effects (shot YAML -> particle caches)"};
    app.set_version_flag("--version", std::string("sphfx ") + kSphfxVersion);
    app.require_subcommand(1);
    Common c;
    CLI::App* sim = app.add_subcommand("sim", "Simulate a shot and write per-frame particle caches");
    addShotOptions(sim, c, true);
    CLI::App* surface = app.add_subcommand("surface", "Surface cached frames: OBJ meshes and VDB volumes");
    addShotOptions(surface, c, true);
    CLI::App* run = app.add_subcommand("run", "Simulate, then surface; resumes and skips up-to-date frames");
    addShotOptions(run, c, true);
    std::string stage = "all";
    run->add_option("--stage", stage, "Stages to run")->check(CLI::IsMember({"sim", "surface", "all"}));
    CLI::App* preview = app.add_subcommand("preview", "Draw each frame to a PNG (surface, else particles by speed), "
                                                     "a contact sheet and an mp4 (with ffmpeg)");
    addShotOptions(preview, c, true);
    bool noMovie = false;
    preview->add_flag("--no-movie", noMovie, "Do not make the mp4 even when ffmpeg is installed");
    CLI::App* status = app.add_subcommand("status", "Per stage: frames done, stale, missing");
    addShotOptions(status, c, false);
    bool asJson = false;
    status->add_flag("--json", asJson, "Machine-readable output");
    CLI::App* farm = app.add_subcommand("farm", "Render-farm submission");
    CLI::App* submit = farm->add_subcommand("submit", "Submit the shot: a simulation job, then a surfacing array");
    farm->require_subcommand(1);
    addShotOptions(submit, c, false);
    FarmOptions fo;
    submit->add_option("--engine", fo.engine, "Farm scheduler")->check(CLI::IsMember({"slurm"}));
    submit->add_option("--frames", c.frames, "Frames (default: the shot's)");
    submit->add_option("--chunk", fo.chunk, "Frames per surfacing task")->check(CLI::PositiveNumber);
    submit->add_option("--ranks", fo.ranks, "MPI ranks of the simulation job (srun --mpi=pmix; default 1: one process)")
        ->check(CLI::PositiveNumber);
    submit->add_option("--threads-per-rank", fo.threadsPerRank, "Worker threads of each rank (its --cpus-per-task)")
        ->check(CLI::PositiveNumber);
    submit->add_flag("--dry-run", fo.dryRun, "Print the job scripts and commands, submit nothing");
    CLI::App* check = app.add_subcommand("check", "Validate a shot and print its resolved parameters");
    addShotOptions(check, c, false);
    check->add_flag("--keys", c.allKeys, "Also list the keys left at their defaults");
    CLI::App* keys = app.add_subcommand("keys", "List every shot key: type, what it affects, default");
    bool markdown = false;
    keys->add_flag("--markdown", markdown, "As the README's Markdown table");
    CLI::App* study = app.add_subcommand("study", "Run a reference scene over a grid of settings: CSV + Pareto plot");
    std::string studyFile;
    long studyPoint = -1;
    study->add_option("STUDY", studyFile, "Study file (YAML)")->required()->check(CLI::ExistingFile);
    study->add_option("--point", studyPoint, "Run only this grid point and print its result as JSON (internal)");
    study->add_option("--threads", c.threads, "Worker threads per run (default: all cores)")->check(CLI::PositiveNumber);
    study->add_flag("-q,--quiet", c.quiet, "No progress output");
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        const int rc = app.exit(e);
        return rc == 0 ? 0 : 2;
    }
    installInterruptHandlers();
    if (gComm && gComm->size() > 1 && !*sim) {
        gCollectiveError = true;
        if (rankZero())
            fmt::print(stderr, "error: only `sphfx sim` runs over several ranks ({} started by an MPI launcher); run "
                               "the other commands as one process\n",
                       gComm->size());
        return 2;
    }
    try {
        if (*check) return runCheck(c);
        if (*keys) return runKeys(markdown);
        if (*study) {
            const StudySpec spec = loadStudy(studyFile);
            if (studyPoint >= 0) {
                const auto threads = threadLimit(c);
                fmt::print("{}\n", runStudyPoint(spec, std::size_t(studyPoint)));
                return 0;
            }
            StudyOptions so;
            so.quiet = c.quiet;
            so.threads = c.threads;
            so.self = std::filesystem::canonical("/proc/self/exe").string();
            return runStudy(spec, so) == 0 ? 0 : 3;
        }
        if (*sim) return runSim(c);
        if (*surface) return runSurface(c);
        if (*preview) return runPreview(c, noMovie);
        if (*run) return runShot(c, stage);
        if (*submit) {
            const Shot shot = loadShot(c.shot, c.sets);
            fo.frames = framesOption(c);
            fo.sets = c.sets;
            fmt::print("{}", submitFarm(shot, fo, std::filesystem::canonical("/proc/self/exe").string()));
            return 0;
        }
        if (*status) return runStatus(c, asJson);
    } catch (const ShotError& e) {
        gCollectiveError = true;
        if (rankZero()) fmt::print(stderr, "error: {}\n", e.what());
        return 2;
    } catch (const GeometryError& e) {  // level sets are built before the first frame: input
        gCollectiveError = true;
        if (rankZero()) fmt::print(stderr, "error: {}\n", e.what());
        return 2;
    } catch (const std::bad_alloc&) {
        fmt::print(stderr, "\n{}error: out of memory ({}); lower the shot's resolution or set SPHFX_MEMORY_LIMIT to the "
                           "memory this machine really has free\n", rankPrefix(), c.shot);
        return *check ? 2 : 3;
    } catch (const Interrupted& e) {
        gCollectiveError = true;
        if (rankZero()) fmt::print(stderr, "\n{}\n", e.what());
        return 4;
    } catch (const LockedError& e) {
        fmt::print(stderr, "error: {}\n", e.what());
        return 4;
    } catch (const SimulationError& e) {
        gCollectiveError = true;
        if (rankZero()) fmt::print(stderr, "\nerror: simulation failed: {}\n", e.what());
        return 3;
    } catch (const IoError& e) {
        fmt::print(stderr, "\n{}error: {}\n", rankPrefix(), e.what());
        return 3;
    } catch (const std::exception& e) {
        fmt::print(stderr, "\n{}error: {}\n", rankPrefix(), e.what());
        return 1;
    }
    return 0;
}

int main(int argc, char** argv) {
    reexecWithHugePages(argv);  // returns unless the program starts again with huge pages (huge_pages.h)
    std::unique_ptr<Comm> comm;
    if (launchedByMpi()) comm = startMpi(argc, argv);
    gComm = comm.get();
    const int rc = runMain(argc, argv);
    if (comm) {
        if (rc != 0 && !gCollectiveError && comm->size() > 1) abortMpi(rc);
        finishMpi();
    }
    return rc;
}
