/// @file sph_core.h
/// @brief What every particle solver here shares, whatever its pressure
/// model: the particle state and its order, the cell sort and per-cell
/// candidate gather, the domain walls (mirror images and the hard wall
/// rule), the solid boundary samples of mesh colliders, the scene hooks of
/// a substep in their fixed order, the frame loop with its substep limits,
/// and the density error measures of the frame log.
///
/// A solver derives from SphCore and supplies three steps of a substep:
///   prepare()           forces at the current positions (after the sort)
///   stableDt()          its time step limit
///   finish(dt)          anything that needs dt before the move (DFSPH's
///                       pressure solves); velocities are final after it
/// The core then moves the particles (x += dt v, or v += dt a first when
/// the solver leaves accelerations in acc()), applies the walls, and runs
/// the scene hooks: collide with the colliders, emit (keeping only the
/// newborns with room: dropNewbornsInFluid), remove the dead.
///
/// Domain walls. Every particle within h of a closed face gets a mirror
/// image behind it (behind two or three faces at edges and corners) with
/// its velocity reflected (free slip: normal component reversed; no slip:
/// 2 u_wall - v; a periodic axis: the particle shifted by the extent). An
/// image is never closer than half a spacing behind the wall, so a particle
/// pressed onto the wall never meets its own image at r = 0. On the initial
/// lattice the images are exactly the missing lattice, so a box filled to
/// its walls starts at rest density. Each image knows its source particle
/// (the image's id) and what it is along each axis (imageFaces_), so a
/// solver reads any per-particle quantity of the source through it.
///
/// Collider boundary samples. A mesh collider's solid skin (the points of
/// the fluid lattice, in the collider's rest frame, within h + s/2 inside
/// its surface and up to s/2 outside) is sampled once; each sample carries
/// the fraction of its lattice cell inside the solid (1/2 - phi/s, clamped to
/// [0, 1]), so a flat wall at any offset or tilt has the right volume.
/// A solver adds the samples to density and pressure as solid volume
/// (vol = fraction * s^3 of the lattice); moving colliders move their
/// samples with the pose each substep, with the body's velocity. The
/// projection of SceneDynamics::collide stays the hard limit.
///
/// Every pass is a gather (each particle writes only itself) in a fixed
/// order, so results are bitwise the same whatever the thread count.
///
/// Particle order. The sort orders particles by cell and, within a cell,
/// by id: the order is a function of the particles' positions and ids
/// alone, never of their history.
///
/// Several processes (a Comm of more than one rank). The domain is cut
/// into slabs of whole cell layers along its longest non-periodic axis,
/// one per rank, balanced by particle count (slabs.h) and re-balanced at a
/// frame boundary when the largest holds over 10 % more than the mean. A
/// rank keeps the particles of its slab; at every sort it first sends the
/// ones that left it to their new owners (migration), then copies its first
/// and last layers to the neighbouring ranks (the halo: one layer = one
/// kernel radius), and sorts its own particles with the halo. Because the
/// order is by cell and id, a rank's cells hold the same particles in the
/// same order as one process's, so every candidate list, and every sum
/// over it, is the same to the bit; the halo's density and pressure are
/// copied from their owners after the density pass, never computed here.
/// Passes skip the halo's cells; the step is the minimum over the ranks
/// (exact); emitted particles go to rank 0 and migrate at the next sort.
/// A solver whose passes read what an earlier pass of the same substep
/// wrote (DFSPH's kappa, accelerations, velocities) calls exchangeHalo
/// after each such pass, and reduces through globalMax / exactSum.
/// At a frame's end rank 0 gathers the whole frame in one process's order
/// (particles()), so caches and checkpoints do not depend on the ranks.
#pragma once

#include "comm.h"
#include "neighbor_grid.h"
#include "slabs.h"
#include "solver.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>

#include <chrono>
#include <limits>
#include <optional>
#include <vector>

