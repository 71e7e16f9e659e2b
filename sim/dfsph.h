/// @file dfsph.h
/// @brief Divergence-free SPH (Bender & Koschier, SCA 2015 / TVCG 2017), in
/// the form SPlisHSPlasH implements today (design/dfsph-boundaries.md §1):
/// per substep
///   1. density rho_i = sum_j m_j W_ij + rho0_i sum_b V_b W_ib, the Jacobi
///      diagonal alpha_i and the density rate Drho_i/Dt (one pass);
///   2. divergence solve: pressures kappa_v (= p / rho^2) that remove the
///      compression rate, v += dt a(kappa_v);
///   3. non-pressure accelerations (gravity, viscosity, force fields), the
///      step from the flow speed and from the pressure's wave speed
///      (dt <= cfl h / |v|max, dt <= cfl h / sqrt(max p/rho), max_dt),
///      v* = v + dt a, then XSPH smoothing of v* (SolverParams::xsph);
///   4. constant-density solve: kappa with rho_i + dt Drho*_i/Dt + dt^2 (A kappa)_i
///      = rho0, v += dt a(kappa);
///   5. x += dt v (the core: walls, colliders, emitters).
/// Both solves are relaxed Jacobi (omega = 1/2, lower for a kernel wider than
/// ~2.3 s: dfsphJacobiOmega) on per-particle kappa >= 0,
/// each iteration two gathers:
///   a_i   = -sum_j m_j (kappa_i + kappa_j) grad W_ij - 2 kappa_i rho0_i sum_b V_b grad W_ib
///           (the density solve: - rho0_i sum_b V_b (kappa_i + p_b / rho0_i^2) grad W_ib)
///   (A)_i = dt^k [sum_j m_j (a_i - a_j) . grad W_ij + rho0_i sum_b V_b a_i . grad W_ib]
///   kappa_i <- max(kappa_i - omega (s_i - (A)_i) / (dt^k alpha_i), 0)
/// (k = 2 density, 1 divergence), stopped when the average compression
/// mean_i max((A)_i - s_i, 0) / rho0_i (summed exactly, in fixed point, so
/// that one process and any number of ranks stop at the same iteration)
/// is at most max_density_error (density)
/// or max_divergence_error / dt (divergence), after the minimum and before
/// the maximum iterations. A solve starting from kappa = 0 everywhere
/// (without the density solve's interpolated sample pressures) takes its
/// first iteration without the two passes: a(0) and (A 0) are exact zeros.
/// The divergence solve often is one: when the compression rate is already
/// within its tolerance it stops at that first check, kappa_v is never
/// updated and its warm start stays 0 (every divergence solve of the peer
/// scene and of dam_break.yaml's first frames; 60 of 195 in emitter_paddle). Warm start: each solve starts from half of the
/// previous step's value, stored in the particle state (so a resume
/// continues bitwise): the density solve's kappa itself (a pressure /
/// rho^2, whatever the step; stored as kappa dt^2 a step-size drop from 5
/// to 0.74 ms multiplied the warm pressure by 23), the divergence solve's as
/// kappa_v dt (its source does not scale with dt); the density warm start
/// only where rho* > rho0. A full warm start (1 instead of 1/2) launches
/// the column's top layers at 1 m/s.
///
/// Why the second step limit and XSPH (measured in probes of
/// bench/dfsph_column's 12 cm column at 4 mm, each switched off by hand):
/// on the lattice with h = 2 s, layers moving in
/// alternating directions have zero SPH divergence to first order, so
/// neither solve sees that mode, while the real density responds at second
/// order (12.4 kg/m^3 in one 5 ms step, against < 0.001 between the solve's
/// linear prediction and its linearisation). Its restoring force is the
/// pressure's geometric stiffness, integrated explicitly: stable only for
/// dt below ~h / sqrt(p/rho), a wave speed sqrt(g depth). Largest
/// compression at mu = 0.01: 5 ms steps 40 %, 2.5 ms 4.6 %. With the limit
/// at cfl 0.2 (1.5 ms there) the mode still grew at mu <= 0.01 (speeds
/// 0.1-0.4 m/s); XSPH at 0.05 damps it (it averages velocities with W,
/// which sees alternating layers) and leaves smooth flow nearly alone.
/// Before the first density solve the wave speed is estimated from the
/// fluid's height, sqrt(|g| H).
///
/// Boundaries: domain walls by the core's mirror images (an image carries
/// its source's kappa and its mirrored acceleration); collider solids by
/// the core's boundary samples, rigid (a_b = 0), moving with the body. In
/// the density solve a sample's pressure is interpolated from the fluid's
/// kappa each iteration plus the hydrostatic step to it (Adami et al. 2012,
/// SphCore::interpolateBoundaryPressure, as WCSPH's); the divergence solve
/// mirrors it (p_b = p_i: the factor 2 above) and, since 0.3.4, corrects
/// no particle that has samples among its neighbours (their source is 0,
/// as at a free surface). alpha keeps the mirrored
/// form: its boundary term then overstates the diagonal a little, which
/// only shortens the relaxed Jacobi steps.
///
/// Kernel: the cubic spline for W and grad W (kernels.h); the viscosity is
/// the seed's viscosity-kernel Laplacian, explicit, as in WCSPH.
///
/// Neighbour lists. Positions do not move between the sort and the end of
/// the density solve, so the density pass records each particle's
/// neighbours within h (who and dW/dr / r, 8 bytes each, and the
/// distance in an array of its own, which the viscosity and XSPH read
/// instead of a square root; ~35 per particle: ~0.4 KB) and every later pass of the substep and every Jacobi
/// iteration reads them instead of gathering the ~27 cells again. The
/// density pass itself runs one vector loop over all of a cell's ~125
/// fluid candidates (padded to whole vectors, a term beyond h an exact
/// zero), then records the ones within h in candidate order (16 at a time
/// with AVX-512's compress). Each
/// pass sums a particle's entries in four interleaved partial sums (one
/// chain of additions waits on every previous one: ~7 % of a substep,
/// docs/speed.md), in an order fixed by the list, so by the positions and ids and
/// never by the threads. A particle whose entries are all real particles
/// of one fluid (NearRange::plain, most of the interior) takes the loop
/// without the image and fluid look-ups: the same values (checked: with
/// FMA contraction off, caches of torus_box.yaml with every particle forced
/// through the general loop are the same bytes).
///
/// Status: a shot method (`solver.method: dfsph`, keys in io/shot_keys.cpp).
/// Deterministic across thread counts, resumable bitwise, momentum-
/// conserving, and a water column holds 0.05 % average compression with
/// its lower-half layer pressures within 2 % of the weight above them
/// (tests/sim/test_dfsph.cpp: 1.7 % in the domain box, 1.9 % in a
/// collider tank, 1.7 % since 0.3.4; the sanitized build's box 2.06 %). Short of issue 11
/// (README; the measurements in docs/solver.md): rest in the sense
/// (largest speed 0.95-2.0 mm/s over the fourth second of a resting column,
/// RMS 0.1-0.5 mm/s: the lattice's top two layers re-packing, which takes
/// ~8 s; after it 0.1-0.6 mm/s in most frames, not all), Martin & Moyce
/// within 3 % (4.6-5.4 %), and the 60k dam break's speed (~7 Jacobi
/// iterations per step there; WCSPH is ~1.2x faster at equal compression
/// where 3x the other way is asked). The peer target is met: on issue 11's 1 m^3 block
/// DFSPH runs 2.59x the WCSPH build the peer was measured with, 2.16x the
/// peer where the issue asks 2x (scripts/peer_reference, two series of
/// three rounds; 1.52-1.57x today's WCSPH at k = 20000). In
/// a collider tank the divergence solve's sample term kept the column
/// moving (3-10x faster than without that solve: docs/solver.md, Rest); since
/// 0.3.4 it corrects no particle next to samples, and the tank's largest
/// speed over its fourth second fell from 3.5-19 to 1.9-3.5 mm/s.
#pragma once

