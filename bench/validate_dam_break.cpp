// Dam-break accuracy against resolution (not a test: prints the README's
// table). Same set-up as tests/sim/test_dam_break.cpp: a = 5 cm, 4 layers
// deep, T <= 3, simulated T shifted by +0.175 (gate opening).
//   validate_dam_break [--method wcsph|dfsph] [--cfl C] [--mu PA_S] [--k-scale F]
//                      [--alpha A] [--xsph E] [--no-slip floor|walls] [particles-across-a ...]
//   (default wcsph at its shot cfl, mu 0.001, the test's stiffness (x F),
//   the solver's artificial viscosity and XSPH; 16 24 32 48 across)
#include "reference_scenes.h"
#include "solver.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

using namespace sphfx;

int main(int argc, char** argv) {
    std::vector<int> across;
    std::string method = "wcsph";
    double cfl = 0;  // 0: the method's default
    double mu = 0.001, kScale = 1;
    const SolverParams defaults;
    double alpha = defaults.artificialViscosity, xsph = defaults.xsph;
    std::string noSlip = "none";  // floor: y-; walls: every face but the top
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        const bool value = i + 1 < argc;
        if (a == "--method" && value) method = argv[++i];
        else if (a == "--cfl" && value) cfl = std::atof(argv[++i]);
        else if (a == "--mu" && value) mu = std::atof(argv[++i]);
        else if (a == "--k-scale" && value) kScale = std::atof(argv[++i]);
        else if (a == "--alpha" && value) alpha = std::atof(argv[++i]);
        else if (a == "--xsph" && value) xsph = std::atof(argv[++i]);
        else if (a == "--no-slip" && value) noSlip = argv[++i];
        else if (std::atoi(a.c_str()) > 0) across.push_back(std::atoi(a.c_str()));
        else {
            std::fprintf(stderr, "usage: validate_dam_break [--method wcsph|dfsph] [--cfl C] [--mu PA_S] [--k-scale F] "
                                 "[--alpha A] [--xsph E] [--no-slip floor|walls] [particles-across-a ...]\n");
            return 2;
        }
    }
    if (noSlip != "none" && noSlip != "floor" && noSlip != "walls") {
        std::fprintf(stderr, "validate_dam_break: --no-slip takes floor or walls (got %s)\n", noSlip.c_str());
        return 2;
    }
    if (!(mu >= 0) || !(kScale > 0) || !(alpha >= 0) || !(xsph >= 0)) {
        std::fprintf(stderr, "validate_dam_break: --mu, --alpha and --xsph must be >= 0, --k-scale > 0\n");
        return 2;
    }
    double defaultCfl = 0;
    try {
        defaultCfl = solverMethod(method).defaultCfl;
    } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "validate_dam_break: %s\n", e.what());
        return 2;
    }
    if (!(cfl >= 0 && cfl <= 1)) {
        std::fprintf(stderr, "validate_dam_break: --cfl outside (0, 1]\n");
        return 2;
    }
    std::printf("%s, cfl %g, mu %g Pa s, stiffness x %g, artificial viscosity %g, xsph %g, no slip: %s\n",
                method.c_str(), cfl > 0 ? cfl : defaultCfl, mu, kScale, alpha, xsph, noSlip.c_str());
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
        d.base.fluids[0].viscosity = float(mu);
        d.base.fluids[0].stiffness = float(kScale * std::pow(10 * 2 * std::sqrt(9.81 * 2 * 0.05), 2));
        d.base.solver.method = method;
        d.base.solver.cfl = cfl > 0 ? cfl : defaultCfl;
        d.base.solver.artificialViscosity = alpha;
        d.base.solver.xsph = xsph;
        // bit 2a: the min face of axis a, 2a+1 the max; y+ (the top) stays free
        if (noSlip == "floor") d.base.scene.noSlipFaces = 1 << 2;
        if (noSlip == "walls") d.base.scene.noSlipFaces = 0b110111;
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
