#include "preview_stage.h"

#include "huge_pages.h"
#include "peak_rss.h"
#include "sim_stage.h"
#include "surface_stage.h"

#include "atomic_file.h"
#include "content_hash.h"
#include "errors.h"
#include "file_lock.h"
#include "frame_jobs.h"
#include "frame_range.h"
#include "image.h"
#include "interrupt.h"
#include "mesh_import.h"
#include "particle_cache.h"
#include "progress.h"
#include "shell.h"
#include "surface_io.h"
#include "version.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>

#include <unistd.h>

namespace sphfx {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

fs::path manifestPath(const Shot& shot, int f) {
    return shot.outputDir / ".sphfx" / "preview" / fmt::format("frame.{:04d}.json", f);
}

enum class Source { Surface, Particles };
const char* sourceName(Source s) { return s == Source::Surface ? "surface" : "particles"; }

/// What frame f is drawn from, or an IoError saying what to run first.
Source chooseSource(const Shot& shot, int f) {
    const auto want = shot.preview.source;
    if (want != ShotPreview::Source::Particles && surfaceFrameUpToDate(shot, f, surfaceParamsHash(shot)))
        return Source::Surface;
    if (want == ShotPreview::Source::Surface)
        throw IoError(fmt::format("frame {}: preview.source is 'surface' but the frame has no up-to-date surface "
                                  "(run `sphfx surface {}` first)", f, shot.file.string()));
    if (!fs::exists(shot.particlePath(f)))
        throw IoError(fmt::format("frame {}: nothing to preview, particle cache {} is missing (run `sphfx sim {}` first)",
                                  f, shot.particlePath(f).string(), shot.file.string()));
    return Source::Particles;
}

/// What frame f is drawn from and that file's content hash: found once per
/// frame (the up-to-date check and the drawing share it; hashing a large
/// cache or mesh is not free).
struct FrameInput {
    Source source;
    fs::path path;
    uint64_t hash;
};
FrameInput inputFor(const Shot& shot, int f) {
    const Source s = chooseSource(shot, f);
    if (s == Source::Particles) return {s, shot.particlePath(f), hashFile(shot.particlePath(f))};
    // the surface: every part's mesh (one per fluid with surface.separate_fluids)
    std::string hashes;
    for (const std::string& part : shot.surfaceParts()) hashes += hex64(hashFile(shot.meshPath(f, part))) + "|";
    return {s, shot.meshPath(f, shot.surfaceParts()[0]), hashString(hashes)};
}

/// A surface colour per fluid: water blue first, then oil amber, green, red, violet.
Rgb fluidColour(std::size_t k) {
    static const Rgb palette[] = {{60, 130, 205}, {215, 160, 50}, {80, 170, 90}, {200, 70, 60}, {150, 100, 200}};
    return palette[k % std::size(palette)];
}

bool upToDate(const Shot& shot, int f, uint64_t paramsHash, const FrameInput& in) {
    const fs::path m = manifestPath(shot, f);
    if (!fs::exists(m) || !fs::exists(shot.previewPath(f))) return false;
    try {
        std::ifstream file(m);
        const json j = json::parse(file);
        return j.at("params_hash").get<std::string>() == hex64(paramsHash) &&
               j.at("source").get<std::string>() == sourceName(in.source) &&
               j.at("input_hash").get<std::string>() == hex64(in.hash) &&
               j.at("image_hash").get<std::string>() == hex64(hashFile(shot.previewPath(f)));
    } catch (const std::exception&) {
        return false;
    }
}

std::string findOnPath(const std::string& name) {
    const char* path = std::getenv("PATH");
    if (!path) return {};
    std::string p = path;
    for (std::size_t at = 0; at <= p.size();) {
        const std::size_t end = std::min(p.find(':', at), p.size());
        const fs::path cand = fs::path(p.substr(at, end - at)) / name;
        if (end > at && ::access(cand.c_str(), X_OK) == 0) return cand.string();
        at = end + 1;
    }
    return {};
}

/// A collider's placed mesh, drawn at each frame's pose.
struct ColliderMesh {
    TriangleMesh rest;
    const RigidMotion* motion = nullptr;
};

std::vector<ColliderMesh> loadColliders(const Shot& shot) {
    std::vector<ColliderMesh> out;
    for (const auto& m : shot.meshes) {
        if (m.collider < 0) continue;
        ColliderMesh c;
        c.rest = importMesh(m.file, m.placement).mesh;
        c.motion = &shot.sim.scene.colliders[std::size_t(m.collider)].motion;
        out.push_back(std::move(c));
    }
    return out;
}

TriangleMesh posed(const ColliderMesh& c, double t) {
    if (!c.motion->animated()) return c.rest;
    const Pose pose = c.motion->at(t);
    TriangleMesh m = c.rest;
    for (std::size_t i = 0; i < m.vertices.size(); ++i) {
        pose.toWorld(c.rest.vertices[i].data(), m.vertices[i].data());
        if (i < m.normals.size()) pose.rotateToWorld(c.rest.normals[i].data(), m.normals[i].data());
    }
    return m;
}

void caption(Image& img, int x, int y, const std::string& text, int scale) {
    drawText(img, x + std::max(1, scale / 2), y + std::max(1, scale / 2), text, scale, {15, 15, 18});
    drawText(img, x, y, text, scale, {245, 245, 240});
}

struct Drawn {
    Image image;
    std::size_t count = 0;  ///< triangles or particles
    double readSeconds = 0, renderSeconds = 0;
};

Drawn drawFrame(const Shot& shot, int f, Source src, const std::vector<ColliderMesh>& colliders, const Camera& cam) {
    Drawn d;
    const auto tr = Clock::now();
    std::vector<TriangleMesh> surfaces;  // one per part (Shot::surfaceParts)
    ParticleFrame particles;
    if (src == Source::Surface)
        for (const std::string& part : shot.surfaceParts()) surfaces.push_back(readMesh(shot.meshPath(f, part)));
    else particles = readParticleCache(shot.particlePath(f));
    d.readSeconds = since(tr);
    const auto t0 = Clock::now();
    const ShotPreview& pv = shot.preview;
    Rasterizer r(pv.width, pv.height, cam);
    r.background({96, 106, 120}, {34, 37, 43});
    // the floor under the part of the domain the camera frames; the domain's
    // edges only when it frames the whole domain (a staged camera may sit
    // inside it)
    const Box3 stage = previewStage(shot);
    const bool staged = stagedInDomain(shot, stage);
    const Vec3f up = shotUp(shot);
    float extent = 0;
    for (int a = 0; a < 3; ++a) extent = std::max(extent, stage.max[a] - stage.min[a]);
    const float check = niceCheckSize(extent);
    r.drawFloor(stage, up, check);
    const double t = shot.frameTime(f);
    for (const auto& c : colliders) r.drawMesh(posed(c, t), {176, 164, 150}, 0.15f);
    if (src == Source::Surface) {
        for (std::size_t k = 0; k < surfaces.size(); ++k) {
            r.drawMesh(surfaces[k], fluidColour(k), 0.5f);
            d.count += surfaces[k].triangles.size();
        }
    } else {
        std::vector<Rgb> colour(particles.size());
        for (std::size_t i = 0; i < particles.size(); ++i) {
            const float v = std::sqrt(particles.vx[i] * particles.vx[i] + particles.vy[i] * particles.vy[i] +
                                      particles.vz[i] * particles.vz[i]);
            colour[i] = rampColour(v / pv.speedMax);
        }
        r.drawSpheres(particles, colour, 0.5f * shot.sim.particleSpacing);
        d.count = particles.size();
    }
    if (!staged) r.drawBoxEdges(stage, {225, 225, 225});
    Image& img = r.image();
    const int s = std::max(1, pv.height / 270), pad = 4 * s;
    caption(img, pad, pad, fmt::format("FRAME {:04d}   T {:.3f} S", f, t), s);
    caption(img, pad, pad + textHeight(s) + 2 * s,
            src == Source::Surface ? fmt::format("SURFACE  {} TRIANGLES", d.count)
                                   : fmt::format("PARTICLES  {}", d.count),
            s);
    const std::string name = shot.file.stem().string();
    caption(img, img.width - pad - textWidth(name, s), pad, name, s);
    const std::string checks = fmt::format("CHECKS {:g} M", check);
    caption(img, img.width - pad - textWidth(checks, s), img.height - pad - textHeight(s), checks, s);
    if (src == Source::Particles) {  // colour bar: 0 .. speed_max
        const int bw = 60 * s, bh = 4 * s, bx = pad, by = img.height - pad - textHeight(s) - bh - 2 * s;
        for (int x = 0; x < bw; ++x) fillRect(img, bx + x, by, 1, bh, rampColour(float(x) / float(bw - 1)));
        caption(img, bx, by + bh + 2 * s, "0", s);
        const std::string top = fmt::format("{:.3g} M/S", pv.speedMax);
        caption(img, bx + bw - textWidth(top, s), by + bh + 2 * s, top, s);
    }
    d.renderSeconds = since(t0);
    d.image = std::move(img);
    return d;
}

/// Up to 36 frames, evenly spread over the range, tiled six across.
void writeContactSheet(const Shot& shot, const fs::path& file) {
    std::vector<int> pick;
    const std::size_t n = shot.frames.size(), most = 36;
    if (n <= most) pick = shot.frames;
    else
        for (std::size_t k = 0; k < most; ++k) pick.push_back(shot.frames[(k * (n - 1) + (most - 1) / 2) / (most - 1)]);
    const int factor = std::max(1, shot.preview.width / 320);
    const int tw = std::max(1, shot.preview.width / factor), th = std::max(1, shot.preview.height / factor);
    const int cols = int(std::min<std::size_t>(6, pick.size())), rows = int((pick.size() + 5) / 6), gap = 4;
    Image sheet(cols * tw + (cols + 1) * gap, rows * th + (rows + 1) * gap, {20, 22, 26});
    for (std::size_t k = 0; k < pick.size(); ++k) {
        Image thumb = downscale(readPng(shot.previewPath(pick[k])), factor);
        caption(thumb, 3, thumb.height - 10, fmt::format("{}", pick[k]), 1);
        blit(sheet, thumb, gap + int(k % 6) * (tw + gap), gap + int(k / 6) * (th + gap));
    }
    writePng(file, sheet);
}

/// ffmpeg over links 000000.png ... in the shot's frame order.
std::string writeMovie(const Shot& shot, const std::string& ffmpeg, const fs::path& file) {
    const fs::path links = shot.outputDir / ".sphfx" / "preview" / fmt::format("movie.{}", ::getpid());
    fs::remove_all(links);
    fs::create_directories(links);
    for (std::size_t k = 0; k < shot.frames.size(); ++k)
        fs::create_symlink(fs::absolute(shot.previewPath(shot.frames[k])), links / fmt::format("{:06d}.png", k));
    try {
        writeFileAtomically(file, [&](const fs::path& tmp) {
            runCommand(fmt::format("{} -y -loglevel error -framerate {} -i {} -c:v libx264 -pix_fmt yuv420p -f mp4 {}",
                                   shellQuote(ffmpeg), shot.sim.fps, shellQuote((links / "%06d.png").string()),
                                   shellQuote(tmp.string())));
        });
    } catch (...) {
        fs::remove_all(links);
        throw;
    }
    fs::remove_all(links);
    return file.string();
}

} // namespace

