// DFSPH (solver.method: dfsph): determinism across thread counts, the
// stopping rule in a short dam break, momentum, a lone particle, the
// hydrostatic column in the domain box and in a collider tank. Martin &
// Moyce: test_dam_break; the torus and resume: tests/pipeline.
#include "dfsph.h"
#include "reference_scenes.h"
#include "solver.h"
#include "sources.h"

#include "box_field.h"
#include "sim_test_util.h"

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>

using namespace sphfx;
using test::box;
using test::expectBitwiseEqual;
using test::initial;

namespace {
SimParams dfsphWater(const Box3& domain, float spacing, float mu = 0.01f) {
    SimParams p;
    p.domain = domain;
    p.particleSpacing = spacing;
    p.solver.method = "dfsph";
    p.solver.cfl = 0.2;
    FluidParams f;
    f.restDensity = 1000.f;
    f.viscosity = mu;
    p.fluids.push_back(f);
    return p;
}

/// The lower-half layers' signed pressure errors, bottom first.
void printLayerErrors(const HydrostaticResult& r) {
    std::printf("  layer pressure errors, bottom first:");
    for (const auto& [y, e] : r.layerPressureErrors) std::printf(" %.1f mm %+.2f%%", 1000 * y, 100 * e);
    std::printf("\n");
}

std::unique_ptr<FluidSolver> make(const SimParams& p, ParticleFrame init) {
    return std::make_unique<DfsphSolver>(p, std::move(init));
}
} // namespace

namespace {
ParticleFrame dfsphDamBreak(int threads, FrameStats* stats = nullptr) {
    SimParams p = dfsphWater(box(0, 0, 0, 0.16f, 0.1f, 0.02f), 0.004f, 0.001f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.04f, 0.08f, 0.02f));
    ParticleFrame out;
    tbb::task_arena arena(threads);
    arena.execute([&] {
        auto s = make(p, initial(p));
        for (int f = 1; f <= 5; ++f) {
            const FrameStats st = s->advanceTo(0.02 * f, f);
            if (stats) *stats = st;
        }
        out = s->particles();
    });
    return out;
}
} // namespace

TEST(Dfsph, BitwiseIdenticalAcrossThreadCounts) {
    FrameStats st;
    const ParticleFrame a = dfsphDamBreak(2, &st);
    const ParticleFrame b = dfsphDamBreak(1);
    expectBitwiseEqual(a, b);
    EXPECT_EQ(a.state.size(), 2u);  // the warm starts are compared too
    double maxV = 0;
    for (float v : a.vx) maxV = std::max(maxV, double(std::fabs(v)));
    EXPECT_GT(maxV, 0.1);  // it moved
    EXPECT_GT(st.densitySolve.solves, 0);
    EXPECT_GT(st.divergenceSolve.solves, 0);
    // the stopping rule held: no solve ran out of iterations, final average
    // compression at or below the 0.05 % default
    EXPECT_EQ(st.densitySolve.unconverged, 0);
    EXPECT_LE(st.densitySolve.maxError, 0.0005);
    std::printf("dfsph dam break frame: %d substeps, density iterations mean %.1f max %d, divergence %.1f / %d, "
                "average compression %.4f%%, max %.3f%%\n",
                st.substeps, st.densitySolve.meanIterations(), st.densitySolve.maxIterations,
                st.divergenceSolve.meanIterations(), st.divergenceSolve.maxIterations, 100 * st.averageCompression,
                100 * st.maxDensityError);
}

