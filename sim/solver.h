/// @file solver.h
/// @brief The interface every fluid solver implements, and its factory.
///
/// A solver owns its particle state and advances it to a requested time in
/// substeps. It holds no global state: several solvers (tests, studies,
/// later one per MPI rank) can live in one process. Methods are registered by
/// name ("wcsph"; an incompressible solver comes next) so the shot chooses.
#pragma once

#include "particles.h"
#include "scene.h"
#include "sim_params.h"

#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

namespace sphfx {

struct PhaseSeconds {
    double sort = 0, density = 0, forces = 0, integrate = 0;
    double total() const { return sort + density + forces + integrate; }
};

/// What happened while advancing one frame (for logs and benchmarks).
struct FrameStats {
    int substeps = 0;
    double minDtSeconds = std::numeric_limits<double>::infinity();
    double maxDtSeconds = 0;
    double maxDensityError = 0;   ///< max over particles of rho/rho0 - 1 at frame end
    double meanDensityError = 0;  ///< mean of |rho/rho0 - 1| at frame end
    double maxSpeed = 0;          ///< [m/s] at frame end
    PhaseSeconds phases;
    SceneCounts scene;            ///< emitted / removed / collisions during the frame
    int stretchedSubsteps = 0;    ///< steps longer than the stability limits allow (opt-in policy)
    double maxStretch = 0;        ///< largest dt / (stable dt) among them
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
};

/// `nextId` for makeSolver: one past the largest id of the initial particles.
inline constexpr uint32_t kNextIdFromParticles = ~0u;

/// Create the solver named in params.solver.method. Throws
/// std::invalid_argument for an unknown method.
std::unique_ptr<FluidSolver> makeSolver(const SimParams& params, ParticleFrame initial,
                                        uint32_t nextId = kNextIdFromParticles);

/// Mass that makes a particle inside a full cubic lattice of the given
/// spacing sum (with poly6) to exactly the rest density.
float latticeParticleMass(float restDensity, float spacing, float kernelRadius);

/// Factor that makes the seed's symmetric pressure force reproduce grad p
/// exactly for a linear pressure field on the rest lattice (wcsph.h).
float latticePressureGradientScale(float spacing, float kernelRadius);

} // namespace sphfx
