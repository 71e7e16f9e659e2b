// WCSPH solver behaviour: determinism, hydrostatics, conservation, walls,
// free-surface pressure, degenerate inputs, failure reporting.
#include "analysis.h"
#include "kernels.h"
#include "solver.h"
#include "sources.h"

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
SimParams waterIn(const Box3& domain, float spacing, float stiffness = 400.f, float mu = 0.001f) {
    SimParams p;
    p.domain = domain;
    p.particleSpacing = spacing;
    FluidParams f;
    f.name = "water";
    f.restDensity = 1000.f;
    f.viscosity = mu;
    f.stiffness = stiffness;
    p.fluids.push_back(f);
    return p;
}

ParticleFrame runSmallDamBreak(int threads) {
    SimParams p = waterIn(box(0, 0, 0, 0.16f, 0.1f, 0.02f), 0.004f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.04f, 0.08f, 0.02f));
    ParticleFrame out;
    tbb::task_arena arena(threads);
    arena.execute([&] {
        auto s = makeSolver(p, initial(p));
        s->advanceTo(0.05, 1);
        out = s->particles();
    });
    return out;
}
} // namespace

TEST(Solver, BitwiseIdenticalForSameInputAndAcrossThreadCounts) {
    const ParticleFrame a = runSmallDamBreak(2);
    const ParticleFrame b = runSmallDamBreak(2);
    const ParticleFrame c = runSmallDamBreak(1);
    expectBitwiseEqual(a, b);
    expectBitwiseEqual(a, c);
    // and the fluid did move (the comparison is not between two rest states)
    double maxV = 0;
    for (float v : a.vx) maxV = std::max(maxV, double(std::fabs(v)));
    EXPECT_GT(maxV, 0.1);
}

TEST(Solver, EveryMethodsStateFitsWhatTheMemoryCheckCounts) {
    // `check` and the memory limit count SolverMethod::bytesPerParticle per
    // particle (sim_stage.cpp): every method's real state after a few
    // substeps of flow (a 3D dam break of ~27k particles with wall images)
    // must fit in it. DFSPH's recorded neighbours are most of its state.
    for (const SolverMethod& m : solverMethods()) {
        SimParams p = waterIn(box(0, 0, 0, 0.24f, 0.15f, 0.06f), 0.003f, 3000.f);
        p.solver.method = m.name;
        p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.06f, 0.12f, 0.06f));
        auto s = makeSolver(p, initial(p));
        s->advanceTo(0.01, 1);
        const double b = s->bytesPerParticle();
        std::printf("%s: %zu particles, %.1f bytes each (counted: %.0f)\n", m.name.c_str(), s->particles().size(), b,
                    m.bytesPerParticle);
        EXPECT_LE(b, m.bytesPerParticle) << m.name;
        EXPECT_GT(b, 0.0) << m.name;
    }
}

