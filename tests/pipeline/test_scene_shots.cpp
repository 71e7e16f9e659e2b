// Whole shots with colliders, emitters and forces through the sim stage:
// the shipped torus_box (coarse), resume with an emitter and a moving
// collider, and mesh edits invalidating frames.
#include "checkpoint.h"
#include "content_hash.h"
#include "particle_cache.h"
#include "shot.h"
#include "mesh_field.h"
#include "sim_stage.h"
#include "surface_stage.h"

#include "stage_test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

using namespace sphfx;
using sphfx::test::cacheHashes;
using sphfx::test::quiet;
namespace fs = std::filesystem;

// configs/torus_box.yaml at 3 cm spacing: no cached particle is ever inside
// the torus (analytic distance, tilted and moved as in the shot), none is lost.
static void torusKeepsTheWaterOut(const std::string& method, std::vector<std::string> sets) {
    const fs::path out = fs::temp_directory_path() / ("sphfx_torus_" + method + std::to_string(::getpid()));
    const float s = 0.03f;
    for (const char* k : {"particle_spacing=0.03", "frames=1-19"}) sets.push_back(k);
    sets.push_back("output=" + out.string());
    const Shot shot = loadShot(fs::path(SPHFX_CONFIGS_DIR) / "torus_box.yaml", sets);
    runSimStage(shot, quiet());
    float R[3][3];
    const float rot[3] = {15, 0, 0};
    eulerDegreesToMatrix(rot, R);
    std::size_t n0 = 0;
    double worst = 1e9;
    uint64_t contacts = 0;
    for (int f : shot.frames) {
        const ParticleFrame p = readParticleCache(shot.particlePath(f));
        if (f == 1) n0 = p.size();
        EXPECT_EQ(p.size(), n0) << "frame " << f;
        for (std::size_t i = 0; i < p.size(); ++i) {
            const float d[3] = {p.px[i] - 0.5f, p.py[i] - 0.3f, p.pz[i] - 0.5f};
            float l[3];  // R^T d
            for (int a = 0; a < 3; ++a) l[a] = R[0][a] * d[0] + R[1][a] * d[1] + R[2][a] * d[2];
            const double ring = std::sqrt(double(l[0]) * l[0] + double(l[2]) * l[2]) - 0.25;
            const double dist = std::sqrt(ring * ring + double(l[1]) * l[1]) - 0.08;
            worst = std::min(worst, dist);
            contacts += dist < 0.6 * s;
        }
    }
    std::printf("%s torus_box at 3 cm: %zu particles, min distance to the torus %.3f spacings, %llu particle-frames in contact\n",
                method.c_str(), n0, worst / s, (unsigned long long)contacts);
    EXPECT_GT(contacts, 100u);       // the water did reach the torus
    EXPECT_GE(worst, -0.1 * s);      // and never went in (facets: < 0.03 s off the analytic torus)
    // the log records collisions
    std::ifstream log(shot.logPath());
    std::string all((std::istreambuf_iterator<char>(log)), {});
    EXPECT_NE(all.find("\"collisions\":"), std::string::npos);
    fs::remove_all(out);
}

TEST(SceneShots, TorusBoxKeepsTheWaterOutOfTheTorus) { torusKeepsTheWaterOut("wcsph", {"fluids.water.stiffness=600"}); }

TEST(SceneShots, DfsphTorusBoxKeepsTheWaterOutOfTheTorus) {
    torusKeepsTheWaterOut("dfsph", {"solver.method=dfsph"});
}

