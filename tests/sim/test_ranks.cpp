// The solver split over ranks (sph_core.h, "Several processes") against one
// process, bit for bit: ranks are threads here (thread_comm.h), so this runs
// under the sanitizers; tests/mpi/ runs the same over OpenMPI.
#include "dfsph.h"
#include "solver.h"

#include "box_field.h"
#include "sim_test_util.h"
#include "thread_comm.h"

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <memory>
#include <mutex>

using namespace sphfx;
using test::box;
using test::initial;

namespace {
SimParams smallDamBreak() {
    SimParams p;
    p.domain = box(0, 0, 0, 0.16f, 0.1f, 0.02f);
    p.particleSpacing = 0.004f;
    FluidParams f;
    f.name = "water";
    f.restDensity = 1000.f;
    f.viscosity = 0.001f;
    f.stiffness = 400.f;
    f.boxSources.push_back(box(0, 0, 0, 0.04f, 0.08f, 0.02f));
    p.fluids.push_back(f);
    return p;
}

struct RankRun {
    std::vector<ParticleFrame> frames;
    std::vector<FrameStats> stats;
};

/// `frames` frames of 1/60 s, on one process (ranks = 0) or thread ranks.
RankRun run(const SimParams& p, int ranks, int frames, bool dfsph = false) {
    RankRun out;
    auto body = [&](Comm* comm) {
        std::unique_ptr<FluidSolver> s =
            dfsph ? std::make_unique<DfsphSolver>(p, initial(p), kNextIdFromParticles, comm)
                  : makeSolver(p, initial(p), kNextIdFromParticles, comm);
        for (int f = 1; f <= frames; ++f) {
            FrameStats st = s->advanceTo(f / 60.0, f);
            if (!comm || comm->rank() == 0) {
                out.frames.push_back(s->particles());
                out.stats.push_back(st);
            }
        }
    };
    if (ranks == 0) body(nullptr);
    else test::runRanks(ranks, [&](Comm& c) { body(&c); });
    return out;
}
} // namespace

TEST(Ranks, WcsphDamBreakOnTwoAndThreeRanksEqualsOneProcess) {
    const SimParams p = smallDamBreak();
    const RankRun one = run(p, 0, 4);
    for (int ranks : {2, 3}) {
        SCOPED_TRACE(::testing::Message() << ranks << " ranks");
        const RankRun r = run(p, ranks, 4);
        ASSERT_EQ(r.frames.size(), one.frames.size());
        for (std::size_t f = 0; f < one.frames.size(); ++f) {
            SCOPED_TRACE(::testing::Message() << "frame " << f + 1);
            test::expectBitwiseEqual(r.frames[f], one.frames[f]);
            EXPECT_EQ(r.frames[f].pressure, one.frames[f].pressure);
            EXPECT_EQ(r.stats[f].substeps, one.stats[f].substeps);
            EXPECT_EQ(r.stats[f].maxDensityError, one.stats[f].maxDensityError);
            EXPECT_EQ(r.stats[f].averageCompression, one.stats[f].averageCompression);
            EXPECT_EQ(r.stats[f].rankParticles.size(), std::size_t(ranks));
        }
    }
    // the fluid moved: the comparison is not between two rest states
    double maxV = 0;
    for (float v : one.frames.back().vx) maxV = std::max(maxV, double(std::fabs(v)));
    EXPECT_GT(maxV, 0.2);
}

TEST(Ranks, DfsphDamBreakOnTwoAndThreeRanksEqualsOneProcess) {
    // Both pressure solves iterate over the ranks' halos (kappa, the
    // accelerations and the velocities copied after each pass) and stop on
    // an exactly summed error: the same iterations and bits as one process.
    const SimParams p = smallDamBreak();
    const RankRun one = run(p, 0, 3, true);
    for (int ranks : {2, 3}) {
        SCOPED_TRACE(::testing::Message() << ranks << " ranks");
        const RankRun r = run(p, ranks, 3, true);
        ASSERT_EQ(r.frames.size(), one.frames.size());
        for (std::size_t f = 0; f < one.frames.size(); ++f) {
            SCOPED_TRACE(::testing::Message() << "frame " << f + 1);
            test::expectBitwiseEqual(r.frames[f], one.frames[f]);  // warm-start state included
            EXPECT_EQ(r.stats[f].substeps, one.stats[f].substeps);
            EXPECT_EQ(r.stats[f].densitySolve.iterations, one.stats[f].densitySolve.iterations);
            EXPECT_EQ(r.stats[f].divergenceSolve.iterations, one.stats[f].divergenceSolve.iterations);
            EXPECT_EQ(r.stats[f].densitySolve.lastError, one.stats[f].densitySolve.lastError);
        }
    }
    EXPECT_GT(one.stats.back().densitySolve.iterations, one.stats.back().densitySolve.solves);  // it iterated
    double maxV = 0;
    for (float v : one.frames.back().vx) maxV = std::max(maxV, double(std::fabs(v)));
    EXPECT_GT(maxV, 0.2);
}

