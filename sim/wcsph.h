/// @file wcsph.h
/// @brief Weakly compressible SPH after Müller, Charypar & Gross 2003, as the
/// seed paper uses it: density by poly6 summation, p = k (rho - rho0),
/// symmetric pressure force f = -sum m_j (p_i + p_j)/(2 rho_j) grad W_spiky,
/// viscosity f = mu sum m_j (v_j - v_i)/rho_j lap W_visc, gravity, and the
/// domain box as walls. Symplectic Euler.
///
/// Pressure-gradient consistency. Taken literally, the seed's symmetric
/// operator sum_j m_j (p_i + p_j)/(2 rho_j) grad W estimates only half of
/// grad p in the continuum (the p_i term integrates to zero), and the spiky
/// kernel's lattice sum at h = 2 spacings loses another ~45%: a column at
/// rest then carries 3.6 times the hydrostatic pressure. The force keeps the
/// seed's form but is multiplied by the constant that makes it exact for a
/// linear pressure field on the rest lattice (latticePressureGradientScale,
/// computed once like the particle mass). A constant factor keeps the
/// forces pairwise symmetric, so momentum is still conserved.
///
/// Walls. A particle near a wall misses the neighbours the wall cuts off;
/// with nothing done its density drops, and the fluid sinks into the floor
/// until the bottom layers are over-compressed. Here every particle within h
/// of a wall gets a mirror image behind it (and behind two or three walls at
/// edges and corners) with the same density and pressure and the normal
/// velocity reversed (free slip; on a no-slip face the image moves at
/// 2 u_wall - v, so the viscous sum sees the wall's velocity there, and on
/// a periodic axis the "image" is the particle shifted by the extent, with
/// its velocity); an image is never closer than half a
/// spacing behind the wall. On the initial lattice the images are
/// exactly the missing lattice, so a box filled to its walls starts at rest
/// density with no kick. The seed's collision rule (reflect the normal
/// velocity, with restitution, and put the particle back on the wall) stays
/// as the hard constraint.
///
/// Every pass is a gather over the 27 cells around a particle (each particle
/// writes only itself), parallel with TBB, so the result is bitwise the same
/// for the same input whatever the thread count.
#pragma once

#include "kernels.h"
#include "neighbor_grid.h"
#include "solver.h"

#include <tbb/enumerable_thread_specific.h>

#include <vector>

namespace sphfx {

namespace wcsph_internal {

/// Candidates of one cell: the particles of the 27 cells around it that lie
/// within h of the cell's box, copied into contiguous arrays so the inner
/// loops of all particles in the cell run over one long, in-cache, SIMD-
/// friendly sequence. Gathered in a fixed order (z, y, x rows; real then
/// images), so sums do not depend on the thread that built them.
struct CellCandidates {
    std::vector<float> x, y, z, vx, vy, vz;
    std::vector<float> m;      ///< mass m_j
    std::vector<float> vol;    ///< m_j / rho_j
    std::vector<float> mp;     ///< m_j p_j / rho_j
    std::vector<float> rho;    ///< rho_j (artificial viscosity)
    std::vector<float> mu;     ///< mu_j (several fluids only)
    std::size_t n = 0;
    void reserve(std::size_t c, bool forces) {
        if (x.size() < c) {
            x.resize(2 * c); y.resize(2 * c); z.resize(2 * c); m.resize(2 * c);
        }
        if (forces && vx.size() < c) {
            for (auto* a : {&vx, &vy, &vz, &vol, &mp, &rho, &mu}) a->resize(2 * c);
        }
    }
};

struct CellBox {
    float lo[3], hi[3];
};

} // namespace wcsph_internal

class WcsphSolver final : public FluidSolver {
public:
    WcsphSolver(const SimParams& params, ParticleFrame initial, uint32_t nextId = kNextIdFromParticles);

    FrameStats advanceTo(double endSeconds, int frame) override;
    const ParticleFrame& particles() const override { return p_; }
    float particleMass(int fluid) const override { return mass_[fluid]; }
    double bytesPerParticle() const override;
    uint32_t nextId() const override { return nextId_; }

private:
    double chooseDt(double remaining) const;
    void sortByCell();
    void buildGhosts();
    void computeDensity();
    void computeForces();
    /// Returns false if any position or velocity became non-finite.
    bool integrate(float dt);
    void densityPass();
    template <bool kMulti> void forcePass();
    template <bool kForces, class PerParticle> void forEachCell(PerParticle&& body);
    void buildCellRuns();
    bool boxNearWall(const wcsph_internal::CellBox& b) const;
    void measureDensityError(FrameStats& s) const;
    bool nearWall(float x, float y, float z) const;
    bool wallClosed(int face) const { return !((open_ >> face) & 1); }

    SimParams params_;
    SceneDynamics scene_;
    SphKernels kern_;
    NeighborGrid grid_;       // real particles
    NeighborGrid ghostGrid_;  // wall images, same cells
    ParticleFrame p_;
    ParticleFrame g_;         // wall images (id = index of the source particle)
    std::vector<float> ax_, ay_, az_;  // accelerations; permutation scratch between substeps
    std::vector<uint32_t> cellRuns_;  // first sorted index of each occupied cell, then N
    tbb::enumerable_thread_specific<wcsph_internal::CellCandidates> candidates_;
    std::vector<uint32_t> idScratch_;
    std::vector<uint8_t> fluidScratch_;
    std::vector<float> mass_, restDensity_, stiffness_, viscosity_;
    float pressureScale_ = 1;  // latticePressureGradientScale (solver.h)
    float soundSpeedMax_ = 0, kinematicViscosityMax_ = 0;
    float maxSpeed_ = 0, maxAccel_ = 0;
    bool densityValid_ = false;
    bool sorted_ = false;  // order and images match the current positions
    bool anyViscosity_ = false;
    uint8_t open_ = 0;  // open domain faces (scene.h)
    uint32_t nextId_ = 0;
    PhaseSeconds phases_;
    SceneCounts counts_;  // since the last frame
};

} // namespace sphfx
