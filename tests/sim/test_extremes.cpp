// Stability at the extremes of the parameter space: each run must stay
// finite, inside the box, with bounded speed and density, or be refused.
// Small counts (~600 particles) so the matrix runs in CI.
#include "analysis.h"
#include "box_field.h"
#include "errors.h"
#include "shot.h"
#include "scene.h"
#include "dfsph.h"
#include "solver.h"
#include "sources.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstdio>

using namespace sphfx;

namespace {
/// Particles across the column width: 10 in CI; SPHFX_EXTREMES_ACROSS=40
/// runs the same matrix at 16x the particles by hand.
double across() {
    const char* e = std::getenv("SPHFX_EXTREMES_ACROSS");
    return e ? std::max(4.0, std::atof(e)) : 10.0;
}

struct Outcome {
    bool finite = true;
    double maxSpeed = 0, maxDensityError = 0, frontZ = 0;
    long substeps = 0;
};

// Column a x 2a x 3 layers in a tank 4a long, released at t = 0.
SimParams column(double a, double s, float k, float mu) {
    SimParams p;
    p.particleSpacing = float(s);
    p.domain.max[0] = float(4 * a);
    p.domain.max[1] = float(3 * a);
    p.domain.max[2] = float(3 * s);
    FluidParams f;
    f.stiffness = k;
    f.viscosity = mu;
    Box3 b;
    b.max[0] = float(a);
    b.max[1] = float(2 * a);
    b.max[2] = float(3 * s);
    f.boxSources.push_back(b);
    p.fluids.push_back(f);
    return p;
}

Outcome runFor(const SimParams& p, double seconds, ParticleFrame init) {
    auto solver = makeSolver(p, std::move(init));
    Outcome o;
    const int frames = 10;
    for (int i = 1; i <= frames; ++i) {
        const FrameStats st = solver->advanceTo(seconds * i / frames, i);
        o.substeps += st.substeps;
        o.maxSpeed = std::max(o.maxSpeed, st.maxSpeed);
        o.maxDensityError = std::max(o.maxDensityError, st.maxDensityError);
    }
    const ParticleFrame& q = solver->particles();
    for (std::size_t i = 0; i < q.size(); ++i) {
        const float x[3] = {q.px[i], q.py[i], q.pz[i]};
        for (int a = 0; a < 3; ++a) {
            o.finite = o.finite && std::isfinite(x[a]);
            EXPECT_GE(x[a], p.domain.min[a]);
            EXPECT_LE(x[a], p.domain.max[a]);
        }
    }
    o.frontZ = surgeFrontX(q, p.particleSpacing, 0.0, 3) / (p.domain.max[0] / 4);
    return o;
}
Outcome runFor(const SimParams& p, double seconds) {
    uint32_t id = 0;
    return runFor(p, seconds, buildInitialParticles(p, id));
}

void expectStable(const Outcome& o, double a, const char* what) {
    const double vFall = std::sqrt(2 * 9.81 * 2 * a);  // free fall from the column's top
    std::printf("%-34s substeps %7ld  max speed %6.2f x sqrt(2g 2a)  max rho/rho0-1 %6.3f  Z %5.2f\n", what,
                o.substeps, o.maxSpeed / vFall, o.maxDensityError, o.frontZ);
    EXPECT_TRUE(o.finite) << what;
    EXPECT_LT(o.maxSpeed, 3 * vFall) << what;
    EXPECT_LT(o.maxDensityError, 0.5) << what;
}
} // namespace

TEST(Extremes, StiffnessOverFourOrdersOfMagnitude) {
    const double a = 0.04, s = a / across();
    long prev = 0;
    for (float k : {10.f, 100.f, 1000.f, 10000.f, 100000.f}) {
        const Outcome o = runFor(column(a, s, k, 0.001f), 0.1);
        expectStable(o, a, ("stiffness " + std::to_string(int(k))).c_str());
        EXPECT_GT(o.substeps, prev);  // the time step adapts: stiffer is slower
        prev = o.substeps;
    }
}

TEST(Extremes, ZeroAndHugeViscosity) {
    const double a = 0.04, s = a / across();
    expectStable(runFor(column(a, s, 400.f, 0.f), 0.1), a, "viscosity 0");
    // mu = 100 Pa s (nu = 0.1 m^2/s): the viscous limit sets dt; the fluid
    // barely flows (honey-like), and does not blow up.
    const Outcome o = runFor(column(a, s, 400.f, 100.f), 0.02);
    expectStable(o, a, "viscosity 100 Pa s");
    const double h = 2 * s, dtVisc = 0.5 * h * h / (15 * 0.1);
    EXPECT_GE(o.substeps, long(0.02 / dtVisc));
}