// configs/pour_torus.yaml as shipped (DFSPH, a disc emitter over the
// torus and a pool), frames 1-10: the stream falls as a stream — no
// particle faster than free fall from the disc with its start speed (on
// the emitter's random points before 0.3.3 the fastest reached 39 m/s
// here), none in the torus, none lost.
TEST(SceneShots, PourOntoTheTorusFallsAsAStreamAndStaysOutOfTheTorus) {
    const fs::path out = fs::temp_directory_path() / ("sphfx_pour_" + std::to_string(::getpid()));
    const Shot shot = loadShot(fs::path(SPHFX_CONFIGS_DIR) / "pour_torus.yaml",
                               {"frames=1-10", "output=" + out.string()});
    runSimStage(shot, quiet());
    const float s = shot.sim.particleSpacing;
    // the torus as placed: scale 1.2, rotate 30 degrees about x, at (0.5, 0.45, 0.5)
    float R[3][3];
    const float rot[3] = {30, 0, 0};
    eulerDegreesToMatrix(rot, R);
    const double freeFall = std::sqrt(1.0 + 2 * 9.81 * 0.9);  // from the disc at 1 m/s to the floor
    double worst = 1e9, fastest = 0;
    uint64_t contacts = 0;
    std::size_t n0 = 0;
    for (int f : shot.frames) {
        const ParticleFrame p = readParticleCache(shot.particlePath(f));
        if (f == 1) n0 = p.size();
        // the pool plus the emitter's count, nothing lost
        EXPECT_EQ(p.size(), n0 + std::size_t(std::floor(2500.0 * (f - 1) / 24.0 + 1e-9))) << "frame " << f;
        for (std::size_t i = 0; i < p.size(); ++i) {
            const float d[3] = {p.px[i] - 0.5f, p.py[i] - 0.45f, p.pz[i] - 0.5f};
            float l[3];  // R^T d / 1.2
            for (int a = 0; a < 3; ++a) l[a] = (R[0][a] * d[0] + R[1][a] * d[1] + R[2][a] * d[2]) / 1.2f;
            const double ring = std::sqrt(double(l[0]) * l[0] + double(l[2]) * l[2]) - 0.25;
            const double dist = 1.2 * (std::sqrt(ring * ring + double(l[1]) * l[1]) - 0.08);
            worst = std::min(worst, dist);
            contacts += dist < 0.6 * s;
            fastest = std::max(fastest, std::sqrt(double(p.vx[i]) * p.vx[i] + double(p.vy[i]) * p.vy[i] +
                                                  double(p.vz[i]) * p.vz[i]));
        }
    }
    std::printf("pour_torus, frames 1-10: fastest particle %.2f m/s (free fall from the disc %.2f), min distance to "
                "the torus %.3f spacings, %llu particle-frames in contact\n",
                fastest, freeFall, worst / s, (unsigned long long)contacts);
    EXPECT_LE(fastest, 1.1 * freeFall);
    EXPECT_GT(contacts, 50u);   // the stream reached the torus
    EXPECT_GE(worst, -0.1 * s);  // and did not go in
    fs::remove_all(out);
}

namespace {
const fs::path kSceneData = fs::path(SPHFX_SOURCE_DIR) / "tests/data/scenes/emitter_paddle";

/// A shot folder with a unit cube "paddle.obj" and shot.yaml: `head`
/// (frames, domain) + a water fluid + `rest` (its sources onwards).
fs::path shotDir(const std::string& name, const std::string& head, const std::string& rest) {
    const fs::path dir = fs::temp_directory_path() / ("sphfx_scene_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    fs::copy_file(kSceneData / "paddle.obj", dir / "paddle.obj");
    std::ofstream(dir / "shot.yaml") << head << R"(
output: out
particle_spacing: 0.004
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 300
    sources:
)" << rest;
    return dir;
}

/// tests/data/scenes/emitter_paddle (shared with tests/mpi) in a fresh folder.
fs::path emitterShot(const std::string& name) {
    const fs::path dir = shotDir(name, "", "");
    fs::copy_file(kSceneData / "shot.yaml", dir / "shot.yaml", fs::copy_options::overwrite_existing);
    return dir;
}
} // namespace

static void emitterAndMovingColliderResumeBitwise(const std::string& name, const std::vector<std::string>& sets) {
    const fs::path d = emitterShot(name);
    const Shot shot = loadShot(d / "shot.yaml", sets);
    runSimStage(shot, quiet());
    const auto reference = cacheHashes(shot);
    const ParticleFrame last = readParticleCache(shot.particlePath(10));
    fs::remove_all(d / "out");
    SimStageOptions part = quiet();
    part.frames = std::vector<int>{1, 2, 3, 4, 5, 6};
    runSimStage(shot, part);
    const SimStageResult r = runSimStage(shot, quiet());
    EXPECT_EQ(r.resumedFromFrame, 6);
    EXPECT_EQ(cacheHashes(shot), reference);
    // emitted particles are alive, with ids past the box's
    uint32_t maxId = 0;
    for (uint32_t id : last.id) maxId = std::max(maxId, id);
    EXPECT_GT(maxId, 1000u);
    // the log has the emitter and lifetime counts
    std::ifstream log(shot.logPath());
    std::string all((std::istreambuf_iterator<char>(log)), {});
    EXPECT_NE(all.find("\"emitted\":"), std::string::npos);
    EXPECT_NE(all.find("\"removed_expired\":"), std::string::npos);
    fs::remove_all(d);
}