namespace sphfx {

struct CellBox {
    float lo[3], hi[3];
    /// Squared distance from a point to the box (0 inside).
    float dist2(float px, float py, float pz) const {
        const float dx = std::max({lo[0] - px, 0.f, px - hi[0]});
        const float dy = std::max({lo[1] - py, 0.f, py - hi[1]});
        const float dz = std::max({lo[2] - pz, 0.f, pz - hi[2]});
        return dx * dx + dy * dy + dz * dz;
    }
};

/// Where a gathered range comes from.
enum class Source { Real, Image, Boundary };

/// Solid boundary samples of the colliders (see the file comment).
struct BoundarySamples {
    // As sampled (a fixed order, whatever the history: resumes stay bitwise).
    std::vector<float> rx, ry, rz;  ///< rest-frame position [m]
    std::vector<float> rfrac;       ///< fraction of the lattice cell inside the solid
    std::vector<uint16_t> collider; ///< index into SceneParams::colliders
    // At the current substep, sorted by cell (the boundary grid's order).
    std::vector<float> x, y, z;     ///< world position [m]
    std::vector<float> vx, vy, vz;  ///< body velocity there [m/s]
    std::vector<float> frac;        ///< rfrac of the sample
    std::vector<float> p;           ///< pressure [Pa] (interpolateBoundaryPressure; WCSPH)
    std::size_t size() const { return x.size(); }
    bool empty() const { return x.empty(); }
};

/// The boundary samples of every collider of params.scene, in their rest
/// frames (rx, ry, rz, rfrac, collider; see the file comment), in a fixed
/// order. What SphCore builds; bench/boundary_models measures it.
BoundarySamples sampleColliderBoundaries(const SimParams& params);

class SphCore : public FluidSolver {
public:
    FrameStats advanceTo(double endSeconds, int frame) override;
    /// One process: the state. Several: on rank 0 the whole frame gathered
    /// at the last frame end (or the initial frame); elsewhere no particles.
    const ParticleFrame& particles() const override { return comm_ ? global_ : p_; }
    uint32_t nextId() const override { return nextId_; }
    double bytesPerParticle() const override;

    /// Boundary samples in use (empty without colliders or when off).
    const BoundarySamples& boundary() const { return b_; }

protected:
    /// `stateArrays`: how many per-particle state arrays the solver keeps
    /// in particles().state (created as zeros if the initial frame has none).
    /// `comm`: the ranks to split over (nullptr or one rank: this process
    /// alone; every rank passes the same whole initial frame).
    SphCore(const SimParams& params, ParticleFrame initial, uint32_t nextId, int stateArrays, const char* name,
            Comm* comm = nullptr);

    virtual void prepare() = 0;
    /// The solver's stable step [s] at the current state.
    virtual double stableDt() const = 0;
    virtual void finish(double dt) { (void)dt; }
    /// Density (and pressure) at the current positions, for the frame's end.
    virtual void computeDensity() = 0;
    /// The density pass's kernel W at squared distance r2 [1/m^3] (poly6
    /// for WCSPH, the cubic spline for DFSPH): the emitters' room test.
    virtual float densityKernel(float r2) const = 0;
    /// Per-solver fields added to the frame stats at the end of a frame.
    virtual void frameStats(FrameStats& s) { (void)s; }
    /// Bytes of solver-specific arrays (beyond the core's).
    virtual double solverBytes() const { return 0; }

    /// Sort by cell (if positions moved), rebuild images and move boundary
    /// samples. Invalidates anything stored per sorted index except the
    /// particle arrays and state (which are permuted). `withPressure`: the
    /// pressure array too (and the density, recomputed after), for the
    /// frame's end: DFSPH's pressure comes from its last solve, which no
    /// later pass recomputes, and without it the frame gave some particles
    /// another's pressure (and on several ranks, whose sort migrates, most).
    void sortByCell(bool withPressure = false);
    bool sorted() const { return sorted_; }

    /// For every occupied cell: gather(cand, source, begin, end, box) over
    /// the real, image and boundary ranges around it (the caller's gather
    /// filters by distance to the box), then body(i, cand) for each
    /// particle i of the cell.
    template <class Cand, class Gather, class Body>
    void forEachCell(tbb::enumerable_thread_specific<Cand>& tls, bool withImages, bool withBoundary,
                     Gather&& gather, Body&& body) const;

    /// x += dt v (v += dt a first when acc is given), then the domain walls.
    /// Returns false if a position or velocity became non-finite.
    bool integrate(float dt, const float* ax, const float* ay, const float* az);