TEST(Extremes, SameShotInMillimetresAndMetresScales) {
    // Froude similarity: with c^2 = k proportional to g L, the front Z(T)
    // is the same at every scale.
    const double aSmall = 0.004, aLarge = 4.0;
    const double kPerA = 400.0 / 0.04;
    const Outcome small = runFor(column(aSmall, aSmall / across(), float(kPerA * aSmall), 0.f), 0.3 * std::sqrt(aSmall / 0.04));
    const Outcome large = runFor(column(aLarge, aLarge / across(), float(kPerA * aLarge), 0.f), 0.3 * std::sqrt(aLarge / 0.04));
    expectStable(small, aSmall, "4 mm column");
    expectStable(large, aLarge, "4 m column");
    EXPECT_NEAR(small.frontZ, large.frontZ, 0.05 * large.frontZ);
    EXPECT_GT(large.frontZ, 1.5);  // it did flow
}

TEST(Extremes, LargestAllowedCflStaysStable) {
    const double a = 0.04, s = a / across();
    SimParams p = column(a, s, 400.f, 0.001f);
    p.solver.cfl = 1.0;  // the shot file refuses more
    expectStable(runFor(p, 0.1), a, "cfl 1.0");
}

TEST(Extremes, OverlappingParticlesStartStable) {
    // The same block twice: density 2 rho0 at t = 0. Built by hand: a shot's
    // overlapping sources are a union (sources.h), so only code can start so.
    const double a = 0.04, s = a / across();
    SimParams p = column(a, s, 400.f, 0.001f);
    uint32_t id = 0;
    ParticleFrame init = buildInitialParticles(p, id);
    const std::size_t n = init.size();
    init.resize(2 * n);
    for (std::size_t i = n; i < 2 * n; ++i) {
        // not exactly coincident (no direction to push apart): offset the copy
        init.px[i] = init.px[i - n] + 0.01f * float(s);
        init.py[i] = init.py[i - n], init.pz[i] = init.pz[i - n];
        init.vx[i] = init.vy[i] = init.vz[i] = 0.f;
        init.id[i] = id++;
    }
    const Outcome o = runFor(p, 0.1, init);
    std::printf("overlapping start: max speed %.2f m/s, finite %d\n", o.maxSpeed, o.finite);
    EXPECT_TRUE(o.finite);
    EXPECT_LT(o.maxSpeed, std::sqrt(400.0) * 2);  // bounded by ~ the sound speed
}

// A column too stiff for its max_substeps: by default the frame fails with
// its number; with the opt-in stretch policy it completes in max_substeps,
// and the stretched steps are counted (the run is then the user's risk).
TEST(Extremes, MaxSubstepsStopsNamingTheFrameUnlessStretchIsChosen) {
    SimParams p = column(0.02, 0.002, 1e4f, 0.001f);  // sound speed 100 m/s: ~2600 substeps per 1/24 s
    p.solver.maxSubsteps = 40;
    auto stopped = [](const SimParams& q) {  // frame 7's error
        uint32_t id = 0;
        auto solver = makeSolver(q, buildInitialParticles(q, id));
        try {
            solver->advanceTo(1.0 / 24, 7);
        } catch (const SimulationError& e) {
            EXPECT_EQ(e.frame(), 7);
            return std::string(e.what());
        }
        ADD_FAILURE() << "expected max_substeps to stop the frame";
        return std::string();
    };
    const std::string w = stopped(p);
    EXPECT_NE(w.find("frame 7: needed more than max_substeps = 40"), std::string::npos) << w;
    EXPECT_NE(w.find("or soften the fluid (stiffness)"), std::string::npos) << w;
    // DFSPH has no stiffness to soften: its advice is the other way out
    SimParams d = column(0.02, 0.002, 0.f, 0.001f);
    d.solver.method = "dfsph";
    d.solver.maxSubsteps = 3;
    const std::string wd = stopped(d);
    EXPECT_NE(wd.find("raise solver.max_substeps or set solver.max_substeps_policy: stretch"), std::string::npos) << wd;
    EXPECT_EQ(wd.find("stiffness"), std::string::npos) << wd;
    SimParams free = p;
    free.solver.maxSubsteps = 100000;
    uint32_t id0 = 0;
    const int needed = makeSolver(free, buildInitialParticles(free, id0))->advanceTo(1.0 / 24, 1).substeps;
    // a cap a fifth below what the limits ask for
    p.solver.maxSubsteps = int(0.8 * needed);
    p.solver.stretchSubsteps = true;
    uint32_t id = 0;
    auto solver = makeSolver(p, buildInitialParticles(p, id));
    const FrameStats st = solver->advanceTo(1.0 / 24, 1);
    std::printf("stretch: %d substeps needed, cap %d: %d substeps, %d stretched, up to %.2f x the stable step, "
                "max speed %.2f m/s\n",
                needed, p.solver.maxSubsteps, st.substeps, st.stretchedSubsteps, st.maxStretch, st.maxSpeed);
    EXPECT_LE(st.substeps, p.solver.maxSubsteps + 2);
    EXPECT_GT(st.stretchedSubsteps, 0);
    EXPECT_GT(st.maxStretch, 1.0);
}