TEST(Solver, EveryMethodsRestStepIsTheStepItTakesAtRest) {
    // `check` estimates the substeps per frame from the registry's restStep
    // (sim_stage.cpp): on a column at rest (after 0.5 s) the solver's largest
    // step must be within 10 % of that step (WCSPH: cfl h / c; DFSPH:
    // cfl h / sqrt(g H)), and each method describes itself under its own
    // name. The column fills the tank's width: until 0.3.2 it stood 4 cm
    // wide in the 10 cm tank, collapsed, and at 0.5 s still sloshed at
    // 0.9-1.2 m/s, so DFSPH's step was its flow-speed limit (0.68 ms against
    // the estimate's 0.74: 0.93x, passing) until the order of its sums
    // changed (0.84 ms, 1.14x; 22-35 substeps per frame over three builds).
    // At rest the three builds' largest steps are 0.97-1.02x the estimate
    // (DFSPH's follows the last solve's largest pressure, which fluctuates
    // by a few percent), so "<= the estimate" was not a bound either.
    for (const SolverMethod& m : solverMethods()) {
        SimParams p = waterIn(box(0, 0, 0, 0.1f, 0.2f, 0.02f), 0.004f, 3000.f, 0.f);
        p.solver.method = m.name;
        p.solver.cfl = m.defaultCfl;
        p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.1f, 0.12f, 0.02f));
        const double est = m.restStep(p);
        auto s = makeSolver(p, initial(p));
        // (DFSPH's first steps are longer: no pressure has built yet; its
        // estimate is the step once the column carries its weight.)
        FrameStats st;
        for (int f = 1; f <= 30; ++f) st = s->advanceTo(f / 60.0, f);
        std::printf("%s: estimated %.4g s, took %.4g-%.4g s (largest %.3f x; %d substeps, largest speed %.1f mm/s); "
                    "%s\n",
                    m.name.c_str(), est, st.minDtSeconds, st.maxDtSeconds, st.maxDtSeconds / est, st.substeps,
                    1000 * st.maxSpeed, m.describe(p.solver).c_str());
        ASSERT_TRUE(std::isfinite(est) && est > 0) << m.name;
        EXPECT_LE(st.maxDtSeconds, 1.1 * est) << m.name;
        EXPECT_GE(st.maxDtSeconds, 0.9 * est) << m.name;
        EXPECT_LT(st.maxSpeed, 0.1) << m.name;  // at rest, not the collapse of a narrow column
        EXPECT_EQ(m.describe(p.solver).rfind(m.name + ": ", 0), 0u) << m.name;
    }
}

TEST(Solver, IdsStayAPermutationOfTheInitialIds) {
    const ParticleFrame a = runSmallDamBreak(2);
    std::vector<uint32_t> ids = a.id;
    std::sort(ids.begin(), ids.end());
    for (std::size_t i = 0; i < ids.size(); ++i) ASSERT_EQ(ids[i], i);
}

TEST(Solver, HydrostaticColumnSettles) {
    // Column 0.06 x 0.12 x 0.024 on the floor of a closed box. Settle 0.5 s
    // (viscous, to damp the initial bounce), then average 120 snapshots over
    // 1.2 s. The column is never quite at rest: WCSPH keeps a slow breathing
    // mode (period ~0.48 s; the centre of mass moves +-0.2 mm, the lower
    // half's mean pressure 0.24-1.98 x rho0 g d, the mean density 994-1001
    // kg/m^3; 0.5-2 Pa s of viscosity does not damp it; bench/
    // hydrostatic_modes prints it), plus the acoustic
    // mode (period 4 H / c ~ 0.024 s). This test once averaged 20 snapshots
    // every 0.02 s: that sampling aliases the acoustic mode into a slow beat
    // and 0.4 s is less than one breathing period, so the average measured
    // a phase, which each build's rounding decides (worst layer 2.2 % at
    // -O3 -march=native, 12.2 % at -O2 -march=native). 120 snapshots every
    // 0.01 s over 2.5 periods: 2.9 % / 3.2 % / 3.2 % (-O3 native, -O2
    // native, -O2 or -O3 generic).
    const float s = 0.004f;
    const float H0 = 0.12f;
    SimParams p = waterIn(box(0, 0, 0, 0.06f, 0.2f, 0.024f), s, 400.f, 0.5f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.06f, H0, 0.024f));
    auto solver = makeSolver(p, initial(p));
    double t = 0.5;
    solver->advanceTo(t, 1);
    const double g = 9.81;
    std::map<int, double> pSum, dSum;
    std::map<int, int> count;
    double meanErr = 0, topSum = 0;
    const int snaps = 120;
    for (int k = 0; k < snaps; ++k) {
        t += 0.01;
        solver->advanceTo(t, 1);
        const ParticleFrame& q = solver->particles();
        double top = 0, err = 0;
        for (std::size_t i = 0; i < q.size(); ++i) {
            err += std::fabs(q.density[i] / 1000.0 - 1.0);
            top = std::max(top, double(q.py[i]));
            for (int a = 0; a < 3; ++a) {
                const float x = a == 0 ? q.px[i] : a == 1 ? q.py[i] : q.pz[i];
                ASSERT_GE(x, p.domain.min[a]);
                ASSERT_LE(x, p.domain.max[a]);
            }
        }
        meanErr += err / double(q.size()) / snaps;
        const double H = top + 0.5 * s;  // free surface: top particle + half a spacing
        topSum += H / snaps;
        for (std::size_t i = 0; i < q.size(); ++i) {
            const int L = int(q.py[i] / s);
            pSum[L] += q.pressure[i];
            dSum[L] += H - q.py[i];
            ++count[L];
        }
    }
    EXPECT_LE(meanErr, 0.01);
    // Interior: the lower half of the column (within a few h of the free
    // surface the kernel is cut off and the clamp lowers p; see README).
    double worst = 0, worstThird = 0;
    int layers = 0;
    for (auto& [L, n] : count) {
        const double pMean = pSum[L] / n, dMean = dSum[L] / n;
        // reported, not asserted: the same measure from a third of the depth down
        if (dMean >= topSum / 3)
            worstThird = std::max(worstThird, std::fabs(pMean - 1000.0 * g * dMean) / (1000.0 * g * dMean));
        if (dMean < 0.5 * topSum) continue;
        ++layers;
        const double rel = std::fabs(pMean - 1000.0 * g * dMean) / (1000.0 * g * dMean);
        worst = std::max(worst, rel);
        EXPECT_LE(rel, 0.05) << "layer at y = " << L * s << " depth " << dMean << " p " << pMean;
    }
    EXPECT_GE(layers, 12);
    std::printf("hydrostatic: mean |rho/rho0-1| %.4f, worst layer pressure error %.2f%% (lower half), %.2f%% "
                "(below a third of the depth)\n",
                meanErr, 100 * worst, 100 * worstThird);
    RecordProperty("worst_layer_pressure_error", std::to_string(worst));
    RecordProperty("mean_density_error", std::to_string(meanErr));
}

