#include "sim_stage.h"

#include "huge_pages.h"
#include "checkpoint.h"
#include "content_hash.h"
#include "atomic_file.h"
#include "errors.h"
#include "file_lock.h"
#include "frame_jobs.h"
#include "interrupt.h"
#include "mesh_field.h"
#include "frame_range.h"
#include "neighbor_grid.h"
#include "particle_cache.h"
#include "peak_rss.h"
#include "progress.h"
#include "solver.h"
#include "sources.h"
#include "surface_params.h"
#include "version.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <chrono>
#include <cmath>
#include <fstream>
#include <cstdlib>
#include <limits>
#include <set>
#include <unistd.h>


namespace sphfx {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

/// Bytes per particle while simulating: the method's solver state as
/// bench_solver measures it (SolverMethod::bytesPerParticle: WCSPH 85,
/// DFSPH 900), plus what writing a points cache holds at once (the OpenVDB
/// point grid's attribute copies, its point index and the compression
/// buffers). From measurements: configs/flood_10m.yaml (WCSPH) peaked at
/// 1751 MiB resident for 10,029,663 particles (183 bytes each) by its third
/// frame, the same shot at 1.02M particles at 217 MiB (~50 MiB of it the
/// program itself).
constexpr double kCacheWriteBytesPerParticle = 110.0;

/// Every key the shot read, resolved (defaults included): the log's record
/// of the parameters a run used.
json paramsJson(const Shot& shot) {
    json j = json::object();
    for (const auto& k : shot.keys) j[k.path] = k.value;
    return j;
}

json meshesJson(const Shot& shot) {
    json a = json::array();
    for (const auto& m : shot.meshes)
        a.push_back({{"key", m.key},
                     {"file", m.file},
                     {"hash", m.fileHash},
                     {"geometry_hash", m.geometryHash},
                     {"triangles", m.triangles},
                     {"degenerate_dropped", m.degenerateDropped},
                     {"boundary_edges", m.boundaryEdges},
                     {"non_manifold_edges", m.nonManifoldEdges},
                     {"closed", m.closed},
                     {"reversed", m.reversed},
                     {"volume", m.volume},
                     {"level_set_seconds", m.field && m.field->built() ? m.field->info().seconds : 0.0},
                     {"level_set_bytes", m.field && m.field->built() ? m.field->info().bytes : 0.0}});
    return a;
}

} // namespace

ShotSummary summarizeShot(const Shot& shot) {
    ShotSummary s;
    const SimParams& p = shot.sim;
    const SolverMethod& method = solverMethod(p.solver.method);
    s.kernelRadius = p.kernelRadius();
    for (const auto& f : p.fluids) {
        std::size_t n = 0;
        for (const auto& b : f.boxSources) {
            std::size_t c = 1;
            for (int a = 0; a < 3; ++a) c *= std::size_t(latticeCount(double(b.max[a]) - b.min[a], p.particleSpacing));
            n += c;
        }
        const double s3 = double(p.particleSpacing) * p.particleSpacing * p.particleSpacing;
        for (const auto& fill : f.fills) n += std::size_t(std::llround(fill.volume / s3));
        s.particlesPerFluid.push_back(n);
        s.particles += n;
        s.massPerFluid.push_back(latticeParticleMass(f.restDensity, p.particleSpacing, s.kernelRadius));
    }
    double dt = method.restStep(p);
    for (const auto& f : p.fluids)
        if (f.viscosity > 0)
            dt = std::min(dt, p.solver.viscousFactor * double(s.kernelRadius) * s.kernelRadius /
                                  (15.0 * f.viscosity / f.restDensity));
    // Emitters: at most rate x min(duration, lifetime) alive at once.
    const double shotSeconds = shot.frameTime(shot.lastFrame());
    for (const auto& e : p.scene.emitters) {
        double alive = std::max(0.0, std::min(shotSeconds, e.endSeconds) - e.startSeconds);
        if (e.lifetime > 0) alive = std::min(alive, e.lifetime);
        s.emittedMax += std::size_t(std::ceil(e.rate * alive));
    }
    s.estimatedDtSeconds = dt;
    s.substepsPerFrame = 1.0 / (p.fps * dt);
    s.gridCellsPerAxis = NeighborGrid::maxCellsPerAxis(p.domain, s.kernelRadius);
    SurfaceParams sp;
    sp.voxelSize = shot.surface.voxelSize;
    sp.kernelRadius = shot.surface.kernelRadius;
    sp.iso = shot.surface.iso;
    sp.particleSpacing = p.particleSpacing;
    s.loneParticleRadius = loneParticleRadius(sp);
    s.estimatedBytes = double(s.particles + s.emittedMax) *
                       (method.bytesPerParticle + kCacheWriteBytesPerParticle);
    // Level sets: what they hold once built, or the estimate of their build
    // (collider and fill meshes; a fill is built only from the initial state).
    for (const auto& m : shot.meshes)
        if (m.field) {
            const double b = m.field->built() ? m.field->info().bytes : m.field->estimatedBytes();
            s.levelSetBytes += b;
            s.estimatedBytes += b;
        }
    return s;
}