    /// max over particles of f(i), exact and order-independent (the halo
    /// skipped: f is not called for it).
    template <class F>
    float parallelMax(F&& f) const;

    /// Each boundary sample's pressure from the fluid around it (Adami, Hu &
    /// Adams 2012, "A generalized wall boundary condition for SPH"):
    ///   p_b = (sum_j p_j W_bj + g . sum_j rho_j (x_b - x_j) W_bj) / sum_j W_bj
    /// over the fluid and its images within h (poly6 weights), so a wall
    /// carries the fluid's hydrostatic gradient along it (p_b = p_i, the
    /// mirror rule of Akinci et al. 2012, carries none: fluid against a side
    /// wall slides down). `g`: the uniform acceleration (gravity and
    /// keyframed fields; the body's own acceleration is not included).
    /// Negative pressures clamped to 0 when `clampNegative`. Needs density
    /// and pressure of the particles and images. Several ranks: each
    /// computes its own layers' samples, the layers next to the slab come
    /// from the neighbours (exact copies, as for the halo).
    void interpolateBoundaryPressure(const float g[3], bool clampNegative);

    /// Images take their sources' current velocities again (reflected as
    /// when built): after a solver changes velocities within a substep.
    void refreshImageVelocities();

    /// Several ranks: copy the named per-particle arrays of the halo from
    /// their owners (after a pass that computed them for owned particles).
    /// No-op in one process.
    void exchangeHalo(const std::vector<std::vector<float>*>& arrays);
    bool distributed() const { return comm_ != nullptr; }
    /// The largest v over the ranks (v itself in one process); exact.
    float globalMax(float v) const { return comm_ ? float(comm_->maxAll(double(v))) : v; }
    /// Particles on all ranks (the halo not counted); exact.
    int64_t globalCount() const;
    /// Sum over particles (the halo skipped) and ranks of f(i) >= 0, in fixed
    /// point (2^-40 per unit, each term rounded): exact, so the same for any
    /// thread or rank count, where a float sum is not. Saturating: each term
    /// is clamped to [0, 2^22] (NaN counts as 2^22) and each rank's sum to
    /// 2^63 / ranks, so a blown-up state reads as a huge sum, never as a
    /// wrapped (negative) one — with nonnegative terms, min(sum, cap) is the
    /// same in any order. (A DFSPH solve started at 2 rho0 summed to -6414
    /// and stopped as "converged".)
    template <class F>
    double exactSum(F&& f) const;
    /// The fixed point of exactSum and of the emitters' room test
    /// (dropNewbornsInFluid): 2^40 per unit, a term rounded to 2^-40.
    static constexpr double kFixedScale = 1099511627776.0;
    /// Particle i is a copy of a neighbouring rank's (sorted order).
    bool isHalo(std::size_t i) const { return !halo_.empty() && halo_[i] != 0; }

    bool hasImages() const { return params_.solver.wallGhosts && !g_.empty(); }
    bool hasBoundary() const { return !b_.empty(); }
    bool boundaryMoves() const { return boundaryMoves_; }
    float maxSpeed() const;
    /// Lattice volume s^3 as the solver's kernel counts it (m / rho0).
    float latticeVolume() const { return latticeVolume_; }

