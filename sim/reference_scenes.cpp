#include "reference_scenes.h"

#include "analysis.h"
#include "solver.h"
#include "sources.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fmt/format.h>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

namespace sphfx {

SimParams poolScene(const float size[3], float depth, float spacing) {
    SimParams p;
    for (int a = 0; a < 3; ++a) p.domain.max[a] = size[a];
    p.particleSpacing = spacing;
    FluidParams f;
    Box3 pool = p.domain;
    pool.max[1] = depth;
    f.boxSources.push_back(pool);
    p.fluids.push_back(f);
    return p;
}

SeriesTZ readMartinMoyceCsv(const std::filesystem::path& file) {
    std::ifstream in(file);
    if (!in) throw std::runtime_error(fmt::format("{}: cannot open", file.string()));
    SeriesTZ s;
    std::string line;
    std::getline(in, s.name);
    std::getline(in, line);  // header
    while (std::getline(in, line)) {
        if (line.empty()) continue;
        std::stringstream ss(line);
        double T, Z;
        char comma;
        if (!(ss >> T >> comma >> Z)) throw std::runtime_error(fmt::format("{}: bad line '{}'", file.string(), line));
        s.T.push_back(T);
        s.Z.push_back(Z);
    }
    return s;
}

DamBreakResult runDamBreak(const DamBreakSetup& d) {
    SimParams p = d.base;
    const double a = d.columnWidth, s = d.spacing;
    p.particleSpacing = float(s);
    const double depth = d.depthLayers * s;
    p.domain.min[0] = p.domain.min[1] = p.domain.min[2] = 0.f;
    p.domain.max[0] = float(d.tankLength * a);
    p.domain.max[1] = float(3 * a);
    p.domain.max[2] = float(depth);
    if (p.fluids.empty()) p.fluids.push_back(FluidParams{});
    p.fluids.resize(1);
    Box3 col;
    col.min[0] = col.min[1] = col.min[2] = 0.f;
    col.max[0] = float(a);
    col.max[1] = float(2 * a);
    col.max[2] = float(depth);
    p.fluids[0].boxSources = {col};
    uint32_t id = 0;
    auto solver = makeSolver(p, buildInitialParticles(p, id));
    const double g = std::sqrt(double(p.gravity[0]) * p.gravity[0] + double(p.gravity[1]) * p.gravity[1] +
                               double(p.gravity[2]) * p.gravity[2]);
    const double tScale = std::sqrt(2 * g / a);  // T = t * tScale
    DamBreakResult r;
    r.particles = solver->particles().size();
    r.front.name = fmt::format("sim a={} s={}", a, s);
    const auto t0 = std::chrono::steady_clock::now();
    for (double T = 0; T <= d.maxT + 1e-9; T += d.sampleT) {
        const FrameStats st = solver->advanceTo(T / tScale, 0);
        r.substeps += st.substeps;
        r.averageCompression += st.averageCompression;
        r.largestCompression = std::max(r.largestCompression, st.maxDensityError);
        r.simulatedSeconds = T / tScale;
        r.front.T.push_back(T);
        r.front.Z.push_back(surgeFrontX(solver->particles(), float(s), 0.0, d.depthLayers) / a);
    }
    r.wallSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!r.front.T.empty()) r.averageCompression /= double(r.front.T.size());
    return r;
}

FitError compareFront(const SeriesTZ& sim, const SeriesTZ& exp, double maxT, double shiftT) {
    FitError e;
    double sum = 0;
    for (std::size_t k = 0; k < exp.T.size(); ++k) {
        const double T = exp.T[k];
        if (!(T > 0) || T > maxT) continue;
        // interpolate sim at T - shift
        const double Ts = T - shiftT;
        std::size_t i = 1;
        while (i + 1 < sim.T.size() && sim.T[i] < Ts) ++i;
        if (sim.T.size() < 2) break;
        const double f = std::clamp((Ts - sim.T[i - 1]) / (sim.T[i] - sim.T[i - 1]), 0.0, 1.0);
        const double Z = sim.Z[i - 1] + f * (sim.Z[i] - sim.Z[i - 1]);
        const double rel = (Z - exp.Z[k]) / exp.Z[k];
        sum += rel * rel;
        e.max = std::max(e.max, std::fabs(rel));
        ++e.points;
    }
    e.rms = e.points ? std::sqrt(sum / e.points) : 0;
    return e;
}

