#include "surface_stage.h"

#include "neighbor_grid.h"

#include "huge_pages.h"
#include "peak_rss.h"
#include "sim_stage.h"

#include "atomic_file.h"
#include "content_hash.h"
#include "errors.h"
#include "file_lock.h"
#include "frame_jobs.h"
#include "interrupt.h"
#include "version.h"
#include "particle_cache.h"
#include "progress.h"
#include "surface_io.h"
#include "surfacer.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <tbb/parallel_for.h>

#include <chrono>
#include <fstream>

#include <unistd.h>

namespace sphfx {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
fs::path manifestPath(const Shot& shot, int f) {
    return shot.outputDir / ".sphfx" / "surface" / fmt::format("frame.{:04d}.json", f);
}
fs::path failedPath(const Shot& shot, int f) {
    return shot.outputDir / ".sphfx" / "surface" / fmt::format("frame.{:04d}.failed", f);
}
SurfaceParams paramsOf(const Shot& shot) {
    SurfaceParams sp;
    sp.voxelSize = shot.surface.voxelSize;
    sp.kernelRadius = shot.surface.kernelRadius;
    sp.iso = shot.surface.iso;
    sp.particleSpacing = shot.sim.particleSpacing;
    sp.smoothingIterations = shot.surface.smoothing;
    sp.preserveVolume = shot.surface.preserveVolume;
    sp.offset = shot.surface.offset;
    sp.minComponentVolume = shot.surface.minComponentVolume;
    sp.velocity = shot.surface.velocity;
    sp.method = shot.surface.anisotropic ? SurfaceParams::Method::Anisotropic : SurfaceParams::Method::Metaball;
    sp.anisotropySmoothing = shot.surface.anisotropySmoothing;
    sp.anisotropyMaxStretch = shot.surface.anisotropyMaxStretch;
    sp.anisotropyMinNeighbours = shot.surface.anisotropyMinNeighbours;
    return sp;
}
} // namespace

uint64_t surfaceParamsHash(const Shot& shot) {
    // A surface is made from a cache: whatever makes the cache stale makes
    // the surface stale too, plus the surfacing keys (shot_keys.cpp).
    return hashString(fmt::format("{}|{}|{}", hex64(simParamsHash(shot)), shot.keysText(Affects::Surface), kSphfxVersion));
}

bool surfaceFrameFailed(const Shot& shot, int f) { return fs::exists(failedPath(shot, f)); }

namespace {
/// What of a frame's surfacing outputs is up to date: the meshes and volumes
/// (from this cache with these parameters), and the point cloud
/// (outputs.points: from this cache; true when the shot asks for none).
/// `manifest` gets the frame's manifest when it could be read.
struct SurfaceFrameState {
    bool surfaces = false, points = false;
};
SurfaceFrameState surfaceFrameState(const Shot& shot, int f, uint64_t paramsHash, json* manifest = nullptr) {
    SurfaceFrameState st;
    const fs::path m = manifestPath(shot, f);
    if (!fs::exists(m) || !fs::exists(shot.particlePath(f))) return st;
    try {
        std::ifstream in(m);
        const json j = json::parse(in);
        if (j.at("input_hash").get<std::string>() != hex64(hashFile(shot.particlePath(f)))) return st;
        const fs::path points = shot.pointsPath(f);
        st.points = points.empty() || (j.contains("points") && fs::exists(points) &&
                                       j["points"].at("file").get<std::string>() == points.string() &&
                                       j["points"].at("hash").get<std::string>() == hex64(hashFile(points)));
        if (manifest) *manifest = j;
        const std::vector<std::string> parts = shot.surfaceParts();
        for (const std::string& part : parts)
            if (!fs::exists(shot.meshPath(f, part)) || !fs::exists(shot.volumePath(f, part))) return st;
        if (j.at("params_hash").get<std::string>() != hex64(paramsHash)) return st;
        const json& written = j.at("parts");
        if (written.size() != parts.size()) return st;
        for (std::size_t k = 0; k < parts.size(); ++k)
            if (written[k].at("name").get<std::string>() != parts[k] ||
                written[k].at("mesh_hash").get<std::string>() != hex64(hashFile(shot.meshPath(f, parts[k]))) ||
                written[k].at("volume_hash").get<std::string>() != hex64(hashFile(shot.volumePath(f, parts[k]))))
                return st;
        st.surfaces = true;
    } catch (const std::exception&) {
        st = {};
    }
    return st;
}
} // namespace

bool surfaceFrameUpToDate(const Shot& shot, int f, uint64_t paramsHash) {
    const SurfaceFrameState st = surfaceFrameState(shot, f, paramsHash);
    return st.surfaces && st.points;
}