    SimParams params_;
    SceneDynamics scene_;
    float h_;
    NeighborGrid grid_, ghostGrid_;
    std::optional<NeighborGrid> boundaryGrid_;  ///< only with boundary samples
    ParticleFrame p_;
    ParticleFrame g_;                 ///< images: id = index of the source particle
    /// Per image, 3 bits per axis: 1 + what the image is along it (-1 the
    /// source's own coordinate, 0..5 the mirror in that face, 6 a periodic copy).
    std::vector<uint16_t> imageFaces_;  ///< kept only when keepImageFaces_ (a solver reads through images)
    bool keepImageFaces_ = false;
    /// Bit a set: the image mirrors its source along axis a.
    static uint8_t mirroredAxes(uint16_t faces) {
        uint8_t m = 0;
        for (int a = 0; a < 3; ++a) {
            const int f = int((faces >> (3 * a)) & 7) - 1;
            m |= uint8_t((f >= 0 && f < 6 ? 1 : 0) << a);
        }
        return m;
    }
    BoundarySamples b_;
    std::vector<float> ax_, ay_, az_;  ///< accelerations; permutation scratch between substeps
    std::vector<float> boundaryScratch_[6];  ///< moving samples' world position and velocity, sampling order
    std::vector<uint8_t> fluidScratch_;
    std::vector<uint8_t> cellNearWall_;  ///< buildImages: per occupied cell, whether its count pass found it near a face
    std::vector<float> mass_, restDensity_;
    float latticeVolume_ = 0;
    bool densityValid_ = false;         ///< density matches the positions and order
    bool accelerationsPending_ = true;  ///< integrate applies acc() (WCSPH); false: finish() set v (DFSPH)
    uint8_t open_ = 0;
    uint32_t nextId_ = 0;
    PhaseSeconds phases_;
    SceneCounts counts_;
    using Clock = std::chrono::steady_clock;
    static double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

private:
    void buildImages();
    /// An image's velocity from its source's: reflected in the face of each
    /// axis in axis order (free slip: the normal component; no slip: 2 u_wall - v).
    void imageVelocity(const float v[3], uint16_t faces, float out[3]) const;
    void moveBoundary(double t);
    bool nearWall(float x, float y, float z) const;
    bool boxNearWall(const CellBox& b) const;
    bool boxNearBoundary(const CellBox& b) const;
    bool wallClosed(int face) const { return !((open_ >> face) & 1); }
    double chooseDt(double remaining);
    /// Drop the particles just emitted (rows [first, size), ids from
    /// firstId, newbornFrom_ their emitters) whose place existing fluid
    /// already fills: sum_j V W(x - x_j) over the particles there (and the
    /// earlier newborns kept), plus the newborn's own V W(0), above 1 (the
    /// density would start above the rest density; V = latticeVolume), or
    /// some particle j within h whose density (this substep's, walls
    /// included) over its rest density plus V W(x - x_j) exceeds 1 (the
    /// newborn would compress it: a stream fired into a splash). The sums
    /// are in fixed point (exact, so the same for any thread or rank count;
    /// several ranks add theirs, and count their crowded particles). The
    /// kept keep their order and take consecutive ids again. Counts into
    /// counts_ (rank 0's are the frame's).
    void dropNewbornsInFluid(std::size_t first, uint32_t firstId);
    std::vector<uint32_t> newbornFrom_;
    void measureDensityError(const ParticleFrame& f, FrameStats& s) const;

    // Several ranks (see the file comment); comm_ is null in one process.
    void dropHalo();
    void migrate();
    void addHalo();
    void haloLists();
    void rebalance(FrameStats& s);
    void reportSlabs(FrameStats& s) const;
    void gatherFrame();
    std::vector<int64_t> layerCounts() const;
    int layerOf(std::size_t i) const {
        const float* pos[3] = {p_.px.data(), p_.py.data(), p_.pz.data()};
        return grid_.cellCoord(slabs_.axis, pos[slabs_.axis][i]);
    }
    Comm* comm_ = nullptr;
    SlabPartition slabs_;
    int slabLo_ = 0, slabHi_ = 0;  ///< my layers [lo, hi)
    std::vector<uint8_t> halo_, haloScratch_;
    std::size_t haloCount_ = 0;  ///< particles of halo_ that are the halo
    /// Indices in a grid's order: in my first / last layer (sent down / up),
    /// in the layer below / above my slab (received from down / up).
    struct LayerLists {
        std::vector<uint32_t> sendDown, sendUp, recvDown, recvUp;
    };
    /// The lists of grid g's cells (the halo's of grid_, or the boundary samples').
    LayerLists layerLists(const NeighborGrid& g) const;
    /// Send my layers' values of `arrays` to the neighbouring ranks and put
    /// theirs in the layers next to my slab.
    void exchangeLayers(const std::vector<std::vector<float>*>& arrays, const LayerLists& l);
    LayerLists haloLayers_;  ///< of the particles (sorted order)
    ParticleFrame global_;
    std::optional<NeighborGrid> gatherGrid_;
    int64_t haloBytes_ = 0, migrationBytes_ = 0, migrated_ = 0;  ///< this rank's sends since the frame began
    /// allToAll, its time in phases_.comm.
    std::vector<Bytes> exchange(std::vector<Bytes> send, int64_t& bytes);

