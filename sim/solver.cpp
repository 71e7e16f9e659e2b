#include "solver.h"

#include "dfsph.h"
#include "wcsph.h"

namespace sphfx {

namespace {
template <class S>
std::unique_ptr<FluidSolver> create(const SimParams& p, ParticleFrame initial, uint32_t nextId, Comm* comm) {
    return std::make_unique<S>(p, std::move(initial), nextId, comm);
}
} // namespace

const std::vector<SolverMethod>& solverMethods() {
    static const std::vector<SolverMethod> methods = {
        // Sorted arrays, wall images, sparse cells, sort buffers: bench_solver
        // 1000000 --warmup 0 --substeps 5 61.4 bytes; more where walls are a
        // larger share (Solver.EveryMethodsStateFitsWhatTheMemoryCheckCounts,
        // 16k particles: 75.6; the benches 67-81).
        {"wcsph", "weakly compressible SPH (Mueller et al. 2003): p = k (rho - rho0), explicit", &create<WcsphSolver>,
         85},
        // ... --method dfsph (10k, 60k, 1M particles): 408-421 bytes, most of
        // it the recorded neighbours (~40 of 8 bytes each, dfsph.h); the
        // test's 16k-particle dam break 402.
        {"dfsph",
         "divergence-free SPH (Bender & Koschier 2015): pressure solved to max_density_error, steps from the flow "
         "speed",
         &create<DfsphSolver>, 460},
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

} // namespace sphfx