TEST(Extremes, OneParticleAndZeroParticles) {
    SimParams p = column(0.02, 0.002, 400.f, 0.001f);
    ParticleFrame one;
    one.resize(1);
    one.px[0] = 0.04f, one.py[0] = 0.05f, one.pz[0] = 0.003f;
    one.vx[0] = one.vy[0] = one.vz[0] = 0;
    one.id[0] = 0;
    auto solver = makeSolver(p, one);
    solver->advanceTo(0.5, 1);
    const ParticleFrame& q = solver->particles();
    ASSERT_EQ(q.size(), 1u);
    EXPECT_TRUE(std::isfinite(q.py[0]));
    EXPECT_NEAR(q.py[0], 0.f, 1e-6);  // fell 5 cm and rests on the floor (restitution 0)
    EXPECT_LT(q.density[0], 1000.f);   // alone: its own kernel only, no pressure
    auto none = makeSolver(p, ParticleFrame{});
    const FrameStats st = none->advanceTo(0.1, 1);
    EXPECT_EQ(none->particles().size(), 0u);
    EXPECT_EQ(st.maxSpeed, 0.0);
}

// Fluid that starts inside a collider is removed (and counted) before the
// first step, never shot out of it; the rest runs stable.
TEST(Extremes, ParticlesStartingInsideAColliderAreRemoved) {
    const double a = 0.02;
    SimParams p = column(a, 0.002, 400.f, 0.001f);
    Box3 b;  // off the lattice sites
    b.min[0] = 0.004f, b.min[1] = 0.004f, b.min[2] = -1.f;
    b.max[0] = 0.016f, b.max[1] = 0.020f, b.max[2] = 1.f;
    ColliderParams c;
    c.shape = test::BoxField::fromBounds(b);
    p.scene.colliders.push_back(c);
    uint32_t id = 0;
    auto solver = makeSolver(p, buildInitialParticles(p, id));
    const std::size_t all = id, kept = solver->particles().size();
    const Outcome o = runFor(p, 0.1);
    expectStable(o, a, "column overlapping a collider");
    std::printf("  %zu of %zu particles started inside the block and were removed\n", all - kept, all);
    // the lattice sites 0.005..0.015 (6) x 0.005..0.019 (8) x 3 layers
    EXPECT_EQ(all - kept, std::size_t(6 * 8 * 3));
}

// The rows of the matrix that apply to DFSPH (no stiffness: its step
// follows the flow and the pressure's wave speed; one particle and none:
// Dfsph.EmptyAndSingleParticleRun), each held to the same
// rule as WCSPH's: finite, inside the box, speed below 3 x free fall from
// the column's top, rho/rho0 - 1 below 0.5.
namespace {
SimParams dfsph(SimParams p) {
    p.solver.method = "dfsph";
    p.solver.cfl = 0.2;  // dfsph.h's measurements (the shot default is 0.1)
    return p;
}
} // namespace

TEST(Extremes, DfsphLargestAllowedCflStaysStable) {
    const double a = 0.04, s = a / across();
    SimParams p = dfsph(column(a, s, 0.f, 0.001f));
    p.solver.cfl = 1.0;  // the shot file refuses more
    expectStable(runFor(p, 0.1), a, "dfsph cfl 1.0");
}

TEST(Extremes, DfsphZeroAndHugeViscosity) {
    const double a = 0.04, s = a / across();
    expectStable(runFor(dfsph(column(a, s, 0.f, 0.f)), 0.1), a, "dfsph viscosity 0");
    const Outcome o = runFor(dfsph(column(a, s, 0.f, 100.f)), 0.02);
    expectStable(o, a, "dfsph viscosity 100 Pa s");
    const double h = 2 * s, dtVisc = 0.5 * h * h / (15 * 0.1);
    EXPECT_GE(o.substeps, long(0.02 / dtVisc));  // the viscous limit applies to both solvers
}