TEST(Solver, ColumnTouchingWallsAndFloorStartsWithoutKick) {
    // The box exactly filled: particles half a spacing from every wall.
    const float s = 0.004f;
    SimParams p = waterIn(box(0, 0, 0, 0.08f, 0.16f, 0.04f), s);
    p.fluids[0].boxSources.push_back(p.domain);
    auto solver = makeSolver(p, initial(p));
    FrameStats st = solver->advanceTo(0.0, 1);
    EXPECT_LT(std::fabs(st.maxDensityError), 1e-4);  // the wall images complete the lattice
    // First substeps: nothing moves faster than free fall would make it.
    double t = 0;
    for (int k = 0; k < 20; ++k) {
        t += 1e-4;
        st = solver->advanceTo(t, 1);
        EXPECT_LE(st.maxSpeed, 9.81 * t * 1.5 + 1e-3) << "after " << t << " s";
    }
    // Without gravity the filled box is an equilibrium: it stays at rest.
    p.gravity[1] = 0;
    auto still = makeSolver(p, initial(p));
    const FrameStats st2 = still->advanceTo(0.01, 1);
    EXPECT_LT(st2.maxSpeed, 1e-3);
}

TEST(Solver, MomentumConservedWithoutGravityAndWalls) {
    // A blob in the middle of a big box with random velocities: pressure and
    // artificial viscosity are pairwise antisymmetric, so sum m v holds.
    const float s = 0.005f;
    SimParams p = waterIn(box(0, 0, 0, 1, 1, 1), s, 400.f, 0.f);
    p.gravity[1] = 0;
    p.fluids[0].boxSources.push_back(box(0.45f, 0.45f, 0.45f, 0.55f, 0.55f, 0.55f));
    ParticleFrame init = initial(p);
    std::mt19937 rng(5);
    std::normal_distribution<float> nd(0.f, 0.05f);
    for (std::size_t i = 0; i < init.size(); ++i) {
        init.vx[i] = nd(rng);
        init.vy[i] = nd(rng);
        init.vz[i] = nd(rng);
    }
    auto solver = makeSolver(p, init);
    const double m = solver->particleMass(0);
    const auto P0 = totalMomentum(solver->particles(), m);
    const double scale = momentumMagnitudeSum(solver->particles(), m);
    const FrameStats st = solver->advanceTo(0.05, 1);
    ASSERT_GT(st.substeps, 50);
    const auto P1 = totalMomentum(solver->particles(), m);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(P1[a], P0[a], 1e-5 * scale) << "axis " << a;
}

