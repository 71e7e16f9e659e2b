#include "surface_stage.h"

#include "errors.h"
#include "particle_cache.h"
#include "progress.h"
#include "surface_io.h"
#include "surfacer.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <fstream>
#include <set>

namespace sphfx {

namespace fs = std::filesystem;
using json = nlohmann::json;

SurfaceStageResult runSurfaceStage(const Shot& shot, const SurfaceStageOptions& opt) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::vector<int> frames = opt.frames ? *opt.frames : shot.frames;
    const std::set<int> inShot(shot.frames.begin(), shot.frames.end());
    for (int f : frames)
        if (!inShot.count(f))
            throw ShotError(fmt::format("--frames: frame {} is not in the shot's range {} ({})", f, shot.framesText,
                                        shot.file.string()));
    SurfaceParams sp;
    sp.voxelSize = shot.surface.voxelSize;
    sp.kernelRadius = shot.surface.kernelRadius;
    sp.iso = shot.surface.iso;
    sp.particleSpacing = shot.sim.particleSpacing;
    sp.smoothingIterations = shot.surface.smoothing;
    sp.velocity = shot.surface.velocity;

    fs::create_directories(shot.surfaceLogPath().parent_path());
    std::ofstream log(shot.surfaceLogPath(), std::ios::app);
    log << json{{"type", "surface"},
                {"frames", frames.size()},
                {"voxel_size", sp.voxelSize},
                {"kernel_radius", sp.kernelRadius},
                {"iso", resolvedIso(sp)},
                {"lone_particle_radius", loneParticleRadius(sp)},
                {"smoothing", sp.smoothingIterations},
                {"velocity", sp.velocity}}
               .dump()
        << '\n';
    Progress progress("surface", int(frames.size()), opt.quiet ? Progress::Mode::Quiet : Progress::Mode::Auto);
    SurfaceStageResult res;
    for (int f : frames) {
        const auto tf = std::chrono::steady_clock::now();
        const fs::path cache = shot.particlePath(f);
        if (!fs::exists(cache))
            throw IoError(fmt::format("frame {}: particle cache {} is missing (run `sphfx sim` for it first)", f,
                                      cache.string()));
        CacheMetadata cm;
        const ParticleFrame p = readParticleCache(cache, &cm);
        const double readSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - tf).count();
        const SurfaceResult r = surfaceParticles(p, sp);
        const auto tw = std::chrono::steady_clock::now();
        SurfaceMetadata meta{f, cm.timeSeconds, cache.string()};
        writeObj(shot.meshPath(f), r.mesh, meta);
        writeSurfaceVdb(shot.volumePath(f), r, meta);
        const double writeSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - tw).count();
        ++res.framesWritten;
        log << json{{"type", "frame"},
                    {"frame", f},
                    {"particles", p.size()},
                    {"triangles", r.mesh.triangles.size()},
                    {"density_voxels", r.density->activeVoxelCount()},
                    {"seconds",
                     {{"read", readSeconds},
                      {"field", r.timings.field},
                      {"level_set", r.timings.levelSet},
                      {"mesh", r.timings.mesh},
                      {"write", writeSeconds}}},
                    {"mesh", shot.meshPath(f).string()},
                    {"volume", shot.volumePath(f).string()}}
                   .dump()
            << '\n';
        log.flush();
        progress.update(res.framesWritten, fmt::format("frame {} | {} particles | {} triangles", f, p.size(),
                                                       r.mesh.triangles.size()));
    }
    progress.finish();
    res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return res;
}

} // namespace sphfx
