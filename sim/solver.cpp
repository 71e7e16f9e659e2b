#include "solver.h"

#include "dfsph.h"
#include "wcsph.h"

#include <fmt/format.h>

#include <utility>

namespace sphfx {

namespace {
template <class S>
std::unique_ptr<FluidSolver> create(const SimParams& p, ParticleFrame initial, uint32_t nextId, Comm* comm) {
    return std::make_unique<S>(p, std::move(initial), nextId, comm);
}

std::string wcsphDescribe(const SolverParams& sp) {
    return fmt::format("wcsph: cfl {:g}, artificial viscosity {:g}, negative pressure {}", sp.cfl,
                       sp.artificialViscosity, sp.negativePressure == NegativePressure::Clamp ? "clamped" : "allowed");
}

std::string dfsphDescribe(const SolverParams& sp) {
    return fmt::format("dfsph: density solve to {:g} % average compression ({}-{} iterations), divergence to {:g} % "
                       "per step ({}-{}), Jacobi relaxation {:.3g}, steps <= {:g} s, xsph {:g}",
                       100 * sp.maxDensityError, sp.minDensityIterations, sp.maxDensityIterations,
                       100 * sp.maxDivergenceError, sp.minDivergenceIterations, sp.maxDivergenceIterations,
                       dfsphJacobiOmega(sp.kernelRatio), sp.maxDt, sp.xsph);
}
} // namespace

const std::vector<SolverMethod>& solverMethods() {
    static const std::vector<SolverMethod> methods = {
        // Sorted arrays, wall images, sparse cells, sort buffers: bench_solver
        // 1000000 --warmup 0 --substeps 5 61.4 bytes; more where walls are a
        // larger share (Solver.EveryMethodsStateFitsWhatTheMemoryCheckCounts,
        // 16k particles: 75.6; the benches 67-81).
        {"wcsph", "weakly compressible SPH (Mueller et al. 2003): p = k (rho - rho0), explicit", &create<WcsphSolver>,
         85, 0.4, true, &WcsphSolver::restStep, &wcsphDescribe},
        // ... --method dfsph (10k, 60k, 1M particles): 519-547 bytes, most of
        // it the recorded neighbours (~40 of 12 bytes each: who, dW/dr / r
        // and the distance, dfsph.h); the test's 16k-particle dam break 505
        // (408-421 and 402 with 8-byte entries, counted as 460).
        {"dfsph",
         "divergence-free SPH (Bender & Koschier 2015): pressure solved to max_density_error, steps from the flow "
         "speed",
         // cfl 0.1, measured against 0.2 in configs/studies/solvers_*.yaml
         // (docs/solver.md): its largest compression 1.4-5.7x lower in all 8 pairs.
         &create<DfsphSolver>, 600, 0.1, false, &DfsphSolver::restStep, &dfsphDescribe},
    };
    return methods;
}

std::string solverMethodNames() {
    std::string s;
    for (const auto& m : solverMethods()) s += (s.empty() ? "" : ", ") + m.name;
    return s;
}

const SolverMethod& solverMethod(const std::string& name) {
    for (const auto& m : solverMethods())
        if (m.name == name) return m;
    throw std::invalid_argument("unknown solver method '" + name + "' (expected one of: " + solverMethodNames() + ")");
}

std::unique_ptr<FluidSolver> makeSolver(const SimParams& params, ParticleFrame initial, uint32_t nextId, Comm* comm) {
    return solverMethod(params.solver.method).create(params, std::move(initial), nextId, comm);
}

void FrameStats::append(const FrameStats& later) {
    if (later.substeps) {
        minDtSeconds = substeps ? std::min(minDtSeconds, later.minDtSeconds) : later.minDtSeconds;
        maxDtSeconds = std::max(maxDtSeconds, later.maxDtSeconds);
    }
    substeps += later.substeps;
    maxDensityError = later.maxDensityError;
    averageCompression = later.averageCompression;
    maxSpeed = later.maxSpeed;
    for (auto [mine, theirs] : {std::pair{&densitySolve, &later.densitySolve},
                                std::pair{&divergenceSolve, &later.divergenceSolve}}) {
        if (!theirs->solves) continue;
        mine->solves += theirs->solves;
        mine->iterations += theirs->iterations;
        mine->maxIterations = std::max(mine->maxIterations, theirs->maxIterations);
        mine->unconverged += theirs->unconverged;
        mine->lastError = theirs->lastError;
        mine->maxError = std::max(mine->maxError, theirs->maxError);
    }
    phases.sort += later.phases.sort;
    phases.density += later.phases.density;
    phases.forces += later.phases.forces;
    phases.integrate += later.phases.integrate;
    phases.comm += later.phases.comm;
    scene.emitted += later.scene.emitted;
    scene.removedOutside += later.scene.removedOutside;
    scene.removedExpired += later.scene.removedExpired;
    scene.removedInCollider += later.scene.removedInCollider;
    scene.collisions += later.scene.collisions;
    stretchedSubsteps += later.stretchedSubsteps;
    maxStretch = std::max(maxStretch, later.maxStretch);
    rankParticles = later.rankParticles;
    rankImbalance = std::max(rankImbalance, later.rankImbalance);
    rebalanced = rebalanced || later.rebalanced;
    slabAxis = later.slabAxis;
    slabBounds = later.slabBounds;
    gatherSeconds += later.gatherSeconds;
    haloBytes += later.haloBytes;
    migrationBytes += later.migrationBytes;
    migrated += later.migrated;
}

} // namespace sphfx