TEST(Solver, ViscosityOnlyRemovesKineticEnergy) {
    // A shear flow in an expanded lattice (density below rest: clamped
    // pressure is zero), so only viscosity acts: kinetic energy must fall at
    // every substep.
    const float s = 0.005f;
    SimParams p = waterIn(box(0, 0, 0, 1, 1, 1), s, 400.f, 0.5f);
    p.gravity[1] = 0;
    ParticleFrame init;
    uint32_t id = 0;
    fillBox(box(0.4f, 0.4f, 0.4f, 0.6f, 0.6f, 0.6f), 1.1f * s, 0, false, init, id);
    for (std::size_t i = 0; i < init.size(); ++i) init.vx[i] = 0.1f * std::sin(60.f * init.py[i]);
    auto solver = makeSolver(p, init);
    const double m = solver->particleMass(0);
    double e = kineticEnergy(solver->particles(), m), t = 0;
    const double e0 = e;
    for (int k = 0; k < 200; ++k) {
        t += 2e-4;
        solver->advanceTo(t, 1);
        const double e1 = kineticEnergy(solver->particles(), m);
        ASSERT_LT(e1, e) << "substep " << k;
        e = e1;
    }
    EXPECT_LT(e, 0.99 * e0);
}

TEST(Solver, NegativePressureClampedAtTheFreeSurface) {
    // Two particles closer than h, far from walls, no gravity: their density
    // is below rest, so p = k (rho - rho0) < 0. Clamped (default), they feel
    // no force and stay where they are; allowed, they attract.
    const float s = 0.01f;
    for (auto mode : {NegativePressure::Clamp, NegativePressure::Allow}) {
        SimParams p = waterIn(box(0, 0, 0, 1, 1, 1), s, 400.f, 0.f);
        p.gravity[1] = 0;
        p.solver.negativePressure = mode;
        ParticleFrame f;
        f.resize(2);
        f.px = {0.5f, 0.5f + s};
        f.py = {0.5f, 0.5f};
        f.pz = {0.5f, 0.5f};
        f.vx = f.vy = f.vz = {0.f, 0.f};
        f.id = {0, 1};
        auto solver = makeSolver(p, f);
        // one short substep: enough to move, short of the pair colliding
        solver->advanceTo(1e-5, 1);
        const ParticleFrame& q = solver->particles();
        EXPECT_LT(q.density[0], 1000.f);
        const std::size_t a = q.id[0] == 0 ? 0 : 1, b = 1 - a;
        if (mode == NegativePressure::Clamp) {
            EXPECT_EQ(q.pressure[0], 0.f);
            EXPECT_EQ(q.px[a], 0.5f);  // not a bit moved
            EXPECT_EQ(q.px[b], 0.5f + s);
            EXPECT_EQ(q.vx[a], 0.f);
        } else {
            EXPECT_LT(q.pressure[0], 0.f);
            EXPECT_GT(q.vx[a], 0.f);  // pulled towards each other
            EXPECT_LT(q.vx[b], 0.f);
            EXPECT_LT(q.px[b] - q.px[a], s);
        }
    }
}