    bool sorted_ = false;
    bool boundaryMoves_ = false;
    Box3 boundaryReach_{};  ///< boundary samples' bounds grown by h (cells outside skip them)
    double boundaryTime_ = -1;
};

// ---- templates --------------------------------------------------------------

template <class Cand, class Gather, class Body>
void SphCore::forEachCell(tbb::enumerable_thread_specific<Cand>& tls, bool withImages, bool withBoundary,
                          Gather&& gather, Body&& body) const {
    const bool images = withImages && hasImages();
    const bool bound = withBoundary && hasBoundary();
    const auto& starts = grid_.cellStart();
    const auto& keys = grid_.cellKeys();
    const std::size_t cells = keys.size();
    const bool slab = comm_ != nullptr;
    const int axis = slabs_.axis, lo = slabLo_, hi = slabHi_;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 16), [&](const auto& r) {
        Cand& c = tls.local();
        NeighborGrid::Cursor real, image, boundary;  // the cells of a range come in key order
        for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
            const uint32_t s = starts[ci], e = starts[ci + 1];
            const NeighborGrid::Key key = keys[ci];
            if (slab) {  // the halo's cells are another rank's
                const int layer = grid_.keyCoord(axis, key);
                if (layer < lo || layer >= hi) continue;
            }
            CellBox box;
            grid_.cellBounds(key, box.lo, box.hi);
            c.clear();
            grid_.forEachNeighborRange(key, real,
                                       [&](uint32_t b, uint32_t en) { gather(c, Source::Real, b, en, box); });
            if (images && boxNearWall(box))
                ghostGrid_.forEachNeighborRange(
                    key, image, [&](uint32_t b, uint32_t en) { gather(c, Source::Image, b, en, box); });
            if (bound && boxNearBoundary(box))
                boundaryGrid_->forEachNeighborRange(
                    key, boundary, [&](uint32_t b, uint32_t en) { gather(c, Source::Boundary, b, en, box); });
            if constexpr (requires { c.padToLanes(box); }) c.padToLanes(box);
            for (uint32_t i = s; i < e; ++i) body(i, c);
        }
    });
}

template <class F>
double SphCore::exactSum(F&& f) const {
    constexpr double kScale = kFixedScale;
    constexpr double kTermMax = 4194304.0;       // 2^22: a term is at most 2^62
    const int64_t cap = std::numeric_limits<int64_t>::max() / (comm_ ? comm_->size() : 1);
    auto add = [cap](int64_t a, int64_t b) {
        int64_t r;
        return __builtin_add_overflow(a, b, &r) || r > cap ? cap : r;
    };
    const std::size_t n = p_.size();
    std::vector<int64_t> s(1, tbb::parallel_reduce(
                                  tbb::blocked_range<std::size_t>(0, n, 4096), int64_t(0),
                                  [&](const tbb::blocked_range<std::size_t>& r, int64_t a) {
                                      for (std::size_t i = r.begin(); i != r.end(); ++i)
                                          if (halo_.empty() || !halo_[i]) {
                                              const double v = double(f(i));
                                              const double t = v >= 0 ? std::min(v, kTermMax) : v < 0 ? 0.0 : kTermMax;
                                              a = add(a, int64_t(std::llround(t * kScale)));
                                          }
                                      return a;
                                  },
                                  add));
    if (comm_) comm_->sumAll(s);
    return double(s[0]) / kScale;
}

template <class F>
float SphCore::parallelMax(F&& f) const {
    return tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, p_.size(), 1024), 0.f,
        [&](const tbb::blocked_range<std::size_t>& r, float m) {
            if (halo_.empty())
                for (std::size_t i = r.begin(); i != r.end(); ++i) m = std::max(m, f(i));
            else
                for (std::size_t i = r.begin(); i != r.end(); ++i)
                    if (!halo_[i]) m = std::max(m, f(i));
            return m;
        },
        [](float a, float b) { return std::max(a, b); });
}

} // namespace sphfx
