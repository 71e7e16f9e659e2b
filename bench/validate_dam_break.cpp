// Dam-break accuracy against resolution (not a test: prints the README's
// table). Same set-up as tests/sim/test_dam_break.cpp: a = 5 cm, 4 layers
// deep, T <= 3, simulated T shifted by +0.175 (gate opening).
//   validate_dam_break [particles-across-a ...]   (default 16 24 32 48)
#include "reference_scenes.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

using namespace sphfx;

int main(int argc, char** argv) {
    std::vector<int> across;
    for (int i = 1; i < argc; ++i) across.push_back(std::atoi(argv[i]));
    if (across.empty()) across = {16, 24, 32, 48};
    const char* files[] = {"mm1952_n2_2_a1125in_pysph.csv", "mm1952_n2_2_a225in_pysph.csv", "mm1952_n2_2_lethe.csv"};
    std::printf("across particles substeps wall_s | RMS/max %% (shifted) per digitisation | unshifted RMS %%\n");
    for (int n : across) {
        DamBreakSetup d;
        d.columnWidth = 0.05;
        d.spacing = 0.05 / n;
        d.depthLayers = 4;
        d.base.fluids.resize(1);
        d.base.fluids[0].restDensity = 1000;
        d.base.fluids[0].viscosity = 0.001f;
        d.base.fluids[0].stiffness = float(std::pow(10 * 2 * std::sqrt(9.81 * 2 * 0.05), 2));
        const DamBreakResult r = runDamBreak(d);
        std::printf("%6d %9zu %8ld %6.1f |", n, r.particles, r.substeps, r.wallSeconds);
        double raw[3];
        int k = 0;
        for (const char* f : files) {
            const SeriesTZ e = readMartinMoyceCsv(std::string(SPHFX_VALIDATION_DIR) + "/" + f);
            const FitError s = compareFront(r.front, e, 3.0, 0.175), u = compareFront(r.front, e, 3.0, 0.0);
            std::printf(" %.2f/%.2f", 100 * s.rms, 100 * s.max);
            raw[k++] = 100 * u.rms;
        }
        std::printf(" | %.2f %.2f %.2f\n", raw[0], raw[1], raw[2]);
        std::fflush(stdout);
    }
}