#include "kernels.h"
#include "sph_core.h"

#include <atomic>
#include <cstdint>

namespace sphfx {

namespace dfsph_internal {
/// A neighbour within h as the density pass found it: who (as Cand::id or
/// Cand::bid) and dW/dr / r at |x_i - x_j|. The passes recompute x_i - x_j
/// from the positions, which have not moved: the same floats as the pass's,
/// and 8 bytes an entry instead of 20 (half of DFSPH's memory; the speed
/// did not change measurably: docs/solver.md, Speed).
struct Near {
    uint32_t j;
    float g;
};
/// Candidates of one cell for the density pass (see wcsph.h): positions,
/// masses and velocities; boundary samples in their own arrays.
struct Cand {
    ThreadArray<float> x, y, z, m, q0, q1, q2;
    ThreadArray<uint32_t> id;  // the candidate: a particle's index, or kImage | an image's
    // Per candidate, the density pass's scratch (written while the cell's
    // candidates are read as const): dW/dr / r (0 beyond h), 1 if within h.
    mutable ThreadArray<float> g, r;  // r: |x_i - x_j| (any value beyond h)
    mutable ThreadArray<uint32_t> keep;
    mutable ThreadArray<Near> near;  // one particle's entries before they are appended to its arena
    mutable ThreadArray<float> nearR;  // and their distances
    std::size_t n = 0;
    ThreadArray<float> bx, by, bz, bv, bq0, bq1, bq2;
    ThreadArray<uint32_t> bid;  // the sample's index
    std::size_t nb = 0;
    void clear() { n = nb = 0; }
    void reserve(std::size_t c) {
        if (x.size() < c) {
            for (auto* a : {&x, &y, &z, &m, &q0, &q1, &q2, &g, &r, &nearR}) a->resize(2 * c);
            id.resize(2 * c);
            keep.resize(2 * c);
            near.resize(2 * c);
        }
    }
    /// Pads the fluid candidates to a multiple of 16 (a 512-bit vector of
    /// floats) with entries 3-4 cells beyond the box, massless and never
    /// within h, so the density pass's vector loop runs whole vectors (as
    /// WCSPH's CellCandidates::padToLanes).
    void padToLanes(const CellBox& box) {
        constexpr std::size_t kLanes = 16;
        const std::size_t end = (n + kLanes - 1) / kLanes * kLanes;
        if (end == n) return;
        reserve(end);
        const float far = box.lo[0] - 4.f * (box.hi[0] - box.lo[0]);
        for (std::size_t j = n; j < end; ++j) {
            x[j] = far;
            y[j] = box.lo[1];
            z[j] = box.lo[2];
            m[j] = q0[j] = q1[j] = q2[j] = 0.f;
            id[j] = 0;
        }
        n = end;
    }
    void reserveBoundary(std::size_t c) {
        if (bx.size() < c) {
            for (auto* a : {&bx, &by, &bz, &bv, &bq0, &bq1, &bq2}) a->resize(2 * c);
            bid.resize(2 * c);
        }
    }
};
constexpr uint32_t kImage = 0x80000000u;
/// The neighbours one thread recorded in a density pass, particle after particle.
struct NearArena {
    ThreadArray<Near> fluid, solid;
    ThreadArray<float> fluidR, solidR;  // |x_i - x_j| of each entry (the viscosity and XSPH kernels)
    uint32_t id = UINT32_MAX;  // index into DfsphSolver::arenaOf_
};
/// Where a particle's neighbours are: arena, first entries and counts
/// (arena UINT32_MAX: not visited, the halo of another rank).
struct NearRange {
    uint32_t arena = UINT32_MAX, fluidBegin = 0, solidBegin = 0, solidCount = 0;
    uint32_t fluidCount : 31 = 0;
    /// One fluid and no image among the fluid entries: every entry is a
    /// particle of p_ with mass_[0] (the passes' loops without the branches).
    uint32_t plain : 1 = 0;
};
} // namespace dfsph_internal

/// The Jacobi relaxation DFSPH uses at kernel ratio h / s:
/// min(1/2, 1.5 / lambda_max), lambda_max the largest eigenvalue of the
/// iteration on the full cubic lattice (dfsph.cpp); 1/2 up to h = 2.3 s.
double dfsphJacobiOmega(double kernelRatio);

class DfsphSolver final : public SphCore {
public:
    DfsphSolver(const SimParams& params, ParticleFrame initial, uint32_t nextId = kNextIdFromParticles,
                Comm* comm = nullptr);
    float particleMass(int fluid) const override { return mass_[fluid]; }

