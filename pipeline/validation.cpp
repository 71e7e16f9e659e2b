#include "validation.h"

#include "analysis.h"
#include "errors.h"
#include "solver.h"
#include "sources.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fmt/format.h>
#include <fstream>
#include <sstream>

namespace sphfx {

SeriesTZ readMartinMoyceCsv(const std::filesystem::path& file) {
    std::ifstream in(file);
    if (!in) throw IoError(fmt::format("{}: cannot open", file.string()));
    SeriesTZ s;
    std::string line;
    std::getline(in, s.name);
    std::getline(in, line);  // header
    while (std::getline(in, line)) {
        if (line.empty()) continue;
        std::stringstream ss(line);
        double T, Z;
        char comma;
        if (!(ss >> T >> comma >> Z)) throw IoError(fmt::format("{}: bad line '{}'", file.string(), line));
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
        r.front.T.push_back(T);
        r.front.Z.push_back(surgeFrontX(solver->particles(), float(s), 0.0, d.depthLayers) / a);
    }
    r.wallSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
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

} // namespace sphfx
