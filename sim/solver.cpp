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
        {"wcsph", "weakly compressible SPH (Mueller et al. 2003): p = k (rho - rho0), explicit", &create<WcsphSolver>},
        {"dfsph",
         "divergence-free SPH (Bender & Koschier 2015): pressure solved to max_density_error, steps from the flow "
         "speed",
         &create<DfsphSolver>},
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
