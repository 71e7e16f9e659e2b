// solver.preroll: seconds simulated before the first frame. The first frame
// is the pre-rolled state at t = 0; a pre-roll of T is the same physics as
// starting T earlier; emitters keep their frames; resume and thread counts
// stay bitwise; the log and the checkpoint record it.
#include "checkpoint.h"
#include "content_hash.h"
#include "errors.h"
#include "particle_cache.h"
#include "shot.h"
#include "sim_stage.h"

#include "stage_test_util.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <tbb/task_arena.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

using namespace sphfx;
using sphfx::test::cacheHashes;
using sphfx::test::quiet;
namespace fs = std::filesystem;

namespace {

// A 4 cm block of water (1,000 particles) high in a 1 m tank: for the first
// 0.3 s nothing but gravity acts on it as a whole (the walls are 0.4 m below).
fs::path fallingBlock(const std::string& name, const std::string& method = "wcsph", const std::string& extra = "") {
    std::ostringstream yaml;
    yaml << R"(frames: 1-4
fps: 24
output: out
domain: {min: [0, 0, 0], max: [1, 1, 1]}
particle_spacing: 0.004
solver: {method: )" << method << R"(}
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
)" << (method == "wcsph" ? "    stiffness: 400\n" : "")
                                     << R"(    sources:
      - box: {min: [0.48, 0.5, 0.48], max: [0.52, 0.54, 0.52]}
)" << extra;
    return sphfx::test::shotFolder("preroll_" + name, yaml.str());
}

struct Mean {
    double y = 0, vy = 0;
};
Mean meanOf(const ParticleFrame& p) {
    Mean m;
    for (std::size_t i = 0; i < p.size(); ++i) m.y += p.py[i], m.vy += p.vy[i];
    m.y /= double(p.size()), m.vy /= double(p.size());
    return m;
}

std::vector<nlohmann::json> frameRecords(const Shot& shot) {
    std::ifstream in(shot.logPath());
    std::vector<nlohmann::json> r;
    for (std::string line; std::getline(in, line);) {
        const auto j = nlohmann::json::parse(line);
        if (j.value("type", "") == "frame") r.push_back(j);
    }
    return r;
}
} // namespace

// The first frame of a 0.125 s pre-roll is the block after 0.125 s of free
// fall (v = -g T, drop g T^2 / 2 from the fill), at t = 0 in the cache; and it
// is the fourth frame of the same shot without a pre-roll (0.125 s = 3 frames
// at 24 fps), particle for particle to a hundredth of the spacing.
TEST(Preroll, TheFirstFrameIsTheStateAfterThePreroll) {
    const double T = 0.125, g = 9.81;
    const fs::path d = fallingBlock("fall");
    const Shot plain = loadShot(d / "shot.yaml");
    runSimStage(plain, quiet());
    const ParticleFrame fill = readParticleCache(plain.particlePath(1));
    const ParticleFrame later = readParticleCache(plain.particlePath(4));

    const Shot pre = loadShot(d / "shot.yaml", {"solver.preroll=0.125", "output=pre"});
    runSimStage(pre, quiet());
    CacheMetadata meta;
    const ParticleFrame first = readParticleCache(pre.particlePath(1), &meta);
    EXPECT_EQ(meta.timeSeconds, 0.0);
    EXPECT_EQ(meta.frame, 1);
    ASSERT_EQ(first.size(), fill.size());
    const Mean m0 = meanOf(fill), m1 = meanOf(first);
    // Within 1 %: the integrator's own error is dt / T (~0.1 % here, the
    // drop's); a pre-roll a frame too short or long would be 33 % off.
    EXPECT_NEAR(m1.vy, -g * T, 0.01 * g * T) << "mean vertical velocity after the pre-roll";
    EXPECT_NEAR(m0.y - m1.y, 0.5 * g * T * T, 0.01 * 0.5 * g * T * T) << "drop of the mean height";

    ASSERT_EQ(later.size(), first.size());
    double worst = 0;
    for (std::size_t i = 0; i < first.size(); ++i) {
        ASSERT_EQ(first.id[i], later.id[i]);
        worst = std::max({worst, std::fabs(double(first.px[i]) - later.px[i]),
                          std::fabs(double(first.py[i]) - later.py[i]), std::fabs(double(first.pz[i]) - later.pz[i])});
    }
    std::printf("pre-roll %.3f s: mean vy %.6f m/s (-g T %.6f), drop %.6f m (g T^2/2 %.6f); frame 1 against frame 4 "
                "without it: largest position difference %.3g m\n",
                T, m1.vy, -g * T, m0.y - m1.y, 0.5 * g * T * T, worst);
    EXPECT_LT(worst, 0.01 * 0.004) << "frame 1 after the pre-roll against frame 4 without it [m]";

    // The log: frame 1 says it was pre-rolled and counts the pre-roll's
    // substeps; the later frames are ordinary ones.
    const auto recs = frameRecords(pre);
    ASSERT_EQ(recs.size(), 4u);
    EXPECT_EQ(recs[0].at("frame"), 1);
    EXPECT_EQ(recs[0].at("preroll_seconds").get<double>(), T);
    EXPECT_GT(recs[0].at("substeps").get<int>(), 0);
    EXPECT_FALSE(recs[1].contains("preroll_seconds"));
    EXPECT_EQ(frameRecords(plain)[0].at("substeps"), 0) << "no pre-roll: frame 1 is the fill";
    fs::remove_all(d);
}