TEST(Extremes, DfsphSameShotInMillimetresAndMetresScales) {
    // Froude similarity needs every time scale to follow sqrt(L / g):
    // max_dt (seconds) scaled with it too.
    const double aSmall = 0.004, aLarge = 4.0;
    auto run = [&](double a) {
        SimParams p = dfsph(column(a, a / across(), 0.f, 0.f));
        p.solver.maxDt = 0.005 * std::sqrt(a / 0.04);
        return runFor(p, 0.3 * std::sqrt(a / 0.04));
    };
    const Outcome small = run(aSmall), large = run(aLarge);
    expectStable(small, aSmall, "dfsph 4 mm column");
    expectStable(large, aLarge, "dfsph 4 m column");
    EXPECT_NEAR(small.frontZ, large.frontZ, 0.05 * large.frontZ);
    EXPECT_GT(large.frontZ, 1.5);  // it did flow
}

// The key allows h / s in [1, 4]: a wider kernel has more neighbours and a
// less dominant diagonal, and the Jacobi relaxation of 0.5 that converges at
// h = 2 s diverged from about 2.3 s (a resting pool at 2.5 s reached 8.9 m/s
// in its second frame). DFSPH lowers it from the lattice's spectrum
// (dfsph.cpp, latticeJacobiLambda): every ratio collapses the column stably.
TEST(Extremes, DfsphEveryKernelRatioStaysStable) {
    // omega = min(1/2, 1.5 / lambda_max); lambda_max from an independent
    // script of the same lattice sum (cubic spline, 17^3 wave vectors):
    // 2.815 / 4.376 / 7.467 / 17.582 at h = 2 / 2.5 / 3 / 4 s
    EXPECT_EQ(dfsphJacobiOmega(2.0), 0.5);
    EXPECT_NEAR(dfsphJacobiOmega(2.5), 1.5 / 4.376, 1e-3);
    EXPECT_NEAR(dfsphJacobiOmega(3.0), 1.5 / 7.467, 1e-3);
    EXPECT_NEAR(dfsphJacobiOmega(4.0), 1.5 / 17.582, 1e-3);
    const double a = 0.04, s = a / across();
    for (float ratio : {1.5f, 2.5f, 3.f, 4.f}) {
        SimParams p = dfsph(column(a, s, 0.f, 0.001f));
        p.solver.kernelRatio = ratio;
        const std::string what = "dfsph kernel_ratio " + std::to_string(ratio).substr(0, 3);
        expectStable(runFor(p, 0.1), a, what.c_str());
    }
}

// Refused up front by the shot reader (and so by `sphfx check`), with the
// reason: a fluid block larger than the domain, a CFL number above 1, a
// kernel no wider than the spacing.
TEST(Extremes, ImpossibleShotsAreRefusedBeforeRunning) {
    const std::string base = R"(frames: 1-10
output: out
domain: {min: [0, 0, 0], max: [1, 1, 1]}
particle_spacing: 0.05
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0
    stiffness: 400
    sources:
      - box: {min: [0, 0, 0], max: [BOX, 0.5, 1]}
solver: {cfl: CFL}
)";
    auto error = [&](const std::string& box, const std::string& cfl) {
        std::string y = base;
        y.replace(y.find("BOX"), 3, box);
        y.replace(y.find("CFL"), 3, cfl);
        try {
            loadShotFromString(y, "extreme.yaml", "/tmp");
        } catch (const ShotError& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    EXPECT_EQ(error("0.5", "0.4"), "");
    const std::string big = error("3", "0.4");
    EXPECT_NE(big.find("extreme.yaml:11:14: fluids[0].sources[0].box: "), std::string::npos) << big;
    EXPECT_NE(big.find("box reaches outside the domain along x"), std::string::npos) << big;
    const std::string cfl = error("0.5", "5");
    EXPECT_NE(cfl.find("solver.cfl: out of range (got 5, expected in (0, 1])"), std::string::npos) << cfl;
    // h = s: a lattice particle has no neighbour within h (both solvers gave
    // NaN in the first frames, WCSPH at its first substep)
    const std::string kr = error("0.5", "0.4, kernel_ratio: 1");
    EXPECT_NE(kr.find("solver.kernel_ratio: out of range (got 1, expected in [1.5, 4])"), std::string::npos) << kr;
}