TEST(Solver, DensityIsTheSumOverEveryNeighbourWithinH) {
    // Random points (no lattice, so pairs fall at every distance and cells
    // hold 0 to ~10), away from the walls (no images): each density the
    // solver computes is m sum_j W_poly6 over every j within h, summed here
    // over all pairs in double. The pair loops see only the candidates within
    // h of the cell's box; one neighbour closer than 0.95 h left out would
    // move a density by >= 9e-4 of its self term, 90x the tolerance.
    const float s = 0.02f;
    SimParams p = waterIn(box(0, 0, 0, 1, 1, 1), s, 400.f, 0.f);
    p.gravity[1] = 0;
    const float h = p.kernelRadius();
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(0.3f, 0.7f);
    ParticleFrame f;
    f.resize(4000);
    for (std::size_t i = 0; i < f.size(); ++i) {
        f.px[i] = u(rng), f.py[i] = u(rng), f.pz[i] = u(rng);
        f.vx[i] = f.vy[i] = f.vz[i] = 0.f;
        f.id[i] = uint32_t(i);
    }
    auto solver = makeSolver(p, f);
    solver->advanceTo(0.0, 1);  // no substep: sorted, densities for these positions
    const ParticleFrame& q = solver->particles();
    ASSERT_EQ(q.size(), f.size());
    const SphKernels k(h);
    const double m = latticeParticleMass(1000.f, s, h);
    double worst = 0;
    std::size_t pairsNearH = 0;
    for (std::size_t i = 0; i < q.size(); ++i) {
        double rho = 0, self = m * k.poly6(0.f);
        for (std::size_t j = 0; j < q.size(); ++j) {
            const double dx = q.px[i] - q.px[j], dy = q.py[i] - q.py[j], dz = q.pz[i] - q.pz[j];
            const double r2 = dx * dx + dy * dy + dz * dz;
            if (r2 >= double(h) * h) continue;
            rho += m * k.poly6(float(r2));
            pairsNearH += r2 > 0.9 * 0.9 * h * h;
        }
        worst = std::max(worst, std::fabs(q.density[i] - rho) / self);
    }
    std::printf("largest density difference from the sum over all pairs: %.2g of a self term\n", worst);
    EXPECT_LT(worst, 1e-5);
    EXPECT_GT(pairsNearH, 1000u);  // pairs near the reach were there to be missed
}

TEST(Solver, EmptyAndSingleParticleRun) {
    SimParams p = waterIn(box(0, 0, 0, 0.1f, 0.1f, 0.1f), 0.005f);
    auto empty = makeSolver(p, ParticleFrame{});
    FrameStats st = empty->advanceTo(0.1, 2);
    EXPECT_EQ(empty->particles().size(), 0u);
    ParticleFrame one;
    one.resize(1);
    one.px = {0.05f};
    one.py = {0.09f};
    one.pz = {0.05f};
    one.vx = one.vy = one.vz = {0.f};
    one.id = {0};
    auto single = makeSolver(p, one);
    st = single->advanceTo(0.5, 2);
    const ParticleFrame& q = single->particles();
    EXPECT_TRUE(std::isfinite(q.py[0]));
    EXPECT_GE(q.py[0], 0.f);      // fell to the floor and stayed in the box
    EXPECT_LT(q.py[0], 0.005f);
}

TEST(Solver, NonFiniteStateReportsFrameAndSubstep) {
    SimParams p = waterIn(box(0, 0, 0, 0.1f, 0.1f, 0.1f), 0.005f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.05f, 0.05f, 0.05f));
    ParticleFrame f = initial(p);
    f.vx[3] = std::numeric_limits<float>::quiet_NaN();
    auto s = makeSolver(p, f);
    try {
        s->advanceTo(0.04, 7);
        FAIL() << "expected SimulationError";
    } catch (const SimulationError& e) {
        EXPECT_EQ(e.frame(), 7);
        EXPECT_EQ(e.substep(), 0);
        EXPECT_NE(std::string(e.what()).find("non-finite"), std::string::npos);
    }
}