namespace {
/// The positions and velocities (what the surfacer reads) of one fluid's
/// particles, in order: a gather of the rows, not a copy of the frame per
/// fluid.
ParticleFrame fluidOnly(const ParticleFrame& p, uint8_t fluid) {
    ParticleFrame q;
    const std::vector<uint32_t> rows =
        rowsWhere(p.size(), [&](std::size_t i) { return (p.fluid.empty() ? 0 : p.fluid[i]) == fluid; });
    for (auto [from, to] : {std::pair{&p.px, &q.px}, {&p.py, &q.py}, {&p.pz, &q.pz}, {&p.vx, &q.vx}, {&p.vy, &q.vy},
                            {&p.vz, &q.vz}}) {
        to->resize(rows.size());
        tbb::parallel_for(std::size_t(0), rows.size(), [&](std::size_t k) { (*to)[k] = (*from)[rows[k]]; });
    }
    return q;
}
} // namespace

SurfaceStageResult runSurfaceStage(const Shot& shot, const SurfaceStageOptions& opt) {
    const auto t0 = std::chrono::steady_clock::now();
    resetPeakRss();
    const std::vector<int> frames = requestedFrames(shot, opt.frames);
    const SurfaceParams sp = paramsOf(shot);
    const uint64_t paramsHash = surfaceParamsHash(shot);
    for (const fs::path& dir : {shot.meshPath(shot.firstFrame()).parent_path(),
                                shot.volumePath(shot.firstFrame()).parent_path(), manifestPath(shot, 0).parent_path()})
        removeStaleTemporaries(dir);
    if (!shot.outputs.points.empty()) removeStaleTemporaries(shot.pointsPath(shot.firstFrame()).parent_path());

    FrameLog log(shot.surfaceLogPath(), "surfacing log");
    log.append(json{{"type", "surface"},
                    {"frames", frames.size()},
                    {"voxel_size", sp.voxelSize},
                    {"kernel_radius", sp.kernelRadius},
                    {"iso", resolvedIso(sp)},
                    {"lone_particle_radius", loneParticleRadius(sp)},
                    {"smoothing", sp.smoothingIterations},
                    {"preserve_volume", sp.preserveVolume},
                    {"offset", sp.offset},
                    {"min_component_volume", sp.minComponentVolume},
                    {"velocity", sp.velocity},
                    {"method", shot.surface.anisotropic ? "anisotropic" : "metaball"},
                    {"anisotropy_smoothing", sp.anisotropySmoothing},
                    {"anisotropy_max_stretch", sp.anisotropyMaxStretch},
                    {"anisotropy_min_neighbours", sp.anisotropyMinNeighbours},
                    {"huge_pages", hugePageMode()}}
                   .dump());
    Progress progress("surface", int(frames.size()), opt.quiet ? Progress::Mode::Quiet : Progress::Mode::Auto);
    SurfaceStageResult res;
    for (int f : frames) {
        throwIfInterrupted(f);
        SurfaceFrameState st;
        json previous;  // the frame's manifest, when only its point cloud is to be written
        if (!opt.force) {
            st = surfaceFrameState(shot, f, paramsHash, &previous);
            if (st.surfaces && st.points) {
                ++res.framesUpToDate;
                progress.skip();
                continue;
            }
        }
        const FileLock lock(manifestPath(shot, f).string() + ".lock");
        if (!lock.held()) {
            fmt::print(stderr, "[surface] frame {} is being surfaced by another process; skipped\n", f);
            progress.skip();
            continue;
        }
        const auto tf = std::chrono::steady_clock::now();
        const fs::path cache = shot.particlePath(f);
        if (!fs::exists(cache))
            throw IoError(fmt::format("frame {}: particle cache {} is missing (run `sphfx sim` for it first)", f,
                                      cache.string()));
        CacheMetadata cm;
        const ParticleFrame p = readParticleCache(cache, &cm);
        const double readSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - tf).count();
        const fs::path points = shot.pointsPath(f);
        // What this frame writes: all of it recorded by its manifest, or
        // removed (a write fails: a full disk) as the frame unwinds.
        FrameOutputs outputs;
        auto markFailed = [&](const IoError& e) {
            try {  // the marker too may not fit: the error to report is e
                writeTextAtomically(failedPath(shot, f), json{{"frame", f}, {"error", e.what()}}.dump(2));
            } catch (const IoError&) {
            }
        };
        // The point cloud, its manifest entry, and the seconds its writing took.
        double pointSeconds = 0;
        auto writePoints = [&]() -> json {
            const auto tw = std::chrono::steady_clock::now();
            writePointsPly(points, p, SurfaceMetadata{f, cm.timeSeconds, cache.string()});
            outputs.written(points);
            pointSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - tw).count();
            return {{"file", points.string()}, {"hash", hex64(hashFile(points))}};
        };
        if (st.surfaces) {
            // Meshes and volumes are up to date (outputs.points added to a
            // surfaced shot, or its file removed): only the point cloud.
            try {
                previous["points"] = writePoints();
                outputs.writeManifest(manifestPath(shot, f), previous.dump(2));
                // the manifest that named them is replaced: if the frame's
                // record cannot be written, they go with it
                for (const json& part : previous.at("parts")) {
                    outputs.written(part.at("mesh").get<std::string>());
                    outputs.written(part.at("volume").get<std::string>());
                }
                outputs.record(log, f,
                               json{{"type", "frame"},
                                    {"frame", f},
                                    {"particles", p.size()},
                                    {"points_only", true},
                                    {"points", points.string()},
                                    {"seconds", {{"read", readSeconds}, {"write", pointSeconds}}},
                                    {"peak_rss_mib", peakRssBytes() / kMiB}}
                                   .dump(),
                               opt.verbose);
            } catch (const IoError& e) {
                markFailed(e);
                throw;
            }
            ++res.framesWritten;
            progress.update(res.framesWritten, fmt::format("frame {} | {} particles | points only", f, p.size()));
            continue;
        }
        // One surface of all the fluid, or with several fluids one per fluid
        // (Shot::surfaceParts): each from its own particles only, so oil and
        // water meet at an interface each mesh has.
        const std::vector<std::string> parts = shot.surfaceParts();
        json partsWritten = json::array(), partRecords = json::array();
        SurfaceResult r;  // the last part's (the log's filter figures; one part: the surface)
        std::size_t triangles = 0, densityVoxels = 0;
        double writeSeconds = 0;
        SurfaceTimings timings;
        for (std::size_t k = 0; k < parts.size(); ++k) {
            const ParticleFrame q = parts.size() > 1 ? fluidOnly(p, uint8_t(k)) : ParticleFrame{};
            const ParticleFrame& in = parts.size() > 1 ? q : p;
            r = surfaceParticles(in, sp);
            const auto tw = std::chrono::steady_clock::now();
            SurfaceMetadata meta{f, cm.timeSeconds, cache.string()};
            const fs::path mesh = shot.meshPath(f, parts[k]), volume = shot.volumePath(f, parts[k]);
            try {
                writeMesh(mesh, r.mesh, meta);
                outputs.written(mesh);
                writeSurfaceVdb(volume, r, meta);
                outputs.written(volume);
            } catch (const IoError& e) {
                markFailed(e);
                throw;
            }
            writeSeconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - tw).count();
            partsWritten.push_back({{"name", parts[k]},
                                    {"mesh", mesh.string()},
                                    {"mesh_hash", hex64(hashFile(mesh))},
                                    {"volume", volume.string()},
                                    {"volume_hash", hex64(hashFile(volume))}});
            partRecords.push_back({{"fluid", parts[k]},
                                   {"particles", in.size()},
                                   {"triangles", r.mesh.triangles.size()},
                                   {"mesh", mesh.string()},
                                   {"volume", volume.string()}});
            triangles += r.mesh.triangles.size();
            densityVoxels += r.density->activeVoxelCount();
            timings.field += r.timings.field;
            timings.levelSet += r.timings.levelSet;
            timings.mesh += r.timings.mesh;
        }
        json manifest = {{"stage", "surface"},
                         {"frame", f},
                         {"version", kSphfxVersion},
                         {"params_hash", hex64(paramsHash)},
                         {"input", cache.string()},
                         {"input_hash", hex64(hashFile(cache))},
                         {"parts", partsWritten}};
        try {
            if (!points.empty()) {
                manifest["points"] = writePoints();
                writeSeconds += pointSeconds;
            }
            outputs.writeManifest(manifestPath(shot, f), manifest.dump(2));
        } catch (const IoError& e) {
            markFailed(e);
            throw;
        }
        std::error_code ec;
        fs::remove(failedPath(shot, f), ec);
        ++res.framesWritten;
        json rec = json{{"type", "frame"},
                    {"frame", f},
                    {"particles", p.size()},
                    {"triangles", triangles},
                    {"density_voxels", densityVoxels},
                    {"seconds",
                     {{"read", readSeconds},
                      {"field", timings.field},
                      {"level_set", timings.levelSet},
                      {"mesh", timings.mesh},
                      {"write", writeSeconds}}},
                    {"peak_rss_mib", peakRssBytes() / kMiB},
                    {"mesh", shot.meshPath(f, parts[0]).string()},
                    {"volume", shot.volumePath(f, parts[0]).string()}};
        if (!points.empty()) rec["points"] = points.string();
        if (parts.size() > 1) rec["fluids"] = partRecords;  // the filter figures below: the last fluid's
        if (sp.smoothingIterations > 0 || sp.offset != 0.f)  // what the filters did to the volume
            rec["filtering"] = {{"volume_before_m3", r.filtering.volumeBefore},
                                {"volume_smoothed_m3", r.filtering.volumeSmoothed},
                                {"volume_after_m3", r.filtering.volumeAfter},
                                {"volume_correction_m", r.filtering.volumeCorrection}};
        if (sp.method == SurfaceParams::Method::Anisotropic) rec["stretched_kernels"] = r.stretchedKernels;
        if (sp.minComponentVolume > 0)
            rec["components"] = {{"found", r.filtering.components},
                                 {"removed", r.filtering.componentsRemoved},
                                 {"volume_removed_m3", r.filtering.volumeRemoved}};
        const std::string record = rec.dump();
        try {
            outputs.record(log, f, record, opt.verbose);
        } catch (const IoError& e) {
            markFailed(e);
            throw;
        }
        progress.update(res.framesWritten, fmt::format("frame {} | {} particles | {} triangles", f, p.size(),
                                                       triangles));
    }
    progress.finish();
    res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    res.peakRssBytes = peakRssBytes();
    return res;
}

} // namespace sphfx