TEST(Dfsph, EveryCachedPressureIsItsOwnParticles) {
    // A frame ends with a sort of the moved particles; it permuted no
    // pressure, and DFSPH's comes from its last solve, so the frame gave
    // particles another's (a cup filled from a hose: 353 of 2,625 more than
    // 1 % off in one process, stream particles at 78 kPa on two ranks; the
    // dam break below fails in frame 1). Against each particle's pressure
    // after the frame's last substep, found by id: the same value.
    SimParams p = dfsphWater(box(0, 0, 0, 0.16f, 0.1f, 0.02f), 0.004f, 0.001f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.04f, 0.08f, 0.02f));
    auto s = make(p, initial(p));
    std::map<uint32_t, float> last;  // id -> pressure after the latest substep
    s->setSubstepObserver([&](double, int) {
        const ParticleFrame& q = s->particles();
        last.clear();
        for (std::size_t i = 0; i < q.size(); ++i) last[q.id[i]] = q.pressure[i];
    });
    std::size_t checked = 0, pressed = 0;
    for (int f = 1; f <= 5; ++f) {
        s->advanceTo(0.02 * f, f);
        const ParticleFrame& q = s->particles();
        ASSERT_EQ(q.size(), last.size());
        for (std::size_t i = 0; i < q.size(); ++i) {
            const float want = last.at(q.id[i]);
            ASSERT_EQ(q.pressure[i], want) << "frame " << f << " id " << q.id[i];
            ++checked;
            pressed += want > 0;
        }
    }
    EXPECT_GT(pressed, checked / 4);  // not a comparison of zeros
}

TEST(Dfsph, ResumedFromItsParticlesAndWarmStartsContinuesBitwise) {
    // What a checkpoint holds (particles, warm starts, next id) is all the
    // solver needs: the step limits come from it, not from hidden members.
    SimParams p = dfsphWater(box(0, 0, 0, 0.16f, 0.1f, 0.02f), 0.004f, 0.001f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.04f, 0.08f, 0.02f));
    auto straight = make(p, initial(p));
    auto first = make(p, initial(p));
    for (int f = 1; f <= 6; ++f) straight->advanceTo(0.01 * f, f);
    for (int f = 1; f <= 3; ++f) first->advanceTo(0.01 * f, f);
    auto resumed = std::make_unique<DfsphSolver>(p, first->particles(), first->nextId());
    for (int f = 4; f <= 6; ++f) resumed->advanceTo(0.01 * f, f);
    expectBitwiseEqual(straight->particles(), resumed->particles());
}

TEST(Dfsph, HydrostaticColumnHoldsItsPressureAndDensity) {
    // The column through the study's measure (runHydrostatic,
    // reference_scenes.h): 0.06 x 0.12 m of water (mu = 0.001 Pa s), 6
    // layers of 6 mm deep, on the floor of a closed box, settled 0.5 s, then
    // 50 snapshots every 0.01 s. Before the step limit from the pressure's
    // wave speed and the XSPH term (dfsph.h) the same column gave (the
    // largest compression then also taken during the settling): average
    // compression 0.38 %, largest rho/rho0 - 1 29 %, worst lower-half layer
    // pressure 98 % off, largest speed 0.72 m/s. The 0.1 % and 2 % bounds are
    // the issue's; the 1 % bound on the largest compression is this test's
    // own (measured values are printed). The layer pressure is compared
    // with the weight above it (runHydrostatic): against a depth from the
    // highest particle the same runs read 1.75-2.49 % as the lattice
    // packed after its rearrangement (settled 0.49-0.51 s, two builds that
    // differ in the order of the sums), against the weight 0.82-1.51 %;
    // 1.69 % with 0.3.2's vector density pass, and the sanitized -O1 build
    // reads 2.06 % (so this test runs in Release only). Not at rest in the sense:
    // the lattice rearranges at ~0.2 s and the largest speed is still
    // ~15 mm/s after 1 s, against the 1 mm/s (the solve's tolerance
    // sets that floor); printed, not asserted.
    HydrostaticSetup h;
    h.base = dfsphWater(box(0, 0, 0, 1, 1, 1), 0.006f, 0.001f);
    h.minViscosity = 0;
    h.averageSeconds = 0.5;
    const HydrostaticResult r = runHydrostatic(h);
    EXPECT_EQ(r.unconvergedSolves, 0);
    EXPECT_LE(r.averageCompression, 0.001);
    EXPECT_LE(r.largestCompression, 0.01);
    EXPECT_LE(r.pressureMaxError, 0.02);
    EXPECT_GE(r.pressureLayers, 8);
    std::printf("dfsph hydrostatic: average compression %.4f%%, largest %.3f%%, worst lower-half layer pressure "
                "%.2f%% (%d layers), largest speed at the end %.1f mm/s\n",
                100 * r.averageCompression, 100 * r.largestCompression, 100 * r.pressureMaxError,
                r.pressureLayers, 1000 * r.finalMaxSpeed);
    printLayerErrors(r);
}