namespace {
fs::path stateDir(const Shot& shot) { return shot.outputDir / ".sphfx"; }
fs::path manifestPath(const Shot& shot, int f) { return stateDir(shot) / "sim" / fmt::format("frame.{:04d}.json", f); }
fs::path failedPath(const Shot& shot, int f) { return stateDir(shot) / "sim" / fmt::format("frame.{:04d}.failed", f); }
fs::path checkpointPath(const Shot& shot, int f) {
    return stateDir(shot) / "checkpoints" / fmt::format("sim.{:04d}.ckpt", f);
}

} // namespace

ParticleFrame initialParticles(const Shot& shot, uint32_t& nextId, std::vector<std::string>& overlapWarnings) {
    std::vector<SourceOverlap> overlaps;
    ParticleFrame init = buildInitialParticles(shot.sim, nextId, &overlaps);
    for (const auto& o : overlaps) {
        const FluidParams& fp = shot.sim.fluids[o.fluid];
        std::string what = fmt::format("fill source {} (sphere or mesh)", o.index + 1);
        if (o.box) {
            const Box3& b = fp.boxSources[std::size_t(o.index)];
            what = fmt::format("box source {} ([{}, {}, {}] to [{}, {}, {}])", o.index + 1, b.min[0], b.min[1],
                               b.min[2], b.max[0], b.max[1], b.max[2]);
        }
        overlapWarnings.push_back(fmt::format(
            "{}: fluid '{}', {}: {} of its {} particles left out, within half a spacing of fluid an earlier "
            "source placed (sources are a union: the overlap is filled once)",
            shot.file.string(), fp.name, what, o.dropped, o.filled));
    }
    return init;
}

uint64_t simParamsHash(const Shot& shot) {
    return hashString(shot.keysText(Affects::Simulation) + "|" + kSphfxVersion);
}

bool simFrameFailed(const Shot& shot, int f) { return fs::exists(failedPath(shot, f)); }

bool simFrameUpToDate(const Shot& shot, int f, uint64_t paramsHash) {
    const fs::path m = manifestPath(shot, f), cache = shot.particlePath(f);
    if (!fs::exists(m) || !fs::exists(cache)) return false;
    try {
        std::ifstream in(m);
        const json j = json::parse(in);
        return j.at("params_hash").get<std::string>() == hex64(paramsHash) &&
               j.at("cache_hash").get<std::string>() == hex64(hashFile(cache));
    } catch (const std::exception&) {
        return false;  // unreadable manifest: recompute
    }
}

double memoryLimitBytes() {
    if (const char* env = std::getenv("SPHFX_MEMORY_LIMIT")) {
        const double v = std::strtod(env, nullptr);
        if (v > 0) return v;
    }
    return 0.8 * double(::sysconf(_SC_PHYS_PAGES)) * double(::sysconf(_SC_PAGE_SIZE));
}