TEST(Solver, MaxSubstepsIsAnErrorNamingTheFrame) {
    SimParams p = waterIn(box(0, 0, 0, 0.1f, 0.1f, 0.1f), 0.005f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.05f, 0.05f, 0.05f));
    p.solver.maxSubsteps = 5;
    auto s = makeSolver(p, initial(p));
    try {
        s->advanceTo(1.0 / 24, 12);
        FAIL() << "expected SimulationError";
    } catch (const SimulationError& e) {
        EXPECT_EQ(e.frame(), 12);
        EXPECT_NE(std::string(e.what()).find("max_substeps"), std::string::npos);
    }
}

TEST(Solver, TimeStepRespectsCflAndViscousLimits) {
    SimParams p = waterIn(box(0, 0, 0, 0.1f, 0.1f, 0.1f), 0.005f, 400.f, 0.f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.05f, 0.05f, 0.05f));
    auto s = makeSolver(p, initial(p));
    FrameStats st = s->advanceTo(0.01, 1);
    const double h = p.kernelRadius();
    EXPECT_LE(st.maxDtSeconds, p.solver.cfl * h / 20.0 * (1 + 1e-9));
    // A very viscous fluid: the viscous limit h^2/(15 nu) * factor engages.
    SimParams v = p;
    v.fluids[0].viscosity = 50.f;  // nu = 0.05 m^2/s
    auto sv = makeSolver(v, initial(v));
    st = sv->advanceTo(0.002, 1);
    const double limit = v.solver.viscousFactor * h * h / (15.0 * 0.05);
    EXPECT_LE(st.maxDtSeconds, limit * (1 + 1e-9));
    EXPECT_LT(limit, p.solver.cfl * h / 20.0);  // it is the binding limit here
}

TEST(Solver, WallCollisionReflectsTheNormalVelocityWithRestitution) {
    // A lone particle (density below rest: no pressure) thrown at the x = 0
    // wall without gravity: after the bounce its normal velocity is -e times
    // the incoming one and the tangential part is kept. Artificial viscosity
    // is off: with it, the particle's wall image (approaching it at twice
    // its normal speed) brakes it before it reaches the wall.
    for (float e : {0.f, 0.5f, 1.f}) {
        SimParams p = waterIn(box(0, 0, 0, 1, 1, 1), 0.01f, 400.f, 0.f);
        p.gravity[1] = 0;
        p.solver.restitution = e;
        p.solver.artificialViscosity = 0;
        ParticleFrame f;
        f.resize(1);
        f.px = {0.05f};
        f.py = {0.5f};
        f.pz = {0.5f};
        f.vx = {-2.f};
        f.vy = {0.3f};
        f.vz = {0.f};
        f.id = {0};
        auto s = makeSolver(p, f);
        s->advanceTo(0.05, 1);
        const ParticleFrame& q = s->particles();
        EXPECT_FLOAT_EQ(q.vx[0], 2.f * e) << "e = " << e;
        EXPECT_FLOAT_EQ(q.vy[0], 0.3f);
        EXPECT_GE(q.px[0], 0.f);
    }
}

TEST(Solver, TwoFluidsOfDifferentDensitySeparateHeavyBelow) {
    // Heavy (1000 kg/m^3) on top of light (500 kg/m^3) in a closed tank:
    // Rayleigh-Taylor overturn; after 1.5 s the heavy fluid is below.
    const float s = 0.004f;
    SimParams p = waterIn(box(0, 0, 0, 0.06f, 0.16f, 0.012f), s, 400.f, 0.05f);
    FluidParams light = p.fluids[0];
    light.name = "light";
    light.restDensity = 500.f;
    p.fluids[0].name = "heavy";
    p.fluids[0].boxSources.push_back(box(0, 0.06f, 0, 0.06f, 0.12f, 0.012f));
    light.boxSources.push_back(box(0, 0, 0, 0.06f, 0.06f, 0.012f));
    p.fluids.push_back(light);
    ParticleFrame init = initial(p);
    ASSERT_EQ(init.fluid.size(), init.size());
    // seed the instability with a small sinusoidal push at the interface
    for (std::size_t i = 0; i < init.size(); ++i) init.vy[i] = 0.05f * std::sin(2 * 3.14159265f * init.px[i] / 0.06f);
    auto solver = makeSolver(p, init);
    EXPECT_NE(solver->particleMass(0), solver->particleMass(1));
    auto meanY = [&](const ParticleFrame& q, int fluid) {
        double sum = 0;
        int n = 0;
        for (std::size_t i = 0; i < q.size(); ++i)
            if (q.fluid[i] == fluid) {
                sum += q.py[i];
                ++n;
            }
        return sum / n;
    };
    EXPECT_GT(meanY(solver->particles(), 0), meanY(solver->particles(), 1));
    solver->advanceTo(1.5, 1);
    const ParticleFrame& q = solver->particles();
    const double heavy = meanY(q, 0), light2 = meanY(q, 1);
    std::printf("two fluids after 1.5 s: mean height heavy %.4f m, light %.4f m\n", heavy, light2);
    EXPECT_LT(heavy, light2 - 0.01);
}

