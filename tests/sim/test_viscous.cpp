// Viscosity against an analytic flow: Couette start-up between a fixed and
// a sliding no-slip wall, periodic in x and z (validation.h).
#include "reference_scenes.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace sphfx;

namespace {
SimParams couetteFluid(float spacing, float mu) {
    SimParams p;
    p.particleSpacing = spacing;
    FluidParams f;
    f.restDensity = 1000;
    f.viscosity = mu;
    f.stiffness = 1.0f;  // sound speed 1 m/s = 50 x the wall speed
    p.fluids.push_back(f);
    return p;
}
} // namespace

TEST(Couette, SeriesSolutionStartsAtRestAndEndsLinear) {
    EXPECT_NEAR(couetteExact(0.01, 0.0, 0.02, 1.0, 1e-3), 0.0, 0.01);
    EXPECT_NEAR(couetteExact(0.01, 10.0, 0.02, 1.0, 1e-3), 0.5, 1e-9);
    EXPECT_NEAR(couetteExact(0.02, 0.1, 0.02, 1.0, 1e-3), 1.0, 1e-9);
}

TEST(Couette, StartUpProfileFollowsTheSeriesSolution) {
    CouetteSetup c;
    c.base = couetteFluid(0.001f, 1.0f);  // nu = 1e-3 m^2/s, H^2/nu = 0.4 s
    const CouetteResult r = runCouette(c);
    std::printf("couette: %zu particles, %ld substeps, %.2f s; profile error RMS %.4f U, max %.4f U\n", r.particles,
                r.substeps, r.wallSeconds, r.rmsError, r.maxError);
    for (std::size_t k = 0; k < r.simulated.size(); ++k) {
        std::printf("  t = %.2f H^2/nu:", c.sampleFractions[k]);
        for (std::size_t l = 0; l < r.layerY.size(); l += 4) std::printf(" %.3f/%.3f", r.simulated[k][l], r.exact[k][l]);
        std::printf("\n");
    }
    // the wall drags the fluid: the top layer moves, the bottom barely
    EXPECT_GT(r.simulated.back().back(), 0.8);
    EXPECT_LT(r.simulated.front().front(), 0.05);
    // Sensitivity: early on u ~ U erfc(eta), eta = (H - y)/(2 sqrt(nu t)), so
    // du/d(ln nu) = U eta exp(-eta^2)/sqrt(pi) <= 0.24 U: an effective
    // viscosity 10 % off moves some layer by ~2.3 % of U. The gates sit below that.
    EXPECT_LT(r.rmsError, 0.02);
    EXPECT_LT(r.maxError, 0.02);
}