TEST(Ranks, DfsphAgainstAColliderOnTwoRanksAndOneThreadEqualsOneProcess) {
    // A block on the floor in the middle of the column, where the two
    // ranks' slabs meet (balanced by particle count): the density solve
    // interpolates the block's sample pressures from kappa every iteration,
    // each rank those of its own layers, and takes the samples of the
    // layers next to its slab from its neighbour (without that exchange
    // the ranks' frames differ: checked).
    SimParams p = smallDamBreak();
    ColliderParams c;
    c.name = "block";
    c.shape = std::make_shared<test::BoxField>(std::array<float, 3>{0.02f, 0.01f, 0.01f},
                                               std::array<float, 3>{0.006f, 0.01f, 0.02f});
    p.scene.colliders.push_back(c);
    const RankRun one = run(p, 0, 3, true);
    const RankRun two = run(p, 2, 3, true);
    RankRun serial;  // one process on one thread
    tbb::task_arena arena(1);
    arena.execute([&] { serial = run(p, 0, 3, true); });
    ASSERT_EQ(two.frames.size(), one.frames.size());
    ASSERT_EQ(serial.frames.size(), one.frames.size());
    for (std::size_t f = 0; f < one.frames.size(); ++f) {
        SCOPED_TRACE(::testing::Message() << "frame " << f + 1);
        test::expectBitwiseEqual(two.frames[f], one.frames[f]);
        test::expectBitwiseEqual(serial.frames[f], one.frames[f]);
        EXPECT_EQ(two.stats[f].densitySolve.iterations, one.stats[f].densitySolve.iterations);
        EXPECT_EQ(two.stats[f].densitySolve.lastError, one.stats[f].densitySolve.lastError);
    }
    uint64_t hits = 0;
    for (const FrameStats& st : one.stats) hits += st.scene.collisions;
    EXPECT_GT(hits, 0u);  // the fluid pressed on the block
}

TEST(Ranks, EmittersBlockedByFluidOnSeveralRanksEqualOneProcess) {
    // A disc at the column's top where the two ranks' slabs meet, half in
    // the water: its particles there are not emitted (the room test sums
    // the fluid round each newborn over the ranks, exactly), the upper
    // half's are; every rank decides the same, so ids and bits match.
    SimParams p = smallDamBreak();
    EmitterParams e;
    e.shape = EmitterParams::Shape::Disc;
    e.center = {0.02f, 0.08f, 0.01f};
    e.normal = {1, 0, 0};
    e.radius = 0.008f;
    e.rate = 1625;  // 13 points x 0.5 m/s / 4 mm
    e.velocity = {0.5f, 0, 0};
    p.scene.emitters.push_back(e);
    for (bool dfsph : {false, true}) {
        SCOPED_TRACE(dfsph ? "dfsph" : "wcsph");
        const RankRun one = run(p, 0, 3, dfsph);
        uint64_t blocked = 0, emitted = 0;
        for (const FrameStats& st : one.stats) blocked += st.scene.blockedInFluid, emitted += st.scene.emitted;
        EXPECT_GT(blocked, 0u);
        EXPECT_GT(emitted, 0u);
        for (int ranks : {2, 3}) {
            SCOPED_TRACE(::testing::Message() << ranks << " ranks");
            const RankRun r = run(p, ranks, 3, dfsph);
            ASSERT_EQ(r.frames.size(), one.frames.size());
            for (std::size_t f = 0; f < one.frames.size(); ++f) {
                SCOPED_TRACE(::testing::Message() << "frame " << f + 1);
                test::expectBitwiseEqual(r.frames[f], one.frames[f]);
                EXPECT_EQ(r.stats[f].scene.emitted, one.stats[f].scene.emitted);
                EXPECT_EQ(r.stats[f].scene.blockedInFluid, one.stats[f].scene.blockedInFluid);
            }
        }
    }
}

TEST(Ranks, TooManyRanksForTheDomainIsRefused) {
    // 0.16 m + 2 h of cells of h = 8 mm: 22 layers, 7 ranks need 21, 8 need 24
    const SimParams p = smallDamBreak();
    EXPECT_NO_THROW(run(p, 7, 1));
    std::mutex m;
    int refused = 0;
    test::runRanks(8, [&](Comm& c) {
        try {
            makeSolver(p, initial(p), kNextIdFromParticles, &c);
        } catch (const std::invalid_argument& e) {
            std::lock_guard<std::mutex> lock(m);
            refused += std::string(e.what()).find("too few for 8 ranks") != std::string::npos;
        }
    });
    EXPECT_EQ(refused, 8);
}
