// The dam break against Martin & Moyce (1952), n^2 = 2: the surge front
// Z(T) for T <= 3 against all three digitisations, simulated T shifted by
// the gate-opening time (kGateShiftT).
#include "solver.h"
#include "reference_scenes.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

using namespace sphfx;

namespace {
// The experiment's gate takes a moment to clear the column; like several SPH
// studies of this set-up we shift simulated T by +0.175 (README: figures both ways).
constexpr double kGateShiftT = 0.175;
const char* kFiles[] = {"mm1952_n2_2_a1125in_pysph.csv", "mm1952_n2_2_a225in_pysph.csv", "mm1952_n2_2_lethe.csv"};

DamBreakSetup testSetup() {
    DamBreakSetup d;
    d.columnWidth = 0.05;
    d.spacing = 0.05 / 24;  // 24 x 48 particles in the column's cross-section
    d.depthLayers = 4;
    d.base.fluids.resize(1);
    d.base.fluids[0].restDensity = 1000;
    d.base.fluids[0].viscosity = 0.001f;
    // sound speed 10x the largest surge speed ~ 2 sqrt(g 2a)
    d.base.fluids[0].stiffness = float(std::pow(10 * 2 * std::sqrt(9.81 * 2 * 0.05), 2));
    return d;
}
} // namespace

// Tolerance: 5% RMS against each digitisation (the target the project set
// for ~15k particles), here already at 24 particles across the column
// (~4.6k particles). The digitisations differ by a few percent among
// themselves. Unshifted figures are printed too; the README records both
// and finer resolutions.
TEST(DamBreak, SurgeFrontFollowsMartinMoyce) {
    const DamBreakResult r = runDamBreak(testSetup());
    std::printf("dam break: %zu particles, %ld substeps, %.1f s\n", r.particles, r.substeps, r.wallSeconds);
    for (std::size_t i = 0; i < r.front.T.size(); i += 6) std::printf("  T=%.2f Z=%.3f\n", r.front.T[i], r.front.Z[i]);
    for (const char* f : kFiles) {
        const SeriesTZ exp = readMartinMoyceCsv(std::string(SPHFX_VALIDATION_DIR) + "/" + f);
        const FitError raw = compareFront(r.front, exp, 3.0, 0.0);
        const FitError e = compareFront(r.front, exp, 3.0, kGateShiftT);
        std::printf("  vs %s: RMS %.2f%%, max %.2f%% over %d points (unshifted: RMS %.2f%%, max %.2f%%)\n", f,
                    100 * e.rms, 100 * e.max, e.points, 100 * raw.rms, 100 * raw.max);
        RecordProperty(std::string("rms_") + f, std::to_string(e.rms));
        EXPECT_GE(e.points, 4) << f;
        EXPECT_LE(e.rms, 0.05) << f;
    }
    // The front must actually advance: Z(3) well beyond the column.
    EXPECT_GT(r.front.Z.back(), 3.0);
}