void refuseIfTooBig(const Shot& shot, const ShotSummary& s) {
    // Most of them from emitters: the rate or lifetime is what to change.
    const std::string fix = s.emittedMax > s.particles
                                ? fmt::format(" ({} filled, up to {} from emitters alive at once): lower an emitter's "
                                              "rate or give it a lifetime, or use a larger particle_spacing",
                                              s.particles, s.emittedMax)
                                : "; use a larger particle_spacing";
    if (s.particles + s.emittedMax > std::size_t(std::numeric_limits<int32_t>::max()))
        throw ShotError(fmt::format("{}: particles: {} particles, more than the 2^31 - 1 ids a cache holds (int32 "
                                    "`id`, as Houdini reads it){}",
                                    shot.file.string(), s.particles + s.emittedMax, fix));
    const double limit = memoryLimitBytes();
    // A level set that alone takes the limit is named with its shot line.
    for (const auto& m : shot.meshes) {
        if (!m.field || m.field->built() || m.field->estimatedBytes() <= 0.5 * limit) continue;
        throw ShotError(fmt::format(
            "{}: {}: {}: its level set needs ~{:.2f} GiB ({:.3g} band voxels around {:.4g} m^2 of surface within reach "
            "of the domain{}), more than half the {:.2f} GiB limit; use a larger voxel_size, check transform.scale "
            "(a mesh in millimetres needs scale: 0.001), or keep less of the mesh inside the domain",
            m.where, m.key, m.file, m.field->estimatedBytes() / double(1 << 30), m.field->estimatedVoxels(),
            m.areaInReach, m.clipped ? ", the rest cut away" : "", limit / double(1 << 30)));
    }
    if (s.estimatedBytes > limit)
        throw ShotError(fmt::format("{}: particles: the shot needs ~{:.2f} GiB ({} particles, "
                                    "{:.2f} GiB of mesh level sets), more than the {:.2f} GiB limit (80% of RAM or "
                                    "SPHFX_MEMORY_LIMIT){}{}",
                                    shot.file.string(), s.estimatedBytes / double(1 << 30), s.particles + s.emittedMax,
                                    s.levelSetBytes / double(1 << 30), limit / double(1 << 30), fix,
                                    s.levelSetBytes > 0.5 * s.estimatedBytes ? " or colliders' voxel_size" : ""));
}

namespace {
/// Rank 0's value on every rank (an exact maximum: the others offer less).
int fromRoot(Comm* comm, int v) {
    if (!comm) return v;
    return int(comm->maxAll(comm->rank() == 0 ? double(v) : -1e300));
}

/// The pre-roll (solver.preroll): from t = -T to the first frame's t = 0 in
/// advances one frame long, ending at -T + k / fps, so max_substeps keeps
/// its meaning per frame and an interrupt stops at one of their ends; their
/// statistics folded into the first frame's.
FrameStats preroll(FluidSolver& solver, const Shot& shot, int first, Comm* comm) {
    const double T = shot.sim.solver.prerollSeconds, fps = shot.sim.fps;
    FrameStats total;
    for (long k = 1;; ++k) {
        if (const int sig = comm ? int(comm->maxAll(interruptSignal())) : interruptSignal())
            throwInterrupted(sig, first);
        double end = -T + double(k) / fps;
        if (end > -1e-9 / fps) end = 0;  // the last one ends on the first frame exactly
        try {
            total.append(solver.advanceTo(end, first));
        } catch (const SimulationError& e) {
            throw SimulationError(fmt::format("pre-roll of {} s before frame {}, at t = {:.6g} s: {}", T, first,
                                              solver.particles().timeSeconds, e.what()),
                                  e.frame(), e.substep());
        }
        if (end == 0) return total;
    }
}
} // namespace