Vec3f shotUp(const Shot& shot) {
    const float* g = shot.sim.gravity;
    const float l = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
    return l > 0 ? Vec3f{-g[0] / l, -g[1] / l, -g[2] / l} : Vec3f{0, 1, 0};
}

Camera previewCamera(const Shot& shot) {
    const ShotPreview& pv = shot.preview;
    const Box3 d = previewStage(shot);
    const Vec3f centre{0.5f * (d.min[0] + d.max[0]), 0.5f * (d.min[1] + d.max[1]), 0.5f * (d.min[2] + d.max[2])};
    const Vec3f target = pv.hasTarget ? pv.target : centre;
    if (!pv.hasPosition) return frameBox(d, shotUp(shot), pv.fovDegrees, double(pv.width) / pv.height, &target);
    Camera c;
    c.eye = pv.position;
    c.target = target;
    c.up = shotUp(shot);
    c.fovDegrees = pv.fovDegrees;
    return c;
}

fs::path contactSheetPath(const Shot& shot) { return shot.previewPath(shot.firstFrame()).parent_path() / "contact_sheet.png"; }
fs::path moviePath(const Shot& shot) { return shot.previewPath(shot.firstFrame()).parent_path() / "preview.mp4"; }

uint64_t previewParamsHash(const Shot& shot) {
    // the stage the default camera and the floor follow (previewStage): a
    // change of it redraws the previews
    const Box3 st = previewStage(shot);
    return hashString(fmt::format("{}|{}|{}|stage {} {} {} {} {} {}", hex64(surfaceParamsHash(shot)),
                                  shot.keysText(Affects::Preview), kSphfxVersion, st.min[0], st.min[1], st.min[2],
                                  st.max[0], st.max[1], st.max[2]));
}