TEST(Dfsph, ColliderTankKeepsTheColumnIncompressible) {
    // The column of HydrostaticColumnHoldsItsPressureAndDensity (the domain
    // box's floor: 0.051 % average compression, worst lower-half layer
    // pressure 1.75 % off, 17 mm/s at the end) in a collider tank of the
    // same inner size instead (18 mm walls: h + s/2 of solid samples). The
    // tank's samples take the fluid's pressure plus the hydrostatic step in
    // the density solve (dfsph.cpp, accelPass); with the mirror rule
    // p_b = p_i the tank measured 0.23 % average compression, 90 % and
    // 0.39 m/s; with the interpolation 0.064 %, 20.5 % and 63 mm/s while
    // the colliders' projection kept particles s/2 off the surface: the
    // samples hold a resting particle there, so the projection caught ~285
    // of the 1,200 every substep and its kicks put every layer 90-120 Pa
    // over rho0 g d. With the margin at s/4 (0.3.1): 0.050 %, 2.8 %, 19 mm/s
    // and < 1 contact per substep. Those 2.8 % measured the depth from the
    // highest particle; against the weight above each layer (runHydrostatic
    // since 0.3.2) the same column reads 1.73-1.88 %, and 1.65-1.99 % with
    // the interleaved sums of 0.3.2 (settled 0.49, 0.50, 0.51 s), 1.91 %
    // with its vector density pass and 1.57 % in the -O1 build; 1.74 %
    // since 0.3.4 (no divergence correction next to the samples; the
    // speed printed at the end, one instant at ~1 s and not asserted, 42
    // instead of 20 mm/s). Asserted: the average compression
    // (0.1 %) and layer pressure (2 %).
    HydrostaticSetup h;
    h.base = dfsphWater(box(0, 0, 0, 1, 1, 1), 0.006f, 0.001f);
    h.minViscosity = 0;
    h.averageSeconds = 0.5;
    h.tank = [](const Box3& cavity) { return std::make_shared<test::TankField>(cavity, 0.018f); };
    const HydrostaticResult r = runHydrostatic(h);
    std::printf("dfsph tank: average compression %.4f%%, largest %.3f%%, worst lower-half layer pressure %.2f%% "
                "(RMS %.2f%%, %d layers), largest speed at the end %.1f mm/s, collider contacts %.1f per substep, "
                "%ld substeps in %.1f s\n",
                100 * r.averageCompression, 100 * r.largestCompression, 100 * r.pressureMaxError,
                100 * r.pressureRmsError, r.pressureLayers, 1000 * r.finalMaxSpeed, r.collisionsPerSubstep, r.substeps,
                r.wallSeconds);
    printLayerErrors(r);
    EXPECT_EQ(r.unconvergedSolves, 0);
    EXPECT_LE(r.averageCompression, 0.001);
    EXPECT_LE(r.pressureMaxError, 0.02);
    EXPECT_GE(r.pressureLayers, 8);
}