TEST(SceneShots, EmitterAndMovingColliderResumeBitwise) { emitterAndMovingColliderResumeBitwise("resume", {}); }

// DFSPH with every scene feature: emitted particles start with zero warm
// starts, the paddle's samples move, and a resume at frame 6 is bitwise.
TEST(SceneShots, DfsphEmitterAndMovingColliderResumeBitwise) {
    emitterAndMovingColliderResumeBitwise("resume_dfsph", {"solver.method=dfsph"});
}

TEST(SceneShots, EditingAMeshFileInvalidatesTheFrames) {
    // The key follows the geometry the solver uses (since the thirty-third
    // session; before, the file's bytes): an edit that moves a vertex makes
    // the frames stale, one that adds only bytes no triangle uses (a
    // comment, an unused vertex) does not.
    const fs::path d = emitterShot("meshedit");
    const Shot shot = loadShot(d / "shot.yaml");
    runSimStage(shot, quiet());
    EXPECT_TRUE(simFrameUpToDate(shot, 3, simParamsHash(shot)));
    std::ofstream(d / "paddle.obj", std::ios::app) << "# re-exported\nv 2 2 2\n";  // same triangles, new file bytes
    const Shot padded = loadShot(d / "shot.yaml");
    EXPECT_TRUE(simFrameUpToDate(padded, 3, simParamsHash(padded)));
    std::string obj;
    {
        std::ifstream in(d / "paddle.obj");
        std::stringstream all;
        all << in.rdbuf();
        obj = all.str();
    }
    obj.replace(obj.find("v 1 1 1\n"), 8, "v 1 1 1.2\n");  // one corner of the paddle moved
    std::ofstream(d / "paddle.obj", std::ios::trunc) << obj;
    const Shot edited = loadShot(d / "shot.yaml");
    EXPECT_FALSE(simFrameUpToDate(edited, 3, simParamsHash(edited)));
    fs::remove_all(d);
}

// Reading a shot builds no level set; the sim stage builds the collider's,
// the surfacing stage (a farm task of its own) never does.
TEST(SceneShots, OnlyTheSimStageBuildsColliderLevelSets) {
    const fs::path d = emitterShot("lazy");
    const Shot shot = loadShot(d / "shot.yaml");
    ASSERT_EQ(shot.meshes.size(), 1u);
    EXPECT_FALSE(shot.meshes[0].field->built());
    SimStageOptions o = quiet();
    o.frames = std::vector<int>{1, 2};
    runSimStage(shot, o);
    EXPECT_TRUE(shot.meshes[0].field->built());
    EXPECT_GT(shot.meshes[0].field->info().bytes, 0.0);
    const Shot again = loadShot(d / "shot.yaml");
    SurfaceStageOptions so;
    so.quiet = true;
    so.frames = std::vector<int>{1, 2};
    runSurfaceStage(again, so);
    EXPECT_FALSE(again.meshes[0].field->built());
    fs::remove_all(d);
}

// A mesh fill through the whole sim stage (its level set built on first use
// by the initial fill): half a 4 cm cube at 4 mm holds 10 x 5 x 10 particles
// (the cube is placed off the lattice sites, so none sits on its faces).
TEST(SceneShots, MeshFillThroughTheSimStage) {
    const fs::path d = shotDir("fill", "frames: 1-2\nfps: 60\ndomain: {min: [0, 0, 0], max: [0.12, 0.1, 0.06]}",
                               "      - mesh: {file: paddle.obj, transform: {scale: 0.04, translate: [0.011, 0.0, 0.011]}, "
                               "level: 0.5}\n");
    const Shot shot = loadShot(d / "shot.yaml");
    const SimStageResult r = runSimStage(shot, quiet());
    EXPECT_EQ(r.framesWritten, 2);
    EXPECT_EQ(r.particles, 500u);
    EXPECT_TRUE(shot.meshes[0].field->built());
    fs::remove_all(d);
}
