#include "solver.h"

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
        {"wcsph", "weakly compressible SPH (Mueller et al. 2003): p = k (rho - rho0), explicit", &create<WcsphSolver>},
        // "dfsph" (DfsphSolver, dfsph.h) is not registered yet: a resting
        // column does not settle (issue 11; tests/sim/test_dfsph.cpp).
    };
    return methods;
}

std::string solverMethodNames() {
    std::string s;
    for (const auto& m : solverMethods()) s += (s.empty() ? "" : ", ") + m.name;
    return s;
}

std::unique_ptr<FluidSolver> makeSolver(const SimParams& params, ParticleFrame initial, uint32_t nextId, Comm* comm) {
    for (const auto& m : solverMethods())
        if (m.name == params.solver.method) return m.create(params, std::move(initial), nextId, comm);
    throw std::invalid_argument("unknown solver method '" + params.solver.method + "' (expected one of: " +
                                solverMethodNames() + ")");
}

} // namespace sphfx
