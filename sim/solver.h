/// @file solver.h
/// @brief The interface every fluid solver implements, and its factory.
///
/// A solver owns its particle state and advances it to a requested time in
/// substeps. It holds no global state: several solvers (tests, studies,
/// later one per MPI rank) can live in one process. Methods are registered by
/// name ("wcsph"; an incompressible solver comes next) so the shot chooses.
#pragma once

#include "comm.h"
#include "particles.h"
#include "scene.h"
#include "sim_params.h"

#include <algorithm>
#include <limits>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace sphfx {

/// One pressure solve's iterations over a frame (DFSPH).
struct SolveStats {
    int solves = 0;             ///< substeps that ran it
    long iterations = 0;        ///< summed over the solves
    int maxIterations = 0;
    int unconverged = 0;        ///< solves that stopped at the iteration limit
    double lastError = 0;       ///< final error of the frame's last solve
    double maxError = 0;        ///< largest final error over the frame
    void add(int iters, double err, bool converged) {
        ++solves;
        iterations += iters;
        maxIterations = std::max(maxIterations, iters);
        unconverged += converged ? 0 : 1;
        lastError = err;
        maxError = std::max(maxError, err);
    }
    double meanIterations() const { return solves ? double(iterations) / solves : 0.0; }
};

struct PhaseSeconds {
    double sort = 0, density = 0, forces = 0, integrate = 0;
    /// Several ranks: in the message layer (migration, halo, reductions,
    /// waiting for the slowest rank included); part of the phases above.
    double comm = 0;
    double total() const { return sort + density + forces + integrate; }
};

/// What happened while advancing one frame (for logs and benchmarks).
struct FrameStats {
    int substeps = 0;
    double minDtSeconds = std::numeric_limits<double>::infinity();
    double maxDtSeconds = 0;
    double maxDensityError = 0;   ///< largest rho/rho0 - 1 over the particles at frame end
    double averageCompression = 0;  ///< mean of max(rho/rho0 - 1, 0) over the particles at frame end
    SolveStats densitySolve, divergenceSolve;  ///< DFSPH only (solves = 0 otherwise)
    double maxSpeed = 0;          ///< [m/s] at frame end
    PhaseSeconds phases;
    SceneCounts scene;            ///< emitted / removed / collisions during the frame
    int stretchedSubsteps = 0;    ///< steps longer than the stability limits allow (opt-in policy)
    double maxStretch = 0;        ///< largest dt / (stable dt) among them
    // Several ranks only (empty / zero in one process):
    std::vector<int64_t> rankParticles;  ///< particles per rank at the frame's start (after a rebalance)
    double rankImbalance = 0;     ///< largest rank's particles over the mean, before any rebalance
    bool rebalanced = false;      ///< slab bounds moved at the frame's start
    int slabAxis = 0;
    std::vector<double> slabBounds;  ///< [m] along slabAxis, ranks + 1 (the ends: the grid's, h beyond the domain)
    double gatherSeconds = 0;     ///< collecting the frame on rank 0
    int64_t haloBytes = 0;        ///< sent for halos (particles and updates), all ranks, over the frame
    int64_t migrationBytes = 0;   ///< sent for particles changing rank, all ranks, over the frame
    int64_t migrated = 0;         ///< particles that changed rank
    /// Fold in the advance that followed this one (a pre-roll made of
    /// several): counts and times add up, extremes combine, the end-of-frame
    /// measures and the ranks' layout are `later`'s.
    void append(const FrameStats& later);
};

/// Thrown when the state becomes non-finite or a frame needs more substeps
/// than allowed. Carries where it happened.
class SimulationError : public std::runtime_error {
public:
    SimulationError(const std::string& what, int frame, int substep)
        : std::runtime_error(what), frame_(frame), substep_(substep) {}
    int frame() const { return frame_; }
    int substep() const { return substep_; }

private:
    int frame_, substep_;
};

class FluidSolver {
public:
    virtual ~FluidSolver() = default;
    /// Advance the state to `endSeconds`, labelling the result as `frame`.
    virtual FrameStats advanceTo(double endSeconds, int frame) = 0;
    /// Current particle state; density and pressure are consistent with the
    /// positions (recomputed at the end of every advance).
    virtual const ParticleFrame& particles() const = 0;
    /// Per-fluid particle mass [kg], from the rest density and the lattice.
    virtual float particleMass(int fluid) const = 0;
    /// Bytes of solver state per particle (arrays scaled by particle count).
    virtual double bytesPerParticle() const = 0;
    /// The id the next emitted particle gets (part of the resumable state).
    virtual uint32_t nextId() const = 0;
    /// Called after every substep with the time reached [s] and the number
    /// of substeps of the frame so far (progress within long frames). Runs
    /// on the calling thread between substeps; must not touch the solver.
    using SubstepObserver = std::function<void(double timeSeconds, int substeps)>;
    void setSubstepObserver(SubstepObserver f) { substepObserver_ = std::move(f); }

protected:
    SubstepObserver substepObserver_;
};

/// `nextId` for makeSolver: one past the largest id of the initial particles.
inline constexpr uint32_t kNextIdFromParticles = ~0u;

/// One solver method: its shot name, a line for `sphfx keys` and errors,
/// how to create it, and its state per particle (what `check` and the
/// memory limit count). The registry (solverMethods) is the one list of
/// methods: the shot reader takes its choices from it.
struct SolverMethod {
    std::string name;
    std::string summary;
    std::unique_ptr<FluidSolver> (*create)(const SimParams&, ParticleFrame, uint32_t nextId, Comm* comm);
    /// Bytes of solver state per particle, as bench_solver measures it at
    /// 1M particles (`--method`), rounded up.
    double bytesPerParticle;
    /// solver.cfl when a shot leaves it out.
    double defaultCfl;
    /// The method has an equation of state: fluids[].stiffness is required
    /// and read (the shot reader, `check`'s fluid lines).
    bool usesStiffness;
    /// The method's step for the fluid at rest [s], before the viscous limit
    /// (`check`'s estimate): its own step rule (wcsph.h, dfsph.h).
    double (*restStep)(const SimParams&);
    /// `check`'s solver line: the method's settings.
    std::string (*describe)(const SolverParams&);
};
const std::vector<SolverMethod>& solverMethods();
/// The registered method of that name; std::invalid_argument if none.
const SolverMethod& solverMethod(const std::string& name);
/// Names of the registered methods, comma-separated (messages).
std::string solverMethodNames();

/// Create the solver named in params.solver.method. Throws
/// std::invalid_argument for an unknown method. With a `comm` of several
/// ranks every rank passes the same whole initial frame and the solver
/// splits it (sph_core.h, "Several processes").
std::unique_ptr<FluidSolver> makeSolver(const SimParams& params, ParticleFrame initial,
                                        uint32_t nextId = kNextIdFromParticles, Comm* comm = nullptr);

/// Mass that makes a particle inside a full cubic lattice of the given
/// spacing sum (with poly6) to exactly the rest density.
float latticeParticleMass(float restDensity, float spacing, float kernelRadius);

/// Factor that makes the seed's symmetric pressure force reproduce grad p
/// exactly for a linear pressure field on the rest lattice (wcsph.h).
float latticePressureGradientScale(float spacing, float kernelRadius);

} // namespace sphfx