namespace {
double g3(const float g[3]) { return std::sqrt(double(g[0]) * g[0] + double(g[1]) * g[1] + double(g[2]) * g[2]); }
} // namespace

HydrostaticResult runHydrostatic(const HydrostaticSetup& d) {
    SimParams p = d.base;
    const double s = p.particleSpacing;
    if (p.fluids.empty()) p.fluids.push_back(FluidParams{});
    p.fluids.resize(1);
    p.fluids[0].viscosity = std::max(p.fluids[0].viscosity, float(d.minViscosity));
    p.fluids[0].fills.clear();
    p.scene = {};
    const double thick = 6 * s;
    p.domain.min[0] = p.domain.min[1] = p.domain.min[2] = 0.f;
    p.domain.max[0] = float(d.width);
    p.domain.max[1] = float(d.depth * 1.6);
    p.domain.max[2] = float(thick);
    Box3 col = p.domain;
    col.max[1] = float(d.depth);
    p.fluids[0].boxSources = {col};
    if (d.tank) {
        ColliderParams c;
        c.name = "tank";
        c.shape = d.tank(p.domain);
        p.scene.colliders.push_back(c);
        for (int a = 0; a < 3; ++a) p.domain.min[a] -= float(8 * s), p.domain.max[a] += float(8 * s);
    }
    uint32_t id = 0;
    auto solver = makeSolver(p, buildInitialParticles(p, id));
    const double rho0 = p.fluids[0].restDensity, g = g3(p.gravity);
    HydrostaticResult r;
    r.particles = solver->particles().size();
    const auto t0 = std::chrono::steady_clock::now();
    double t = d.settleSeconds;
    r.substeps += solver->advanceTo(t, 0).substeps;
    std::map<int, double> pSum, dSum;
    std::map<int, int> count;
    std::vector<uint32_t> order;
    // the column's cross-section: the domain box's, or the tank cavity's
    const double area = double(d.width) * thick;
    const double weightPerParticle = g * solver->particleMass(0) / area;  // [Pa]
    const int snaps = std::max(1, int(std::lround(d.averageSeconds / d.sampleSeconds)));
    long averagedSubsteps = 0, collisions = 0;
    for (int k = 0; k < snaps; ++k) {
        t += d.sampleSeconds;
        const FrameStats st = solver->advanceTo(t, 0);
        r.substeps += st.substeps;
        averagedSubsteps += st.substeps;
        collisions += long(st.scene.collisions);
        r.averageCompression += st.averageCompression / snaps;
        r.largestCompression = std::max(r.largestCompression, st.maxDensityError);
        r.finalMaxSpeed = st.maxSpeed;
        r.unconvergedSolves += st.densitySolve.unconverged + st.divergenceSolve.unconverged;
        const ParticleFrame& q = solver->particles();
        double top = 0, err = 0;
        for (std::size_t i = 0; i < q.size(); ++i) {
            err += std::fabs(q.density[i] / rho0 - 1.0);
            top = std::max(top, double(q.py[i]));
        }
        // the max over the interior: within h of the free surface the
        // kernel is cut off and the density is low by construction
        const double h = p.kernelRadius();
        for (std::size_t i = 0; i < q.size(); ++i)
            if (top - q.py[i] > h) r.maxDensityError = std::max(r.maxDensityError, std::fabs(q.density[i] / rho0 - 1.0));
        r.meanDensityError += q.size() ? err / double(q.size()) / snaps : 0.0;
        // The hydrostatic pressure at a particle is the weight above it per
        // unit area, g m (particles higher up) / A, and rho0 g d its depth
        // equivalent: independent of how the lattice packs after it
        // rearranges and of single particles at the free surface (measured
        // from the highest particle, the depth moved by a millimetre as one
        // rose: docs/solver.md). Particles at one height are ranked by
        // index: on average half a layer lies above its own members.
        order.resize(q.size());
        for (std::size_t i = 0; i < q.size(); ++i) order[i] = uint32_t(i);
        std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) {
            return q.py[a] > q.py[b] || (q.py[a] == q.py[b] && a < b);
        });
        for (std::size_t k = 0; k < order.size(); ++k) {
            const uint32_t i = order[k];
            const int L = int(q.py[i] / s);
            pSum[L] += q.pressure[i];
            dSum[L] += double(k) * weightPerParticle / (rho0 * g);
            ++count[L];
        }
    }
    r.wallSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    r.collisionsPerSubstep = averagedSubsteps ? double(collisions) / double(averagedSubsteps) : 0.0;
    // Lower half of the column (near the free surface the kernel is cut
    // off and the clamp lowers p: see README).
    double sum2 = 0;
    int layers = 0;
    for (auto& [L, n] : count) {
        const double pMean = pSum[L] / n, dMean = dSum[L] / n;
        if (dMean < 0.5 * d.depth) continue;
        const double rel = (pMean - rho0 * g * dMean) / (rho0 * g * dMean);
        sum2 += rel * rel;
        r.pressureMaxError = std::max(r.pressureMaxError, std::fabs(rel));
        r.layerPressureErrors.emplace_back(L * s, rel);
        ++layers;
    }
    r.pressureLayers = layers;
    r.pressureRmsError = layers ? std::sqrt(sum2 / layers) : 0.0;
    return r;
}