// The pre-roll is scene time before the first frame: an emitter starting at
// the first frame (the default) waits for it; one whose start_frame lies
// before the first frame emits during the pre-roll, on its schedule.
TEST(Preroll, EmittersKeepTheirFrames) {
    const fs::path d = fallingBlock("emit", "wcsph", R"(    emitters:
      - {shape: box, box: {min: [0.1, 0.1, 0.1], max: [0.2, 0.2, 0.2]}, rate: 240}
)");
    {
        const Shot shot = loadShot(d / "shot.yaml", {"solver.preroll=0.5", "frames=1-2"});
        runSimStage(shot, quiet());
        EXPECT_EQ(readParticleCache(shot.particlePath(1)).size(), 1000u) << "the emitter waits for frame 1";
        EXPECT_EQ(frameRecords(shot)[0].at("emitted"), 0);
        EXPECT_EQ(readParticleCache(shot.particlePath(2)).size(), 1010u) << "240/s over 1/24 s";
    }
    fs::remove_all(d / "out");
    {
        // starts at frame -2: 3 frames = 0.125 s before frame 1, 30 particles by then
        const Shot shot = loadShot(d / "shot.yaml", {"solver.preroll=0.5", "frames=1-2",
                                                     "fluids.water.emitters[0].start_frame=-2"});
        runSimStage(shot, quiet());
        EXPECT_EQ(readParticleCache(shot.particlePath(1)).size(), 1030u);
        EXPECT_EQ(frameRecords(shot)[0].at("emitted"), 30);
    }
    fs::remove_all(d);
}

// Resume and threads: the pre-rolled run's frames are bitwise the same on
// one thread and two, and when resumed from the first frame's checkpoint,
// which is written even when checkpoints are sparser (the pre-roll is the
// costly part); a resumed run does not pre-roll again. Both solvers.
TEST(Preroll, ResumesAndThreadCountsStayBitwise) {
    for (const char* method : {"wcsph", "dfsph"}) {
        SCOPED_TRACE(method);
        const fs::path d = fallingBlock(std::string("resume_") + method, method);
        const Shot shot = loadShot(d / "shot.yaml", {"solver.preroll=0.1"});
        const auto reference = sphfx::test::sameOnOneAndTwoThreads(shot);

        fs::remove_all(d / "out");
        SimStageOptions sparse = quiet();
        sparse.frames = std::vector<int>{1, 2};
        sparse.checkpointEvery = 3;
        runSimStage(shot, sparse);
        EXPECT_TRUE(fs::exists(d / "out/.sphfx/checkpoints/sim.0001.ckpt"));
        EXPECT_FALSE(fs::exists(d / "out/.sphfx/checkpoints/sim.0002.ckpt"));
        fs::remove(shot.particlePath(2));  // frame 2 lost: the run resumes at frame 1's checkpoint
        const SimStageResult r = runSimStage(shot, quiet());
        EXPECT_EQ(r.resumedFromFrame, 1);
        EXPECT_EQ(r.framesWritten, 3);
        EXPECT_EQ(cacheHashes(shot), reference) << "resumed after the pre-roll differs";
        const auto recs = frameRecords(shot);
        EXPECT_EQ(std::count_if(recs.begin(), recs.end(), [](const auto& j) { return j.contains("preroll_seconds"); }),
                  1)
            << "pre-rolled once over the two runs";
        fs::remove_all(d);
    }
}

TEST(Preroll, ANegativePrerollIsAnErrorNamingTheKey) {
    const fs::path d = fallingBlock("bad");
    try {
        loadShot(d / "shot.yaml", {"solver.preroll=-1"});
        ADD_FAILURE() << "accepted";
    } catch (const ShotError& e) {
        EXPECT_NE(std::string(e.what()).find("shot.yaml (--set solver.preroll=-1): solver.preroll: out of range"), std::string::npos)
            << e.what();
    }
    fs::remove_all(d);
}
