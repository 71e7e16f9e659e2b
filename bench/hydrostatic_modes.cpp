// The hydrostatic column of Solver.HydrostaticColumnSettles, watched: the
// lower half's mean pressure against rho0 g d, the centre of mass and the
// mean density every 0.05 s, then the test's measure (worst lower-half layer
// of the time-averaged pressure) for averaging windows of 0.4 to 3 s at the
// old (0.02 s) and the current (0.01 s) sampling. The figures in the
// README's Validation row for the hydrostatic test come from this.
//   build/bench/hydrostatic_modes [settle_seconds=0.5]
#include "solver.h"
#include "sources.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>

using namespace sphfx;

namespace {
constexpr float kSpacing = 0.004f, kDepth = 0.12f;
constexpr double kG = 9.81, kRho0 = 1000;

std::unique_ptr<FluidSolver> column() {
    SimParams p;
    p.domain.min[0] = p.domain.min[1] = p.domain.min[2] = 0.f;
    p.domain.max[0] = 0.06f, p.domain.max[1] = 0.2f, p.domain.max[2] = 0.024f;
    p.particleSpacing = kSpacing;
    FluidParams f;
    f.restDensity = float(kRho0);
    f.viscosity = 0.5f;
    f.stiffness = 400.f;
    Box3 b = p.domain;
    b.max[1] = kDepth;
    f.boxSources.push_back(b);
    p.fluids.push_back(f);
    uint32_t id = 0;
    ParticleFrame init = buildInitialParticles(p, id);
    return makeSolver(p, std::move(init), id);
}

double surfaceOf(const ParticleFrame& q) {
    double top = 0;
    for (std::size_t i = 0; i < q.size(); ++i) top = std::max(top, double(q.py[i]));
    return top + 0.5 * kSpacing;
}

/// Worst lower-half layer error of the averaged pressure (the test's measure).
double worstLayer(std::unique_ptr<FluidSolver> s, double settle, double window, double every) {
    s->advanceTo(settle, 1);
    std::map<int, double> pSum, dSum;
    std::map<int, int> count;
    const int snaps = int(std::lround(window / every));
    double t = settle, H = 0;
    for (int k = 0; k < snaps; ++k) {
        t += every;
        s->advanceTo(t, 1);
        const ParticleFrame& q = s->particles();
        const double top = surfaceOf(q);
        H += top / snaps;
        for (std::size_t i = 0; i < q.size(); ++i) {
            const int L = int(q.py[i] / kSpacing);
            pSum[L] += q.pressure[i];
            dSum[L] += top - q.py[i];
            ++count[L];
        }
    }
    double worst = 0;
    for (auto& [L, n] : count) {
        const double p = pSum[L] / n, d = dSum[L] / n;
        if (d < 0.5 * H) continue;
        worst = std::max(worst, std::fabs(p - kRho0 * kG * d) / (kRho0 * kG * d));
    }
    return worst;
}
} // namespace

int main(int argc, char** argv) {
    const double settle = argc > 1 ? std::atof(argv[1]) : 0.5;
    auto s = column();
    std::printf("t [s]  lower-half p / (rho0 g d)  centre of mass y [m]  mean density [kg/m^3]  rms speed [m/s]\n");
    for (int k = 1; k <= 30; ++k) {
        s->advanceTo(0.05 * k, 1);
        const ParticleFrame& q = s->particles();
        const double H = surfaceOf(q);
        double sp = 0, sd = 0, ycm = 0, rho = 0, v2 = 0;
        for (std::size_t i = 0; i < q.size(); ++i) {
            ycm += q.py[i];
            rho += q.density[i];
            v2 += q.vx[i] * q.vx[i] + q.vy[i] * q.vy[i] + q.vz[i] * q.vz[i];
            const double d = H - q.py[i];
            if (d < 0.5 * H) continue;
            sp += q.pressure[i];
            sd += kRho0 * kG * d;
        }
        const double n = double(q.size());
        std::printf("%.2f   %.3f                      %.6f              %.2f                 %.4f\n", 0.05 * k,
                    sp / sd, ycm / n, rho / n, std::sqrt(v2 / n));
    }
    std::printf("\nworst lower-half layer of the averaged pressure, after %.2f s of settling:\n", settle);
    for (double every : {0.02, 0.01})
        for (double window : {0.4, 1.2, 2.0})
            std::printf("  every %.2f s over %.1f s: %.2f %%\n", every, window,
                        100 * worstLayer(column(), settle, window, every));
}