    /// Per-particle state arrays (ParticleFrame::state).
    static constexpr int kWarmDensity = 0, kWarmDivergence = 1, kStateArrays = 2;
    /// stableDt for the fluid at rest, before the viscous limit (`check`'s
    /// estimate, SolverMethod::restStep): the pressure's wave speed
    /// sqrt(|g| H) with H the fluid's height along gravity (the boxes', or
    /// the domain's if there are fills or emitters), the force limit, max_dt.
    static double restStep(const SimParams& params);

private:
    struct Neighbour;
    void prepare() override;
    double stableDt() const override;
    void finish(double dt) override;
    void computeDensity() override;
    float densityKernel(float r2) const override { return kern_.W(std::sqrt(r2)); }
    void frameStats(FrameStats& s) override;
    double solverBytes() const override;

    /// forEachCell with positions, masses and velocities gathered (the
    /// density pass, which records the neighbours).
    template <class Body> void forEach(Body&& body);
    /// body(plain, i, fluid, nf, solid, ns) for each particle the last
    /// density pass visited, over the neighbours it recorded (in its
    /// summation order): the passes after it in a substep read positions
    /// that have not moved. plain is std::true_type if NearRange::plain,
    /// else std::false_type.
    template <class Body> void forEachNear(Body&& body);
    void densityPass();
    /// Drho/Dt at the current velocities into rate_.
    void ratePass();
    void nonPressurePass();
    /// XSPH smoothing of the velocities (SolverParams::xsph).
    void xsphPass(float eps);
    /// sqrt(max p / rho) of the stored pressures, or of the fluid's height
    /// under gravity before any (the step limit's wave speed).
    float pressureSpeed() const;
    /// Pressure accelerations from kappa into ax_ (images read it mirrored).
    void accelPass(std::vector<float>& kappa, bool densitySolve);
    /// One solve (density if k = 2, divergence if k = 1) from source_.
    void solve(std::vector<float>& kappa, double dt, int k, SolveStats& stats);
    /// After velocities changed: several ranks copy the halo's from their
    /// owners; images take their sources' again.
    void velocitiesChanged();