SimStageResult runSimStage(const Shot& shot, const SimStageOptions& opt) {
    const auto t0 = std::chrono::steady_clock::now();
    Comm* const comm = opt.comm && opt.comm->size() > 1 ? opt.comm : nullptr;
    const bool root = !comm || comm->rank() == 0;
    resetPeakRss();
    // Collider level sets are needed by every substep: build them now, so
    // their memory is in the estimate and their cost in the log. Fill shapes
    // are built only if the run starts from the initial state.
    refuseIfTooBig(shot, summarizeShot(shot));  // level sets by their estimate, before any is built
    for (const auto& m : shot.meshes)
        if (m.field && m.key.rfind("colliders", 0) == 0) m.field->get();
    const ShotSummary summary = summarizeShot(shot);
    std::vector<int> want = requestedFrames(shot, opt.frames);
    const std::set<int> wanted(want.begin(), want.end());
    const int last = want.empty() ? shot.firstFrame() : *wanted.rbegin();

    std::optional<FileLock> lock;
    if (root) {
        lock.emplace(stateDir(shot) / "sim.lock");
        if (!lock->held())
            throw LockedError(fmt::format("{} is locked: another sphfx run is simulating this shot",
                                          (stateDir(shot) / "sim.lock").string()));
        for (const fs::path& dir : {shot.particlePath(shot.firstFrame()).parent_path(), stateDir(shot) / "sim",
                                    stateDir(shot) / "checkpoints"})
            removeStaleTemporaries(dir);
    }
    const uint64_t paramsHash = simParamsHash(shot);
    SimStageResult res;
    res.particles = summary.particles;
    // The first requested frame that must be (re)computed.
    std::optional<int> firstStale;
    if (root)
        for (int f : wanted)
            if (opt.force || !simFrameUpToDate(shot, f, paramsHash)) {
                firstStale = f;
                break;
            }
    constexpr int kNone = std::numeric_limits<int>::min() + 1;
    if (const int fs = fromRoot(comm, firstStale.value_or(kNone)); fs != kNone) firstStale = fs;
    if (!firstStale) {
        res.framesUpToDate = int(wanted.size());
        res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    res.peakRssBytes = peakRssBytes();
        if (!opt.quiet) fmt::print(stderr, "[sim] all {} frame(s) up to date\n", wanted.size());
        return res;
    }
    for (int f : wanted) res.framesUpToDate += f < *firstStale ? 1 : 0;
    // Resume from the newest valid checkpoint before it.
    uint32_t nextId = 0;
    ParticleFrame init;
    for (const auto& w : shot.warnings)
        if (!opt.quiet && root) fmt::print(stderr, "warning: {}\n", w);
    // Rank 0 chooses the checkpoint; the other ranks read the one it chose.
    int resumeFrom = kNone;
    for (auto it = shot.frames.rbegin(); root && it != shot.frames.rend(); ++it) {
        if (*it >= *firstStale || opt.force) continue;
        const fs::path cp = checkpointPath(shot, *it);
        if (!fs::exists(cp)) continue;
        try {
            SimCheckpoint c = readCheckpoint(cp);
            if (c.paramsHash != paramsHash || c.particles.frame != *it) continue;
            init = std::move(c.particles);
            nextId = c.nextId;
            resumeFrom = *it;
            break;
        } catch (const IoError& e) {
            fmt::print(stderr, "warning: {}; ignoring it\n", e.what());
        }
    }
    resumeFrom = fromRoot(comm, resumeFrom);
    if (resumeFrom != kNone) {
        res.resumedFromFrame = resumeFrom;
        if (!root) {
            SimCheckpoint c = readCheckpoint(checkpointPath(shot, resumeFrom));
            init = std::move(c.particles);
            nextId = c.nextId;
        }
    }
    std::vector<std::string> overlapWarnings;
    if (res.resumedFromFrame < 0) {
        init = initialParticles(shot, nextId, overlapWarnings);
        init.frame = shot.firstFrame();
        // the pre-roll, if any, runs up to t = 0 (none: +0, not -0, in the caches' metadata)
        init.timeSeconds = shot.sim.solver.prerollSeconds > 0 ? -shot.sim.solver.prerollSeconds : 0.0;
        for (const auto& w : overlapWarnings)
            if (!opt.quiet && root) fmt::print(stderr, "warning: {}\n", w);
    }
    std::unique_ptr<FluidSolver> solver;
    try {
        solver = makeSolver(shot.sim, std::move(init), nextId, comm);
    } catch (const std::invalid_argument& e) {
        if (!comm) throw;
        throw ShotError(fmt::format("{}: {}", shot.file.string(), e.what()));  // too many ranks for the domain
    }

    FrameLog log;
    if (root) {
        log = FrameLog(shot.logPath(), "frame log");
        log.append(json{{"type", "run"},
                        {"ranks", comm ? comm->size() : 1},
                        {"shot", fs::absolute(shot.file).string()},
                        {"version", kSphfxVersion},
                        {"particles", solver->particles().size()},
                        {"source_overlaps", overlapWarnings},
                        {"frames_written", formatFrameList(want)},
                        {"first_stale", *firstStale},
                        {"resumed_from_frame", res.resumedFromFrame},
                        {"params_hash", hex64(paramsHash)},
                        {"params", paramsJson(shot)},
                        {"meshes", meshesJson(shot)},
                        {"warnings", shot.warnings},
                        {"huge_pages", hugePageMode()}}
                           .dump());
    }

    // Only a run from the initial state pre-rolls; a resumed one starts after it.
    const bool prerolls = res.resumedFromFrame < 0 && shot.sim.solver.prerollSeconds > 0;
    // Solves stopped at their iteration limit, per solve, over the frames
    // written: warned about once at the end, naming the key.
    struct Unconverged {
        const char* what;  // "density" or "divergence"
        const char* key;   // its iteration limit's key
        int limit;
        long solves = 0, stopped = 0;
        std::vector<int> frames;
        double worst = 0;  // largest compression at the end of such a frame
    };
    Unconverged density{"density", "max_density_iterations", shot.sim.solver.maxDensityIterations, 0, 0, {}, 0},
        divergence{"divergence", "max_divergence_iterations", shot.sim.solver.maxDivergenceIterations, 0, 0, {}, 0};
    // Emitted particles dropped because fluid filled their place, per emitter.
    std::vector<uint64_t> blocked(shot.sim.scene.emitters.size(), 0);
    std::vector<std::vector<int>> blockedFrames(blocked.size());
    // The progress counts the frames this run advances through: after the
    // checkpoint it resumed from, up to the last requested one, requested or
    // not (frames simulated only to reach the requested ones are work too).
    // Counting the requested ones instead, a run resumed from frame 22 of 49
    // ended at "27/49 ... ETA 0:11".
    int toAdvance = 0;
    for (int f : shot.frames)  // (the loop's tests below)
        if (f <= last && !(res.resumedFromFrame >= 0 && f <= res.resumedFromFrame)) ++toAdvance;
    int advanced = 0;
    Progress progress("sim", toAdvance, opt.quiet || !root ? Progress::Mode::Quiet : Progress::Mode::Auto);
    res.particles = solver->particles().size();
    int sinceCheckpoint = 0;
    for (int f : shot.frames) {
        if (f > last) break;
        if (res.resumedFromFrame >= 0 && f <= res.resumedFromFrame) continue;
        // several ranks: all stop at the same frame boundary
        if (const int sig = comm ? int(comm->maxAll(interruptSignal())) : interruptSignal()) throwInterrupted(sig, f);
        const auto tf = std::chrono::steady_clock::now();
        const double frameStart = solver->particles().timeSeconds, frameEnd = shot.frameTime(f);
        const std::size_t particlesNow = solver->particles().size();
        // Within a long frame (millions of particles: minutes each), show it moving.
        const bool prerolled = prerolls && f == shot.firstFrame();
        solver->setSubstepObserver([&, frameStart, frameEnd, particlesNow, f, prerolled](double t, int sub) {
            progress.within(advanced, frameEnd > frameStart ? (t - frameStart) / (frameEnd - frameStart) : 1.0, [&] {
                return fmt::format("frame {}{} | substep {} | t {:.5f} s | {} particles", f,
                                   prerolled ? " (pre-roll)" : "", sub, t, particlesNow);
            });
        });
        FrameStats st;
        try {
            st = prerolled ? preroll(*solver, shot, f, comm) : solver->advanceTo(frameEnd, f);
        } catch (const SimulationError& e) {
            if (root) writeTextAtomically(failedPath(shot, f), json{{"frame", f}, {"error", e.what()}}.dump(2));
            throw;
        }
        std::vector<int64_t> rankRss;  // several ranks: each one's peak, for the log
        if (comm) {
            rankRss.assign(std::size_t(comm->size()), 0);
            rankRss[std::size_t(comm->rank())] = int64_t(peakRssBytes());
            comm->sumAll(rankRss);
        }
        if (!root) continue;  // rank 0 writes
        ++advanced;
        // A frame advanced through but not written (its line says why).
        auto passed = [&](const char* why) {
            progress.update(advanced,
                            fmt::format("frame {} | {} substeps | {} particles | {}", f, st.substeps,
                                        solver->particles().size(), why),
                            st.substeps > 0 && !prerolled);
        };
        const double simSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - tf).count();
        if (++sinceCheckpoint >= opt.checkpointEvery || prerolled) {  // a pre-roll is not run twice
            sinceCheckpoint = 0;
            writeCheckpoint(checkpointPath(shot, f), SimCheckpoint{solver->particles(), solver->nextId(), paramsHash});
            // keep the newest K of all checkpoints on disk (earlier runs' too)
            std::vector<std::pair<int, fs::path>> all;
            std::error_code ec;
            for (fs::directory_iterator it(checkpointPath(shot, f).parent_path(), ec), end; !ec && it != end;
                 it.increment(ec)) {
                int frame = 0;
                if (std::sscanf(it->path().filename().c_str(), "sim.%d.ckpt", &frame) == 1)
                    all.emplace_back(frame, it->path());
            }
            std::sort(all.begin(), all.end());
            for (std::size_t i = 0; i + std::size_t(opt.checkpointsKept) < all.size(); ++i) fs::remove(all[i].second, ec);
        }
        if (!wanted.count(f)) {
            passed("not requested: on the way to the requested frames");
            continue;
        }
        if (f < *firstStale) {  // counted above
            passed("cache up to date: simulated again from the checkpoint");
            continue;
        }
        if (!opt.force && f > *firstStale && simFrameUpToDate(shot, f, paramsHash)) {
            ++res.framesUpToDate;
            passed("cache up to date: kept");
            continue;
        }
        const auto tw = std::chrono::steady_clock::now();
        const ParticleFrame& p = solver->particles();
        CacheMetadata meta;
        meta.frame = f;
        meta.timeSeconds = p.timeSeconds;
        meta.strings["sphfx_version"] = kSphfxVersion;
        meta.strings["shot"] = fs::absolute(shot.file).string();
        meta.numbers["particle_spacing"] = shot.sim.particleSpacing;
        meta.numbers["kernel_radius"] = shot.sim.kernelRadius();
        const fs::path path = shot.particlePath(f);
        // A cache without its manifest is one no run trusts (status: stale)
        // but a renderer reads: the cache and its manifest go if the manifest
        // or the frame's log record cannot be written.
        FrameOutputs outputs;
        writeParticleCache(path, p, shot.sim.kernelRadius(), meta);
        outputs.written(path);
        outputs.writeManifest(manifestPath(shot, f), json{{"stage", "sim"},
                                                          {"frame", f},
                                                          {"version", kSphfxVersion},
                                                          {"params_hash", hex64(paramsHash)},
                                                          {"cache", path.string()},
                                                          {"cache_hash", hex64(hashFile(path))}}
                                                         .dump(2));
        std::error_code ec;
        fs::remove(failedPath(shot, f), ec);
        const double writeSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - tw).count();
        ++res.framesWritten;
        json solves = json::object();
        for (const auto& [name, ss] : {std::pair{"density_solve", &st.densitySolve},
                                       std::pair{"divergence_solve", &st.divergenceSolve}})
            if (ss->solves)
                solves[name] = {{"iterations_mean", ss->meanIterations()},
                                {"iterations_max", ss->maxIterations},
                                {"error_last", ss->lastError},
                                {"error_max", ss->maxError},
                                {"unconverged", ss->unconverged}};
        json rec = json{{"type", "frame"},
                    {"frame", f},
                    {"time", p.timeSeconds},
                    {"particles", p.size()},
                    {"substeps", st.substeps},
                    {"dt_min", st.minDtSeconds},
                    {"dt_max", st.maxDtSeconds},
                    {"max_density_error", st.maxDensityError},
                    {"average_compression", st.averageCompression},
                    {"max_speed", st.maxSpeed},
                    {"emitted", st.scene.emitted},
                    {"blocked_in_fluid", st.scene.blockedInFluid},
                    {"removed_outside", st.scene.removedOutside},
                    {"removed_expired", st.scene.removedExpired},
                    {"removed_inside_collider", st.scene.removedInCollider},
                    {"collisions", st.scene.collisions},
                    {"stretched_substeps", st.stretchedSubsteps},
                    {"max_stretch", st.maxStretch},
                    {"seconds", simSeconds + writeSeconds},
                    {"seconds_phases",
                     {{"sort", st.phases.sort},
                      {"density", st.phases.density},
                      {"forces", st.phases.forces},
                      {"integrate", st.phases.integrate},
                      {"write", writeSeconds}}},
                    {"peak_rss_mib", peakRssBytes() / kMiB},
                    {"cache", path.string()}};
        for (auto& [k, v] : solves.items()) rec[k] = v;
        for (auto [u, ss] : {std::pair{&density, &st.densitySolve}, std::pair{&divergence, &st.divergenceSolve}}) {
            u->solves += ss->solves;
            if (!ss->unconverged) continue;
            u->stopped += ss->unconverged;
            u->frames.push_back(f);
            u->worst = std::max(u->worst, st.maxDensityError);
        }
        for (std::size_t e = 0; e < st.scene.blockedByEmitter.size() && e < blocked.size(); ++e)
            if (st.scene.blockedByEmitter[e]) {
                blocked[e] += st.scene.blockedByEmitter[e];
                blockedFrames[e].push_back(f);
            }
        if (prerolled) rec["preroll_seconds"] = shot.sim.solver.prerollSeconds;  // substeps etc. are the pre-roll's
        if (comm) {
            rec["ranks"] = comm->size();
            rec["rank_particles"] = st.rankParticles;
            rec["rank_imbalance"] = st.rankImbalance;
            rec["rebalanced"] = st.rebalanced;
            rec["slab_axis"] = std::string(1, "xyz"[st.slabAxis]);
            rec["slab_bounds"] = st.slabBounds;
            rec["seconds_phases"]["gather"] = st.gatherSeconds;
            rec["seconds_phases"]["comm"] = st.phases.comm;  // rank 0's, within the phases
            rec["halo_bytes"] = st.haloBytes;
            rec["migration_bytes"] = st.migrationBytes;
            rec["migrated"] = st.migrated;
            std::vector<double> mib;
            for (int64_t b : rankRss) mib.push_back(double(b) / kMiB);
            rec["rank_peak_rss_mib"] = mib;
        }
        const std::string record = rec.dump();
        outputs.record(log, f, record, opt.verbose);
        progress.update(advanced,
                        fmt::format("frame {} | {} substeps | {} particles | compression avg {:.3f}% max {:.2f}%", f,
                                    st.substeps, p.size(), 100.0 * st.averageCompression, 100.0 * st.maxDensityError),
                        st.substeps > 0 && !prerolled);  // the initial state or the pre-roll: not the pace
    }
    progress.finish();
    for (const Unconverged* u : {&density, &divergence})
        if (u->stopped && !opt.quiet && root)
            fmt::print(stderr,
                       "warning: {}: solver.{}: {} of {} {} solves stopped at the limit of {} iterations before "
                       "reaching their tolerance, in frame(s) {} (largest compression there {:.3g} %; the log's "
                       "\"unconverged\"); raise solver.{} or lower solver.cfl\n",
                       shot.file.string(), u->key, u->stopped, u->solves, u->what, u->limit,
                       formatFrameList(u->frames), 100.0 * u->worst, u->key);
    for (std::size_t e = 0; e < blocked.size(); ++e)
        if (blocked[e] && !opt.quiet && root)
            fmt::print(stderr,
                       "warning: {}: {} particles not emitted in frame(s) {}: fluid already filled their place "
                       "(the emitter inside fluid, a splash over it, fluid risen to it, or its own stream packed "
                       "denser than the fluid: a rate above what its disc holds); added there they would start "
                       "compressed and be flung apart (the log's \"blocked_in_fluid\"). Move the emitter clear "
                       "of the fluid, end it (end_frame) before the fluid reaches it, or lower its rate\n",
                       e < shot.emitterWhere.size() ? shot.emitterWhere[e] : fmt::format("emitter {}", e), blocked[e],
                       formatFrameList(blockedFrames[e]));
    res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    res.peakRssBytes = peakRssBytes();
    return res;
}

} // namespace sphfx