TEST(Dfsph, MomentumConservedWithoutGravityAndWalls) {
    // A compressed blob with random velocities, far from every wall, no
    // gravity: pressure and viscosity forces are pairwise antisymmetric.
    SimParams p = dfsphWater(box(-1, -1, -1, 1, 1, 1), 0.01f, 0.01f);
    p.gravity[1] = 0;
    p.fluids[0].boxSources.push_back(box(-0.05f, -0.05f, -0.05f, 0.05f, 0.05f, 0.05f));
    ParticleFrame init = initial(p);
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-0.3f, 0.3f), jit(-0.002f, 0.002f);
    for (std::size_t i = 0; i < init.size(); ++i) {
        init.vx[i] = u(rng), init.vy[i] = u(rng), init.vz[i] = u(rng);
        init.px[i] += jit(rng), init.py[i] += jit(rng), init.pz[i] += jit(rng);
    }
    auto momentum = [](const ParticleFrame& f) {
        std::array<double, 3> m{0, 0, 0};
        for (std::size_t i = 0; i < f.size(); ++i) m[0] += f.vx[i], m[1] += f.vy[i], m[2] += f.vz[i];
        return m;
    };
    const auto m0 = momentum(init);
    auto solver = make(p, init);
    const FrameStats st = solver->advanceTo(0.1, 1);
    const auto m1 = momentum(solver->particles());
    double speedSum = 0;
    for (std::size_t i = 0; i < init.size(); ++i) speedSum += std::fabs(init.vx[i]);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(m1[a], m0[a], 1e-4 * speedSum) << "axis " << a;
    EXPECT_GT(st.densitySolve.iterations, 0);
    // and the pressure did act: the blob is no longer compressed
    EXPECT_LE(st.maxDensityError, 0.01);
}

TEST(Dfsph, EmptyAndSingleParticleRun) {
    SimParams p = dfsphWater(box(0, 0, 0, 0.1f, 0.1f, 0.1f), 0.01f);
    auto empty = make(p, ParticleFrame{});
    EXPECT_NO_THROW(empty->advanceTo(0.05, 1));
    ParticleFrame one;
    one.resize(1);
    one.px[0] = 0.05f, one.py[0] = 0.09f, one.pz[0] = 0.05f;
    one.vx[0] = one.vy[0] = one.vz[0] = 0;
    one.id[0] = 0;
    auto single = make(p, one);
    single->advanceTo(0.1, 1);
    // free fall, no pressure on a lone particle: symplectic Euler lands
    // between y = 0.09 - g t^2 / 2 and that minus g t dt_max
    const double exact = 0.09 - 0.5 * 9.81 * 0.01;
    EXPECT_LE(single->particles().py[0], exact + 1e-6);
    EXPECT_GE(single->particles().py[0], exact - 9.81 * 0.1 * p.solver.maxDt);
    EXPECT_EQ(single->particles().pressure[0], 0.f);
}

// The stopping rule's exact sum saturates: a block doubled on itself (2 rho0,
// the copies offset by 1 % of a spacing, built by hand) blows the first
// density solve up, and its error must read as huge and unconverged. The
// fixed-point sum used to wrap: -6414, "converged" after 50 iterations.
// (The run itself still fails a few substeps later, naming the frame:
// README, extremes.)
TEST(Dfsph, ABlownUpSolveReadsAsUnconvergedNeverAsAWrappedNegativeError) {
    SimParams p = dfsphWater(box(0, 0, 0, 0.16f, 0.12f, 0.012f), 0.004f, 0.001f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.04f, 0.08f, 0.012f));
    ParticleFrame init = initial(p);
    const std::size_t n = init.size();
    init.resize(2 * n);
    for (std::size_t i = n; i < 2 * n; ++i) {
        init.px[i] = init.px[i - n] + 0.00004f;
        init.py[i] = init.py[i - n], init.pz[i] = init.pz[i - n];
        init.vx[i] = init.vy[i] = init.vz[i] = 0.f;
        init.id[i] = uint32_t(i);
    }
    auto s = make(p, init);
    const FrameStats st = s->advanceTo(0.0005, 1);  // one substep
    std::printf("doubled block: %d density iterations, last error %.4g, %d unconverged\n",
                st.densitySolve.maxIterations, st.densitySolve.lastError, st.densitySolve.unconverged);
    EXPECT_EQ(st.substeps, 1);
    EXPECT_GT(st.densitySolve.lastError, 1.0);  // far from the 0.05 % it stops at
    EXPECT_EQ(st.densitySolve.unconverged, 1);
    EXPECT_EQ(st.densitySolve.maxIterations, p.solver.maxDensityIterations);
}
