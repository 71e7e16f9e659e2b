// Stability at the extremes of the parameter space: each run must stay
// finite, inside the box, with bounded speed and density, or be refused.
// Small counts (~600 particles) so the matrix runs in CI.
#include "analysis.h"
#include "solver.h"
#include "sources.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

using namespace sphfx;

namespace {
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
    const double a = 0.04, s = a / 10;
    long prev = 0;
    for (float k : {10.f, 100.f, 1000.f, 10000.f, 100000.f}) {
        const Outcome o = runFor(column(a, s, k, 0.001f), 0.1);
        expectStable(o, a, ("stiffness " + std::to_string(int(k))).c_str());
        EXPECT_GT(o.substeps, prev);  // the time step adapts: stiffer is slower
        prev = o.substeps;
    }
}

TEST(Extremes, ZeroAndHugeViscosity) {
    const double a = 0.04, s = a / 10;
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
    const Outcome small = runFor(column(aSmall, aSmall / 10, float(kPerA * aSmall), 0.f), 0.3 * std::sqrt(aSmall / 0.04));
    const Outcome large = runFor(column(aLarge, aLarge / 10, float(kPerA * aLarge), 0.f), 0.3 * std::sqrt(aLarge / 0.04));
    expectStable(small, aSmall, "4 mm column");
    expectStable(large, aLarge, "4 m column");
    EXPECT_NEAR(small.frontZ, large.frontZ, 0.05 * large.frontZ);
    EXPECT_GT(large.frontZ, 1.5);  // it did flow
}

TEST(Extremes, LargestAllowedCflStaysStable) {
    const double a = 0.04, s = a / 10;
    SimParams p = column(a, s, 400.f, 0.001f);
    p.solver.cfl = 1.0;  // the shot file refuses more
    expectStable(runFor(p, 0.1), a, "cfl 1.0");
}

TEST(Extremes, OverlappingParticlesStartStable) {
    // The same block filled twice: density 2 rho0 at t = 0.
    const double a = 0.04, s = a / 10;
    SimParams p = column(a, s, 400.f, 0.001f);
    p.fluids[0].boxSources.push_back(p.fluids[0].boxSources[0]);
    uint32_t id = 0;
    ParticleFrame init = buildInitialParticles(p, id);
    // not exactly coincident (no direction to push apart): offset the copy
    for (std::size_t i = init.size() / 2; i < init.size(); ++i) init.px[i] += 0.01f * float(s);
    const Outcome o = runFor(p, 0.1, init);
    std::printf("overlapping start: max speed %.2f m/s, finite %d\n", o.maxSpeed, o.finite);
    EXPECT_TRUE(o.finite);
    EXPECT_LT(o.maxSpeed, std::sqrt(400.0) * 2);  // bounded by ~ the sound speed
}