    CubicKernel kern_;
    SphKernels visc_;  // viscosity-kernel Laplacian
    tbb::enumerable_thread_specific<dfsph_internal::Cand> candidates_;
    tbb::enumerable_thread_specific<dfsph_internal::NearArena> arenas_;
    std::vector<dfsph_internal::NearArena*> arenaOf_;
    std::atomic<uint32_t> arenaCount_{0};
    std::vector<dfsph_internal::NearRange> near_;  // per particle, from the last density pass
    std::vector<float> viscosity_;
    std::vector<float> alpha_;       // Jacobi diagonal / dt^k
    std::vector<float> rate_;        // Drho/Dt [kg/m^3/s]
    std::vector<float> source_;      // s_i of the current solve
    std::vector<float> change_;      // (A kappa)_i of the current solve
    std::vector<float> kappa_, kappaV_;
    std::vector<float> anx_, any_, anz_;  // non-pressure accelerations
    float alphaMin_ = 0;                // no pressure below this diagonal (isolated particles)
    float omega_ = 0.5f;                // Jacobi relaxation: 0.5, less for large h / s (dfsph.cpp)
    int fullNeighbours_ = 0;            // neighbours of an interior lattice particle
    float boundaryMaxSpeed_ = 0;        // fastest collider sample [m/s] (CFL)
    float kinematicViscosityMax_ = 0, maxAccel_ = 0, maxSpeed_ = 0;
    bool anyViscosity_ = false;
    double divergenceDt_ = 0;
    SolveStats density_, divergence_;
};

} // namespace sphfx