// Overlapping sources are a union (sources.h): two boxes of one fluid on
// the same lattice fill their overlap once, a box of a second fluid over
// them keeps the first fluid's particles there, and a box whose lattice is
// offset leaves no particle within half a spacing of another. Before, the
// overlap got two particles per site (twice the mass, never pushed apart).
TEST(Sources, OverlappingSourcesAreAUnionWithEarlierSourcesFirst) {
    SimParams p;
    p.domain = box(0, 0, 0, 0.1f, 0.1f, 0.02f);
    p.particleSpacing = 0.005f;
    p.fluids.resize(2);
    p.fluids[0].boxSources = {box(0, 0, 0, 0.04f, 0.06f, 0.02f), box(0.02f, 0, 0, 0.06f, 0.06f, 0.02f)};
    // 8 x 12 x 4 each, sharing 4 x 12 x 4 sites
    p.fluids[1].boxSources = {box(0.05f, 0, 0, 0.0825f, 0.06f, 0.02f)};  // 6 layers, offset by s/4 from fluid 0's
    uint32_t id = 0;
    std::vector<SourceOverlap> ov;
    const ParticleFrame f = buildInitialParticles(p, id, &ov);
    ASSERT_EQ(ov.size(), 2u);
    EXPECT_EQ(ov[0].fluid, 0u);
    EXPECT_EQ(ov[0].index, 1);
    EXPECT_EQ(ov[0].dropped, std::size_t(4 * 12 * 4));
    EXPECT_EQ(ov[0].filled, std::size_t(8 * 12 * 4));
    EXPECT_EQ(ov[1].fluid, 1u);
    EXPECT_GT(ov[1].dropped, 0u);
    EXPECT_EQ(f.size(), std::size_t(384 + 192 + 6 * 12 * 4) - ov[1].dropped);
    EXPECT_EQ(id, uint32_t(f.size()));
    for (std::size_t i = 0; i < f.size(); ++i) EXPECT_EQ(f.id[i], uint32_t(i));  // ids 0..N-1 again
    double closest = 1e9;
    for (std::size_t i = 0; i < f.size(); ++i)
        for (std::size_t j = i + 1; j < f.size(); ++j) {
            const double dx = f.px[i] - f.px[j], dy = f.py[i] - f.py[j], dz = f.pz[i] - f.pz[j];
            closest = std::min(closest, std::sqrt(dx * dx + dy * dy + dz * dz));
        }
    EXPECT_GE(closest, 0.5 * p.particleSpacing - 1e-7);
    // fluid 0 kept its sites in the overlap with fluid 1
    std::size_t fluid0 = 0;
    for (uint8_t k : f.fluid) fluid0 += k == 0;
    EXPECT_EQ(fluid0, std::size_t(384 + 192));
    // one source alone: nothing left out, nothing reported
    p.fluids.resize(1);
    p.fluids[0].boxSources.resize(1);
    ov.clear();
    id = 0;
    EXPECT_EQ(buildInitialParticles(p, id, &ov).size(), 384u);
    EXPECT_TRUE(ov.empty());
}
