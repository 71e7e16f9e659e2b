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
/// Walls and solids (sph_core.h): the domain's mirror images carry their
/// source's density and pressure; a collider's boundary samples count as
/// solid at the fluid's rest density, with the pressure interpolated from
/// the fluid around each sample plus the hydrostatic step to it (Adami et
/// al. 2012, SphCore::interpolateBoundaryPressure) and the body's velocity
/// in the viscous sum.
///
/// Every pass is a gather over the 27 cells around a particle (each particle
/// writes only itself), parallel with TBB, so the result is bitwise the same
/// for the same input whatever the thread count.
#pragma once

#include "kernels.h"
#include "sph_core.h"

#include <vector>

namespace sphfx {

namespace wcsph_internal {

/// Candidates of one cell: every particle of the 27 cells around it, copied
/// range by range (each row of three cells is one contiguous range of the
/// sorted arrays) into contiguous arrays, so the inner loops of all
/// particles in the cell run over one long, in-cache, SIMD-friendly
/// sequence. Not filtered by distance: a candidate beyond h adds an exact
/// zero, and a plain copy costs far less than a per-candidate test and
/// compaction (which cannot vectorise). Gathered in a fixed order (z, y, x
/// rows; real then images), so sums do not depend on the thread that built
/// them. Collider boundary samples go into their own arrays (b*), filtered
/// to the cell's reach, summed separately.
struct CellCandidates {
    ThreadArray<float> x, y, z, vx, vy, vz;
    /// Forces: density, volume m/rho and pressure volume p m/rho, formed once
    /// per candidate at the gather instead of once per pair.
    ThreadArray<float> rho, vol, pv;
    ThreadArray<float> m, mu;   ///< mass and viscosity (several fluids only)
    std::size_t n = 0;
    ThreadArray<float> bx, by, bz, bvx, bvy, bvz, bvol, bp;  ///< boundary samples: position, velocity, volume, pressure
    std::size_t nb = 0;
    void clear() { n = nb = 0; }
    void reserve(std::size_t c, bool forces, bool multi) {
        if (x.size() >= c && (!forces || vx.size() >= c) && (!multi || m.size() >= c)) return;  // the usual case
        grow(c, forces, multi);
    }
    /// Out of line, so that the check above inlines into the gathers.
    [[gnu::noinline]] void grow(std::size_t c, bool forces, bool multi) {
        if (x.size() < c)
            for (auto* a : {&x, &y, &z}) a->resize(2 * c);
        if (forces && vx.size() < c)
            for (auto* a : {&vx, &vy, &vz, &rho, &vol, &pv}) a->resize(2 * c);
        if (multi && m.size() < c)
            for (auto* a : {&m, &mu}) a->resize(2 * c);
    }
    /// Pads the candidates to a multiple of 16 (a 512-bit vector of floats)
    /// with entries 3-4 cells beyond the box, whose every pair term is an
    /// exact zero, so the pair loops run whole vectors: the compiler's
    /// remainder loop is scalar, and its 0-15 candidates of ~165 took about a
    /// fifth of the force loop (perf, 60k dam break).
    void padToLanes(const CellBox& box) {
        constexpr std::size_t kLanes = 16;
        const std::size_t end = (n + kLanes - 1) / kLanes * kLanes;
        if (end == n) return;
        const bool forces = !vx.empty(), multi = !m.empty();
        reserve(end, forces, multi);
        const float far = box.lo[0] - 4.f * (box.hi[0] - box.lo[0]);
        for (std::size_t j = n; j < end; ++j) {
            x[j] = far;
            y[j] = box.lo[1];
            z[j] = box.lo[2];
            if (forces) {
                vx[j] = vy[j] = vz[j] = 0.f;
                rho[j] = 1.f;  // any positive density: it only enters a zero term
                vol[j] = pv[j] = 0.f;
            }
            if (multi) m[j] = mu[j] = 0.f;
        }
        n = end;
    }
    void reserveBoundary(std::size_t c) {
        if (bx.size() < c)
            for (auto* a : {&bx, &by, &bz, &bvx, &bvy, &bvz, &bvol, &bp}) a->resize(2 * c);
    }
};

} // namespace wcsph_internal

class WcsphSolver final : public SphCore {
public:
    WcsphSolver(const SimParams& params, ParticleFrame initial, uint32_t nextId = kNextIdFromParticles,
                Comm* comm = nullptr);

    float particleMass(int fluid) const override { return mass_[fluid]; }
    /// stableDt for the fluid at rest, before the viscous limit:
    /// cfl h / c, c the fastest fluid's sound speed sqrt(k) (`check`'s
    /// estimate, SolverMethod::restStep).
    static double restStep(const SimParams& params);

private:
    void prepare() override;
    double stableDt() const override;
    void computeDensity() override;
    float densityKernel(float r2) const override { return kern_.poly6(r2); }
    void computeForces();
    void densityPass();
    template <bool kMulti> void forcePass();
    template <bool kForces, bool kMulti, class Body> void forEach(Body&& body);

    SphKernels kern_;
    tbb::enumerable_thread_specific<wcsph_internal::CellCandidates> candidates_;
    std::vector<float> stiffness_, viscosity_;
    float pressureScale_ = 1;  // latticePressureGradientScale (solver.h)
    float soundSpeedMax_ = 0, kinematicViscosityMax_ = 0;
    float maxSpeed_ = 0, maxAccel_ = 0;
    bool anyViscosity_ = false;
};

} // namespace sphfx