bool previewFrameUpToDate(const Shot& shot, int f, uint64_t paramsHash) {
    if (!fs::exists(manifestPath(shot, f)) || !fs::exists(shot.previewPath(f))) return false;
    try {
        return upToDate(shot, f, paramsHash, inputFor(shot, f));
    } catch (const std::exception&) {  // nothing to draw it from
        return false;
    }
}

PreviewStageResult runPreviewStage(const Shot& shot, const PreviewStageOptions& opt) {
    const auto t0 = Clock::now();
    resetPeakRss();
    const std::vector<int> frames = requestedFrames(shot, opt.frames);
    const uint64_t paramsHash = previewParamsHash(shot);
    removeStaleTemporaries(shot.previewPath(shot.firstFrame()).parent_path());
    const Camera cam = previewCamera(shot);
    const std::vector<ColliderMesh> colliders = loadColliders(shot);

    FrameLog log(shot.previewLogPath(), "preview log");
    log.append(json{{"type", "preview"},
                    {"frames", frames.size()},
                    {"resolution", {shot.preview.width, shot.preview.height}},
                    {"camera", {{"eye", cam.eye}, {"target", cam.target}, {"up", cam.up}, {"fov", cam.fovDegrees}}},
                    {"speed_max", shot.preview.speedMax},
                    {"huge_pages", hugePageMode()}}
                   .dump());
    Progress progress("preview", int(frames.size()), opt.quiet ? Progress::Mode::Quiet : Progress::Mode::Auto);
    PreviewStageResult res;
    for (int f : frames) {
        throwIfInterrupted(f);
        const FrameInput in = inputFor(shot, f);  // IoError saying what to run first
        if (!opt.force && upToDate(shot, f, paramsHash, in)) {
            ++res.framesUpToDate;
            progress.skip();
            continue;
        }
        const FileLock lock(manifestPath(shot, f).string() + ".lock");
        if (!lock.held()) {
            fmt::print(stderr, "[preview] frame {} is being drawn by another process; skipped\n", f);
            progress.skip();
            continue;
        }
        const Source src = in.source;
        const fs::path& input = in.path;
        const uint64_t inputHash = in.hash;
        Drawn d = drawFrame(shot, f, src, colliders, cam);
        const auto tw = Clock::now();
        // an image no manifest names is removed: a sequence read into a
        // viewer holds only frames `status` counts as done
        FrameOutputs outputs;
        writePng(shot.previewPath(f), d.image);
        outputs.written(shot.previewPath(f));
        outputs.writeManifest(manifestPath(shot, f), json{{"stage", "preview"},
                                                          {"frame", f},
                                                          {"version", kSphfxVersion},
                                                          {"params_hash", hex64(paramsHash)},
                                                          {"source", sourceName(src)},
                                                          {"input", input.string()},
                                                          {"input_hash", hex64(inputHash)},
                                                          {"image_hash", hex64(hashFile(shot.previewPath(f)))}}
                                                         .dump(2));
        const double writeSeconds = since(tw);
        ++res.framesWritten;
        res.renderSeconds += d.renderSeconds;
        const std::string record = json{{"type", "frame"},
                                        {"frame", f},
                                        {"source", sourceName(src)},
                                        {src == Source::Surface ? "triangles" : "particles", d.count},
                                        {"seconds", {{"read", d.readSeconds}, {"render", d.renderSeconds}, {"write", writeSeconds}}},
                                        {"peak_rss_mib", peakRssBytes() / kMiB},
                                        {"image", shot.previewPath(f).string()}}
                                       .dump();
        outputs.record(log, f, record, opt.verbose);
        progress.update(res.framesWritten, fmt::format("frame {} | {} | {:.2f} s", f, sourceName(src), d.renderSeconds));
    }
    progress.finish();

    std::vector<int> waiting;
    for (int f : shot.frames)
        if (!fs::exists(shot.previewPath(f))) waiting.push_back(f);
    if (!waiting.empty()) {
        res.note = fmt::format("contact sheet and movie wait for the previews of frames {}", formatFrameList(waiting));
    } else {
        const fs::path sheet = contactSheetPath(shot), movie = moviePath(shot);
        const bool stale = res.framesWritten > 0 || !fs::exists(sheet);
        if (stale) writeContactSheet(shot, sheet);
        res.contactSheet = sheet.string();
        const std::string ffmpeg = opt.movie ? findOnPath("ffmpeg") : "";
        if (!opt.movie) res.note = "no movie (--no-movie)";
        else if (ffmpeg.empty()) res.note = "no mp4: ffmpeg is not installed (apt-get install ffmpeg)";
        else if (stale || !fs::exists(movie)) res.movie = writeMovie(shot, ffmpeg, movie);
        else res.movie = movie.string();
    }
    res.seconds = since(t0);
    res.peakRssBytes = peakRssBytes();
    return res;
}

} // namespace sphfx