double couetteExact(double y, double t, double H, double U, double nu) {
    double u = U * y / H;
    const double pi = 3.14159265358979323846;
    for (int n = 1; n <= 400; ++n) {
        const double decay = std::exp(-n * n * pi * pi * nu * t / (H * H));
        if (decay < 1e-16) break;
        u += 2 * U * ((n % 2) ? -1.0 : 1.0) / (n * pi) * std::sin(n * pi * y / H) * decay;
    }
    return u;
}

CouetteResult runCouette(const CouetteSetup& d) {
    SimParams p = d.base;
    const double s = p.particleSpacing, H = d.gap, U = d.wallSpeed;
    if (p.fluids.empty()) p.fluids.push_back(FluidParams{});
    p.fluids.resize(1);
    p.fluids[0].fills.clear();
    const double nu = p.fluids[0].viscosity / p.fluids[0].restDensity;
    if (!(nu > 0)) throw std::invalid_argument("Couette flow needs a viscosity > 0");
    p.gravity[0] = p.gravity[1] = p.gravity[2] = 0.f;
    p.scene = {};
    // periodic in x and z over at least 2 h + a spacing
    const double L = std::max(4.0 * p.kernelRadius(), 10 * s);
    const int nL = int(std::ceil(L / s));
    p.domain.min[0] = p.domain.min[1] = p.domain.min[2] = 0.f;
    p.domain.max[0] = p.domain.max[2] = float(nL * s);
    p.domain.max[1] = float(H);
    p.scene.periodicAxes = 0b101;
    p.scene.noSlipFaces = (1 << 2) | (1 << 3);
    p.scene.wallVelocity[3] = {float(U), 0.f, 0.f};
    p.fluids[0].boxSources = {p.domain};
    uint32_t id = 0;
    auto solver = makeSolver(p, buildInitialParticles(p, id));
    CouetteResult r;
    r.particles = solver->particles().size();
    const int layers = latticeCount(H, s);
    for (int k = 0; k < layers; ++k) r.layerY.push_back((k + 0.5) * H / layers);
    const double tau = H * H / nu;
    const auto t0 = std::chrono::steady_clock::now();
    double sum2 = 0;
    int n = 0;
    for (double f : d.sampleFractions) {
        r.substeps += solver->advanceTo(f * tau, 0).substeps;
        const ParticleFrame& q = solver->particles();
        std::vector<double> u(layers, 0.0), yMean(layers, 0.0);
        std::vector<int> c(layers, 0);
        for (std::size_t i = 0; i < q.size(); ++i) {
            const int k = std::clamp(int(q.py[i] / H * layers), 0, layers - 1);
            u[k] += q.vx[i];
            yMean[k] += q.py[i];
            ++c[k];
        }
        std::vector<double> sim(layers), ex(layers);
        for (int k = 0; k < layers; ++k) {
            if (!c[k]) continue;
            sim[k] = u[k] / c[k] / U;
            ex[k] = couetteExact(yMean[k] / c[k], f * tau, H, U, nu) / U;
            const double e = sim[k] - ex[k];
            sum2 += e * e;
            r.maxError = std::max(r.maxError, std::fabs(e));
            ++n;
        }
        r.simulated.push_back(sim);
        r.exact.push_back(ex);
    }
    r.wallSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    r.rmsError = n ? std::sqrt(sum2 / n) : 0.0;
    return r;
}

} // namespace sphfx
