#include "sph_core.h"

#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <limits>
#include <type_traits>
#include <fmt/format.h>

namespace sphfx {

namespace {
constexpr std::size_t kGrain = 1024;
constexpr std::size_t kGhostCells = 512;  // occupied cells per block of buildImages (~4k particles)

Box3 expanded(const Box3& b, float by) {
    Box3 e = b;
    for (int a = 0; a < 3; ++a) {
        e.min[a] -= by;
        e.max[a] += by;
    }
    return e;
}
} // namespace

BoundarySamples sampleColliderBoundaries(const SimParams& params) {
    BoundarySamples out;
    const float s = params.particleSpacing, h = params.kernelRadius();
    const float inner = h + 0.5f * s;  // deepest sample a fluid particle can reach, and half a cell
    for (std::size_t ci = 0; ci < params.scene.colliders.size(); ++ci) {
        const ColliderParams& c = params.scene.colliders[ci];
        if (!c.shape) continue;
        // Rest-frame box to sample: the shape's bounds grown by half a cell;
        // a collider that never moves only where the domain can reach it.
        Box3 box = expanded(c.shape->bounds(), 0.5f * s);
        if (!c.motion.animated()) {
            const Pose pose = c.motion.at(0.0);
            bool identity = true;
            for (int a = 0; a < 3; ++a) {
                identity = identity && pose.translate[a] == 0.f;
                for (int b = 0; b < 3; ++b) identity = identity && pose.R[a][b] == (a == b ? 1.f : 0.f);
            }
            if (identity) {
                const Box3 reach = expanded(params.domain, h + s);
                for (int a = 0; a < 3; ++a) {
                    box.min[a] = std::max(box.min[a], reach.min[a]);
                    box.max[a] = std::min(box.max[a], reach.max[a]);
                }
            }
        }
        // Lattice of the domain (points at min + (k + 1/2) s), over the box.
        int lo[3], n[3];
        bool empty = false;
        double points = 1;
        for (int a = 0; a < 3; ++a) {
            const double l = std::floor((double(box.min[a]) - params.domain.min[a]) / s - 0.5);
            const double u = std::ceil((double(box.max[a]) - params.domain.min[a]) / s - 0.5);
            if (!(u - l < 1e6)) {  // also NaN or infinite bounds: never convert them to int
                throw GeometryError(fmt::format("colliders[{}] ({}): its solid spans {:.3g} particle spacings along "
                                                "{}; too large to sample its boundary",
                                                ci, c.name, u - l, "xyz"[a]));
            }
            lo[a] = int(l);
            n[a] = int(u - l) + 1;
            points *= std::max(n[a], 0);
            empty = empty || n[a] <= 0;
        }
        if (empty) continue;
        if (points > 2e9)
            throw GeometryError(fmt::format("colliders[{}] ({}): {:.3g} lattice points to sample its boundary over "
                                            "its bounds; too many (a collider far larger than the domain?)",
                                            ci, c.name, points));
        // One slab of z per task, concatenated in z order: the samples' order
        // does not depend on the thread count.
        struct Slab {
            std::vector<float> x, y, z, f;
        };
        std::vector<Slab> slabs(static_cast<std::size_t>(n[2]));
        tbb::parallel_for(0, n[2], [&](int kz) {
            auto q = c.shape->query();
            Slab& sl = slabs[std::size_t(kz)];
            for (int ky = 0; ky < n[1]; ++ky)
                for (int kx = 0; kx < n[0]; ++kx) {
                    const float p[3] = {params.domain.min[0] + (float(lo[0] + kx) + 0.5f) * s,
                                        params.domain.min[1] + (float(lo[1] + ky) + 0.5f) * s,
                                        params.domain.min[2] + (float(lo[2] + kz) + 0.5f) * s};
                    const float phi = q->distance(p);
                    if (!(phi < 0.5f * s) || phi < -inner) continue;
                    const float frac = std::clamp(0.5f - phi / s, 0.f, 1.f);
                    if (frac <= 0.f) continue;
                    sl.x.push_back(p[0]);
                    sl.y.push_back(p[1]);
                    sl.z.push_back(p[2]);
                    sl.f.push_back(frac);
                }
        });
        for (const Slab& sl : slabs) {
            out.rx.insert(out.rx.end(), sl.x.begin(), sl.x.end());
            out.ry.insert(out.ry.end(), sl.y.begin(), sl.y.end());
            out.rz.insert(out.rz.end(), sl.z.begin(), sl.z.end());
            out.rfrac.insert(out.rfrac.end(), sl.f.begin(), sl.f.end());
            out.collider.resize(out.rx.size(), uint16_t(ci));
        }
    }
    return out;  // world positions: SphCore::moveBoundary
}

SphCore::SphCore(const SimParams& params, ParticleFrame initial, uint32_t nextId, int stateArrays, const char* name,
                 Comm* comm)
    : params_(params),
      scene_(params),
      h_(params.kernelRadius()),
      grid_(expanded(params.domain, params.kernelRadius()), params.kernelRadius()),
      ghostGrid_(expanded(params.domain, params.kernelRadius()), params.kernelRadius()),
      p_(std::move(initial)) {
    if (params_.fluids.empty()) throw std::invalid_argument(fmt::format("{}: no fluids", name));
    if (params_.fluids.size() > 255) throw std::invalid_argument(fmt::format("{}: more than 255 fluids", name));
    const bool multi = params_.fluids.size() > 1;
    if (multi && p_.fluid.size() != p_.size())
        throw std::invalid_argument(fmt::format("{}: several fluids but no per-particle fluid index", name));
    if (!multi) p_.fluid.clear();
    for (const auto& f : params_.fluids) restDensity_.push_back(f.restDensity);
    open_ = scene_.openFaces();
    if (nextId == kNextIdFromParticles) {
        nextId_ = 0;
        for (uint32_t id : p_.id) nextId_ = std::max(nextId_, id + 1);
    } else {
        nextId_ = nextId;
    }
    if (scene_.needsDeathTimes() && p_.death.size() != p_.size())
        p_.death.assign(p_.size(), std::numeric_limits<float>::infinity());
    if (!scene_.needsDeathTimes()) p_.death.clear();
    p_.density.resize(p_.size());
    p_.pressure.resize(p_.size());
    bool stateOk = int(p_.state.size()) == stateArrays;
    for (const auto& a : p_.state) stateOk = stateOk && a.size() == p_.size();
    if (!stateOk) p_.state.assign(std::size_t(stateArrays), std::vector<float>(p_.size(), 0.f));
    // Fluid placed inside a collider (a fill box around an obstacle) is
    // removed, not shot out of it; the first frame's log counts it.
    counts_.removedInCollider = scene_.removeInsideColliders(p_, p_.timeSeconds);
    if (params_.solver.colliderBoundary && scene_.hasColliders()) {
        b_ = sampleColliderBoundaries(params_);
        for (const auto& c : params_.scene.colliders) boundaryMoves_ = boundaryMoves_ || c.motion.animated();
        if (!boundaryMoves_) {
            // Placed once (a collider that never moves may still have a
            // constant pose) and sorted once; cells beyond the samples'
            // world bounds grown by h skip them.
            moveBoundary(0.0);
            Box3 r{};
            for (int a = 0; a < 3; ++a) r.min[a] = 1e30f, r.max[a] = -1e30f;
            for (std::size_t k = 0; k < b_.size(); ++k) {
                const float q[3] = {b_.x[k], b_.y[k], b_.z[k]};
                for (int a = 0; a < 3; ++a) r.min[a] = std::min(r.min[a], q[a]), r.max[a] = std::max(r.max[a], q[a]);
            }
            boundaryReach_ = expanded(r, h_);
        } else {
            boundaryReach_ = expanded(params_.domain, 2 * h_);  // anywhere
        }
    }
    if (comm && comm->size() > 1) {
        // Every rank holds the whole initial frame here: cut it into slabs
        // along the longest axis that is not periodic (a periodic one would
        // need its ends' ranks to trade images), keep my slab.
        comm_ = comm;
        int axis = -1;
        for (int a = 0; a < 3; ++a)
            if (!((params_.scene.periodicAxes >> a) & 1) && (axis < 0 || grid_.dim(a) > grid_.dim(axis))) axis = a;
        if (axis < 0)
            throw std::invalid_argument(fmt::format("{}: every axis of the domain is periodic; a run over several "
                                                    "ranks needs one that is not",
                                                    name));
        slabs_.axis = axis;
        slabs_ = partitionSlabs(axis, layerCounts(), comm_->size(), "domain");
        slabLo_ = slabs_.bounds[std::size_t(comm_->rank())];
        slabHi_ = slabs_.bounds[std::size_t(comm_->rank()) + 1];
        if (comm_->rank() == 0) global_ = p_;
        global_.frame = p_.frame;
        global_.timeSeconds = p_.timeSeconds;
        const int me = comm_->rank();
        std::vector<uint8_t> mine(p_.size());
        for (std::size_t i = 0; i < p_.size(); ++i) mine[i] = slabs_.owner(layerOf(i)) == me;
        compactParticles(p_, [&](std::size_t i) { return mine[i] != 0; });
        if (me != 0) counts_.removedInCollider = 0;  // rank 0 reports the frame's
    }
}

// ---- several ranks ------------------------------------------------------------

std::vector<int64_t> SphCore::layerCounts() const {
    std::vector<int64_t> c(std::size_t(grid_.dim(slabs_.axis)), 0);
    for (std::size_t i = 0; i < p_.size(); ++i)
        if (!isHalo(i)) ++c[std::size_t(layerOf(i))];
    return c;
}

std::vector<Bytes> SphCore::exchange(std::vector<Bytes> send, int64_t& bytes) {
    const auto t0 = Clock::now();
    for (const Bytes& b : send) bytes += int64_t(b.size());
    bytes -= int64_t(send[std::size_t(comm_->rank())].size());
    std::vector<Bytes> r = comm_->allToAll(std::move(send));
    phases_.comm += since(t0);
    return r;
}

int64_t SphCore::globalCount() const {
    const int64_t own = int64_t(p_.size() - haloCount_);
    if (!comm_) return own;
    std::vector<int64_t> c(1, own);
    comm_->sumAll(c);
    return c[0];
}

void SphCore::dropHalo() {
    if (halo_.empty()) return;
    compactParticles(p_, [&](std::size_t i) { return halo_[i] == 0; });
    halo_.clear();
    haloCount_ = 0;
}

void SphCore::migrate() {
    // Particles that left my slab go to the rank that owns their layer now
    // (any rank: a fast particle may cross several slabs in one step).
    const int ranks = comm_->size(), me = comm_->rank();
    // Each particle's layer once (rowsWhere and the compaction read a
    // predicate twice each: four layer look-ups per particle otherwise).
    std::vector<uint8_t> stay(p_.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, p_.size(), kGrain), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            const int l = layerOf(i);
            stay[i] = l >= slabLo_ && l < slabHi_;
        }
    });
    std::vector<std::vector<uint32_t>> out(static_cast<std::size_t>(ranks));
    for (const uint32_t i : rowsWhere(p_.size(), [&](std::size_t i) { return !stay[i]; }))
        out[std::size_t(slabs_.owner(layerOf(i)))].push_back(i);
    std::vector<Bytes> send(static_cast<std::size_t>(ranks));
    for (int r = 0; r < ranks; ++r)
        if (r != me && !out[std::size_t(r)].empty()) send[std::size_t(r)] = packRows(p_, out[std::size_t(r)]);
    std::vector<Bytes> recv = exchange(std::move(send), migrationBytes_);
    for (int r = 0; r < ranks; ++r) migrated_ += int64_t(out[std::size_t(r)].size());
    compactParticles(p_, [&](std::size_t i) { return stay[i] != 0; });
    for (int r = 0; r < ranks; ++r)
        if (r != me) unpackRows(p_, recv[std::size_t(r)]);
}

void SphCore::addHalo() {
    // Copies of my first layer to the rank below, of my last to the rank above.
    const int ranks = comm_->size(), me = comm_->rank();
    // Each particle's layer once: 1 if it goes down, 2 if up (3: both, a
    // slab one layer thick), then the rows of each.
    std::vector<uint8_t> edge(p_.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, p_.size(), kGrain), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            const int l = layerOf(i);
            edge[i] = uint8_t((me > 0 && l == slabLo_ ? 1 : 0) | (me + 1 < ranks && l == slabHi_ - 1 ? 2 : 0));
        }
    });
    std::vector<uint32_t> down, up;
    if (me > 0) down = rowsWhere(p_.size(), [&](std::size_t i) { return (edge[i] & 1) != 0; });
    if (me + 1 < ranks) up = rowsWhere(p_.size(), [&](std::size_t i) { return (edge[i] & 2) != 0; });
    std::vector<Bytes> send(static_cast<std::size_t>(ranks));
    if (me > 0) send[std::size_t(me - 1)] = packRows(p_, down);
    if (me + 1 < ranks) send[std::size_t(me + 1)] = packRows(p_, up);
    std::vector<Bytes> recv = exchange(std::move(send), haloBytes_);
    const std::size_t owned = p_.size();
    if (me > 0) unpackRows(p_, recv[std::size_t(me - 1)]);
    if (me + 1 < ranks) unpackRows(p_, recv[std::size_t(me + 1)]);
    halo_.assign(p_.size(), 1);
    std::fill(halo_.begin(), halo_.begin() + std::ptrdiff_t(owned), uint8_t(0));
    haloCount_ = p_.size() - owned;
}

SphCore::LayerLists SphCore::layerLists(const NeighborGrid& g) const {
    LayerLists out;
    const auto& starts = g.cellStart();
    const auto& keys = g.cellKeys();
    const int me = comm_->rank(), ranks = comm_->size();
    for (std::size_t c = 0; c < keys.size(); ++c) {
        const int l = grid_.keyCoord(slabs_.axis, keys[c]);
        std::vector<uint32_t>* to = nullptr;
        if (l == slabLo_ - 1) to = &out.recvDown;
        else if (l == slabHi_) to = &out.recvUp;
        else if (l == slabLo_ && me > 0) to = &out.sendDown;
        else if (l == slabHi_ - 1 && me + 1 < ranks) to = &out.sendUp;
        if (to)
            for (uint32_t i = starts[c]; i < starts[c + 1]; ++i) to->push_back(i);
    }
    return out;
}

void SphCore::haloLists() { haloLayers_ = layerLists(grid_); }

void SphCore::exchangeLayers(const std::vector<std::vector<float>*>& arrays, const LayerLists& l) {
    const int ranks = comm_->size(), me = comm_->rank();
    std::vector<const std::vector<float>*> in(arrays.begin(), arrays.end());
    std::vector<Bytes> send(static_cast<std::size_t>(ranks));
    if (me > 0) send[std::size_t(me - 1)] = packValues(in, l.sendDown);
    if (me + 1 < ranks) send[std::size_t(me + 1)] = packValues(in, l.sendUp);
    std::vector<Bytes> recv = exchange(std::move(send), haloBytes_);
    if (me > 0) unpackValues(arrays, l.recvDown, recv[std::size_t(me - 1)]);
    if (me + 1 < ranks) unpackValues(arrays, l.recvUp, recv[std::size_t(me + 1)]);
}

void SphCore::exchangeHalo(const std::vector<std::vector<float>*>& arrays) {
    if (comm_) exchangeLayers(arrays, haloLayers_);
}

void SphCore::rebalance(FrameStats& s) {
    std::vector<int64_t> layers = layerCounts();
    comm_->sumAll(layers);  // integers: exact, the same on every rank
    auto perRank = [&](const SlabPartition& sp) {
        std::vector<int64_t> r(std::size_t(sp.ranks()), 0);
        for (std::size_t l = 0; l < layers.size(); ++l) r[std::size_t(sp.owner(int(l)))] += layers[l];
        return r;
    };
    s.rankParticles = perRank(slabs_);
    s.rankImbalance = slabImbalance(s.rankParticles);
    reportSlabs(s);
    if (s.rankImbalance <= 1.1) return;
    SlabPartition next = partitionSlabs(slabs_.axis, layers, comm_->size(), "rebalance");
    if (next.bounds == slabs_.bounds) return;
    slabs_ = std::move(next);
    slabLo_ = slabs_.bounds[std::size_t(comm_->rank())];
    slabHi_ = slabs_.bounds[std::size_t(comm_->rank()) + 1];
    s.rebalanced = true;
    s.rankParticles = perRank(slabs_);
    reportSlabs(s);
    sorted_ = false;  // migrate at the next sort; the order (cell, id) does not change
}

void SphCore::reportSlabs(FrameStats& s) const {
    s.slabAxis = slabs_.axis;
    s.slabBounds.clear();
    for (int b : slabs_.bounds) s.slabBounds.push_back(grid_.layerStart(slabs_.axis, b));
}

void SphCore::gatherFrame() {
    std::vector<uint32_t> owned;
    owned.reserve(p_.size());
    for (std::size_t i = 0; i < p_.size(); ++i)
        if (!isHalo(i)) owned.push_back(uint32_t(i));
    std::vector<Bytes> all = comm_->gatherToRoot(packRows(p_, owned));
    global_.frame = p_.frame;
    global_.timeSeconds = p_.timeSeconds;
    if (comm_->rank() != 0) return;
    ParticleFrame g;
    for (const Bytes& b : all) unpackRows(g, b);
    // One process's order: by cell, then id (the same sort).
    if (!gatherGrid_) gatherGrid_.emplace(expanded(params_.domain, h_), h_);
    gatherGrid_->build(g.px.data(), g.py.data(), g.pz.data(), g.size(), g.id.data());
    const auto& perm = gatherGrid_->perm();
    std::vector<float> fa, fb, fc;
    std::vector<float>* scratch[3] = {&fa, &fb, &fc};
    std::vector<uint8_t> u8;
    applyPermutation(g, perm, true, scratch, u8);
    g.frame = p_.frame;
    g.timeSeconds = p_.timeSeconds;
    // the arrays one process keeps in use even when it has no particles
    if (g.empty()) g.pressure.clear();
    global_ = std::move(g);
}

double SphCore::bytesPerParticle() const {
    const double n = double(std::max<std::size_t>(p_.size(), 1));
    auto frameBytes = [](const ParticleFrame& f) {
        double b = (f.px.capacity() + f.py.capacity() + f.pz.capacity() + f.vx.capacity() + f.vy.capacity() +
                    f.vz.capacity() + f.density.capacity() + f.pressure.capacity()) * 4.0 +
                   f.id.capacity() * 4.0 + f.fluid.capacity() + f.death.capacity() * 4.0;
        for (const auto& a : f.state) b += a.capacity() * 4.0;
        return b;
    };
    double bb = (b_.rx.capacity() * 11.0 + b_.p.capacity() + b_.collider.capacity() * 0.5) * 4.0;
    for (const auto& a : boundaryScratch_) bb += a.capacity() * 4.0;
    const double bytes = frameBytes(p_) + frameBytes(g_) + imageFaces_.capacity() * 2.0 +
                         (ax_.capacity() + ay_.capacity() + az_.capacity()) * 4.0 +
                         fluidScratch_.capacity() + cellNearWall_.capacity() + grid_.bytesHeld() + ghostGrid_.bytesHeld() +
                         (boundaryGrid_ ? boundaryGrid_->bytesHeld() : 0) + bb + solverBytes();
    return bytes / n;
}

bool SphCore::nearWall(float x, float y, float z) const {
    const Box3& d = params_.domain;
    const float h = h_;
    if (open_)
        return (wallClosed(0) && x - d.min[0] < h) || (wallClosed(1) && d.max[0] - x < h) ||
               (wallClosed(2) && y - d.min[1] < h) || (wallClosed(3) && d.max[1] - y < h) ||
               (wallClosed(4) && z - d.min[2] < h) || (wallClosed(5) && d.max[2] - z < h);
    return x - d.min[0] < h || d.max[0] - x < h || y - d.min[1] < h || d.max[1] - y < h || z - d.min[2] < h ||
           d.max[2] - z < h;
}

bool SphCore::boxNearWall(const CellBox& b) const {
    const Box3& d = params_.domain;
    for (int a = 0; a < 3; ++a)
        if ((wallClosed(2 * a) && b.lo[a] - d.min[a] < h_) || (wallClosed(2 * a + 1) && d.max[a] - b.hi[a] < h_))
            return true;
    return false;
}

bool SphCore::boxNearBoundary(const CellBox& b) const {
    for (int a = 0; a < 3; ++a)
        if (b.hi[a] < boundaryReach_.min[a] || b.lo[a] > boundaryReach_.max[a]) return false;
    return true;
}

float SphCore::maxSpeed() const {
    return std::sqrt(parallelMax([&](std::size_t i) {
        return p_.vx[i] * p_.vx[i] + p_.vy[i] * p_.vy[i] + p_.vz[i] * p_.vz[i];
    }));
}

void SphCore::sortByCell(bool withPressure) {
    // Density and pressure are not permuted (but at a frame's end): they are
    // valid only for an order that has not changed since they were computed.
    if (sorted_) return;
    const auto t0 = Clock::now();
    if (comm_) {
        dropHalo();
        migrate();
        addHalo();
    }
    const std::size_t n = p_.size();
    // The acceleration arrays are dead between substeps: the sort's and the
    // permutation's scratch.
    ax_.resize(n);
    grid_.build(p_.px.data(), p_.py.data(), p_.pz.data(), n, p_.id.data(), ax_.data());
    const auto& perm = grid_.perm();
    std::vector<float>* scratch[3] = {&ax_, &ay_, &az_};
    applyPermutation(p_, perm, withPressure, scratch, fluidScratch_);
    if (comm_) {
        applyPermutation(halo_, perm, haloScratch_);
        haloLists();
    }
    // (ax_, ay_, az_ leave the permutation sized n, as the step needs them)
    if (params_.solver.wallGhosts) buildImages();
    if (boundaryMoves_ && boundaryTime_ != p_.timeSeconds) moveBoundary(p_.timeSeconds);
    sorted_ = true;
    densityValid_ = false;
    phases_.sort += since(t0);
}

void SphCore::moveBoundary(double t) {
    // World position and body velocity of every sample at t (velocity by a
    // central difference of the pose over a microsecond; keyframed motion is
    // piecewise linear), computed in the sampling order and then sorted into
    // the boundary grid: the order depends on t only, not on the history.
    const double dtv = 1e-6;
    std::vector<Pose> pose, before, after;
    for (const auto& c : params_.scene.colliders) {
        pose.push_back(c.motion.at(t));
        before.push_back(c.motion.at(t - dtv));
        after.push_back(c.motion.at(t + dtv));
    }
    const std::size_t n = b_.rx.size();
    auto& w = boundaryScratch_;
    for (auto& a : w) a.resize(n);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kGrain), [&](const auto& r) {
        for (std::size_t k = r.begin(); k != r.end(); ++k) {
            const std::size_t c = b_.collider[k];
            const float l[3] = {b_.rx[k], b_.ry[k], b_.rz[k]};
            float x[3], x0[3], x1[3];
            pose[c].toWorld(l, x);
            before[c].toWorld(l, x0);
            after[c].toWorld(l, x1);
            for (int a = 0; a < 3; ++a) {
                w[a][k] = x[a];
                w[3 + a][k] = float((double(x1[a]) - x0[a]) / (2 * dtv));
            }
        }
    });
    if (!boundaryGrid_) boundaryGrid_.emplace(expanded(params_.domain, h_), h_);
    boundaryGrid_->build(w[0].data(), w[1].data(), w[2].data(), n);
    const auto& perm = boundaryGrid_->perm();
    std::vector<float>* out[7] = {&b_.x, &b_.y, &b_.z, &b_.vx, &b_.vy, &b_.vz, &b_.frac};
    for (auto* o : out) o->resize(n);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kGrain), [&](const auto& r) {
        for (std::size_t k = r.begin(); k != r.end(); ++k) {
            const uint32_t j = perm[k];
            for (int a = 0; a < 6; ++a) (*out[a])[k] = w[a][j];
            b_.frac[k] = b_.rfrac[j];
        }
    });
    boundaryTime_ = t;
}

void SphCore::buildImages() {
    // Images of particle i: reflect in (or, on a periodic axis, shift across)
    // every subset of the faces within h, except the empty subset. Counted
    // per block, prefix-summed over blocks, then filled, so the image order
    // is fixed whatever the thread count. Called right after the sort: the
    // particles are in cell order, so only the cells that can hold a
    // particle within h of a face are visited (for bench_solver's 60k
    // column 3,064 of its 7,936 cells, counted by a probe at rest and after
    // 0.02 s: two layers at each of the four faces it touches), in key
    // order, and the images come out in
    // particle order, as a pass over all particles gave them.
    const Box3& d = params_.domain;
    const float h = h_;
    const auto& cellKeys = grid_.cellKeys();
    const auto& cellStart = grid_.cellStart();
    const std::size_t cells = cellKeys.size();
    // A cell can hold a particle nearWall accepts if boxNearWall accepts its
    // box grown by a slack: a point of cell c may lie a few ulps outside the
    // box cellBounds gives (both round), and x - min is monotone in x.
    float slack[3];
    for (int a = 0; a < 3; ++a)
        slack[a] = 16 * std::numeric_limits<float>::epsilon() * (std::abs(d.min[a]) + std::abs(d.max[a]) + h);
    auto cellNearWall = [&](std::size_t c) {
        CellBox b;
        grid_.cellBounds(cellKeys[c], b.lo, b.hi);
        for (int a = 0; a < 3; ++a) b.lo[a] -= slack[a], b.hi[a] += slack[a];
        return boxNearWall(b);
    };
    const std::size_t blocks = (cells + kGhostCells - 1) / kGhostCells;
    // body(i) for every particle of block b's cells near a face within h of
    // one. The count pass tests each cell's box (three 64-bit divisions per
    // cell: 47 us of a 60k substep with one thread) and keeps the answer for
    // the fill pass.
    cellNearWall_.resize(cells);
    auto forNearWall = [&](std::size_t b, bool counting, auto&& body) {
        for (std::size_t c = b * kGhostCells, e = std::min(cells, c + kGhostCells); c < e; ++c) {
            if (counting) cellNearWall_[c] = cellNearWall(c);
            if (!cellNearWall_[c]) continue;
            for (std::size_t i = cellStart[c]; i < cellStart[c + 1]; ++i)
                if (nearWall(p_.px[i], p_.py[i], p_.pz[i])) body(i);
        }
    };
    const float halfS = 0.5f * params_.particleSpacing;
    const uint8_t periodic = params_.scene.periodicAxes;
    // options: per axis the particle's own coordinate plus up to two images;
    // face[a][c] says what image c is: -1 itself, 0..5 the mirror in that
    // face, 6 a periodic copy.
    auto options = [&](std::size_t i, float mirror[3][3], int count[3], int face[3][3]) {
        const float pos[3] = {p_.px[i], p_.py[i], p_.pz[i]};
        for (int a = 0; a < 3; ++a) {
            int c = 0;
            face[a][c] = -1;
            mirror[a][c++] = pos[a];
            if ((periodic >> a) & 1) {
                // the fluid continues on the other side: a copy shifted by the extent
                const float L = d.max[a] - d.min[a];
                if (pos[a] - d.min[a] < h) face[a][c] = 6, mirror[a][c++] = pos[a] + L;
                if (d.max[a] - pos[a] < h) face[a][c] = 6, mirror[a][c++] = pos[a] - L;
                count[a] = c;
                continue;
            }
            if (wallClosed(2 * a) && pos[a] - d.min[a] < h)
                face[a][c] = 2 * a, mirror[a][c++] = std::min(2.f * d.min[a] - pos[a], d.min[a] - halfS);
            if (wallClosed(2 * a + 1) && d.max[a] - pos[a] < h)
                face[a][c] = 2 * a + 1, mirror[a][c++] = std::max(2.f * d.max[a] - pos[a], d.max[a] + halfS);
            count[a] = c;
        }
    };
    const bool freeSlipOnly = params_.scene.noSlipFaces == 0 && periodic == 0;
    std::vector<std::size_t> offset(blocks + 1, 0);
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        std::size_t c = 0;
        forNearWall(b, true, [&](std::size_t i) {
            float m[3][3];
            int k[3], fc[3][3];
            options(i, m, k, fc);
            c += std::size_t(k[0] * k[1] * k[2] - 1);
        });
        offset[b + 1] = c;
    });
    for (std::size_t b = 0; b < blocks; ++b) offset[b + 1] += offset[b];
    const bool multi = !p_.fluid.empty();
    g_.fluid.clear();
    g_.pressure.assign(1, 0.f);  // mark as in use so resize() sizes it
    if (multi) g_.fluid.assign(1, 0);
    // The image count drifts from substep to substep: grow by a sixteenth,
    // not by doubling (density is the permutation's scratch below).
    const std::size_t images = offset[blocks];
    for (auto* a : {&g_.px, &g_.py, &g_.pz, &g_.vx, &g_.vy, &g_.vz, &g_.density, &g_.pressure})
        resizeWithHeadroom(*a, images);
    resizeWithHeadroom(g_.id, images);
    if (multi) resizeWithHeadroom(g_.fluid, images);
    imageFaces_.resize(keepImageFaces_ ? images : 0);
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        std::size_t o = offset[b];
        forNearWall(b, false, [&](std::size_t i) {
            float m[3][3];
            int k[3], fc[3][3];
            options(i, m, k, fc);
            const float v[3] = {p_.vx[i], p_.vy[i], p_.vz[i]};
            for (int c = 0; c < k[2]; ++c)
                for (int bb = 0; bb < k[1]; ++bb)
                    for (int a = 0; a < k[0]; ++a) {
                        if (a == 0 && bb == 0 && c == 0) continue;
                        g_.px[o] = m[0][a];
                        g_.py[o] = m[1][bb];
                        g_.pz[o] = m[2][c];
                        const uint16_t faces = uint16_t((fc[0][a] + 1) | (fc[1][bb] + 1) << 3 | (fc[2][c] + 1) << 6);
                        if (keepImageFaces_) imageFaces_[o] = faces;
                        if (freeSlipOnly) {  // the common case: reflected components reverse
                            g_.vx[o] = a ? -v[0] : v[0];
                            g_.vy[o] = bb ? -v[1] : v[1];
                            g_.vz[o] = c ? -v[2] : v[2];
                        } else {
                            float w[3];
                            imageVelocity(v, faces, w);
                            g_.vx[o] = w[0];
                            g_.vy[o] = w[1];
                            g_.vz[o] = w[2];
                        }
                        g_.id[o] = uint32_t(i);
                        if (multi) g_.fluid[o] = p_.fluid[i];
                        ++o;
                    }
        });
    });
    ghostGrid_.build(g_.px.data(), g_.py.data(), g_.pz.data(), g_.size(), nullptr, g_.density.data());
    const auto& perm = ghostGrid_.perm();
    // Density and pressure are dead here (the density pass fills them): the scratch.
    std::vector<float>* scratch[2] = {&g_.density, &g_.pressure};
    applyPermutation(g_, perm, false, scratch, fluidScratch_);
    if (keepImageFaces_) {
        std::vector<uint16_t> faceScratch;
        applyPermutation(imageFaces_, perm, faceScratch);
    }
}

void SphCore::imageVelocity(const float v[3], uint16_t faces, float out[3]) const {
    // Free slip reverses the normal component; no slip reflects the whole
    // velocity about the wall's (2 u_wall - v), so the viscous sum sees the
    // wall's velocity at the wall; a periodic copy keeps it. Corners
    // compose the walls in axis order.
    const uint8_t noSlip = params_.scene.noSlipFaces;
    const auto& wallV = params_.scene.wallVelocity;
    out[0] = v[0], out[1] = v[1], out[2] = v[2];
    for (int a = 0; a < 3; ++a) {
        const int f = int((faces >> (3 * a)) & 7) - 1;
        if (f < 0 || f == 6) continue;
        if ((noSlip >> f) & 1) {
            for (int q = 0; q < 3; ++q) out[q] = 2.f * wallV[std::size_t(f)][std::size_t(q)] - out[q];
        } else {
            out[f / 2] = -out[f / 2];
        }
    }
}

void SphCore::interpolateBoundaryPressure(const float g[3], bool clampNegative) {
    if (!hasBoundary()) return;
    const NeighborGrid& bg = *boundaryGrid_;
    const auto& starts = bg.cellStart();
    const auto& keys = bg.cellKeys();
    const std::size_t cells = keys.size();
    b_.p.assign(b_.size(), 0.f);
    const bool images = hasImages();
    const bool slab = comm_ != nullptr;
    const int axis = slabs_.axis, lo = slabLo_, hi = slabHi_;
    const float h2 = h_ * h_;
    struct Range {
        const ParticleFrame* f;
        uint32_t b, e;
    };
    tbb::enumerable_thread_specific<ThreadArray<Range>> tls;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 16), [&](const auto& r) {
        ThreadArray<Range>& ranges = tls.local();
        NeighborGrid::Cursor real, image;  // the samples' cells come in key order
        for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
            const NeighborGrid::Key key = keys[ci];
            if (slab) {  // the layers next to my slab are my neighbours' (below)
                const int layer = grid_.keyCoord(axis, key);
                if (layer < lo || layer >= hi) continue;
            }
            ranges.clear();
            grid_.forEachNeighborRange(key, real, [&](uint32_t b, uint32_t e) { ranges.push_back({&p_, b, e}); });
            if (images)
                ghostGrid_.forEachNeighborRange(key, image,
                                                [&](uint32_t b, uint32_t e) { ranges.push_back({&g_, b, e}); });
            if (ranges.empty()) continue;
            for (uint32_t k = starts[ci]; k < starts[ci + 1]; ++k) {
                const float bx = b_.x[k], by = b_.y[k], bz = b_.z[k];
                float sw = 0.f, sp = 0.f;
                for (const Range& rg : ranges) {
                    const ParticleFrame& f = *rg.f;
                    const float *x = f.px.data(), *y = f.py.data(), *z = f.pz.data();
                    const float *rho = f.density.data(), *pr = f.pressure.data();
                    for (uint32_t j = rg.b; j < rg.e; ++j) {
                        const float dx = bx - x[j], dy = by - y[j], dz = bz - z[j];
                        const float t = std::max(h2 - (dx * dx + dy * dy + dz * dz), 0.f);
                        const float w = t * t * t;
                        sw += w;
                        sp += w * (pr[j] + rho[j] * (g[0] * dx + g[1] * dy + g[2] * dz));
                    }
                }
                const float pb = sw > 0.f ? sp / sw : 0.f;
                b_.p[k] = clampNegative ? std::max(pb, 0.f) : pb;
            }
        }
    });
    // My first and last layers' samples to the ranks below and above; theirs
    // into the layers next to my slab. Both sides walk the same boundary
    // grid (every rank holds all samples), so the orders match.
    if (comm_) exchangeLayers({&b_.p}, layerLists(bg));
}

void SphCore::refreshImageVelocities() {
    if (!hasImages()) return;
    if (!keepImageFaces_) throw std::logic_error("refreshImageVelocities: the solver did not ask to keep image faces");
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, g_.size(), kGrain), [&](const auto& r) {
        for (std::size_t k = r.begin(); k != r.end(); ++k) {
            const uint32_t s = g_.id[k];
            const float v[3] = {p_.vx[s], p_.vy[s], p_.vz[s]};
            float w[3];
            imageVelocity(v, imageFaces_[k], w);
            g_.vx[k] = w[0];
            g_.vy[k] = w[1];
            g_.vz[k] = w[2];
        }
    });
}

bool SphCore::integrate(float dt, const float* ax, const float* ay, const float* az) {
    const auto t0 = Clock::now();
    const Box3& dom = params_.domain;
    const float e = params_.solver.restitution;
    const uint8_t periodic = params_.scene.periodicAxes;
    float* pos[3] = {p_.px.data(), p_.py.data(), p_.pz.data()};
    float* vel[3] = {p_.vx.data(), p_.vy.data(), p_.vz.data()};
    const float* acc[3] = {ax, ay, az};
    // Several ranks: the halo (copies of the neighbours' particles, dropped
    // right after this) is moved too but not checked.
    const uint8_t* halo = halo_.empty() ? nullptr : halo_.data();
    // One block of particles [b, b + n), axis by axis: loops the compiler
    // vectorises (one particle at a time through the three axes with
    // branches took 6 ns a particle and did not get faster with a second
    // thread). kHalo: the halo's rows are left out of the check.
    auto block = [&]<bool kHalo>(std::size_t b, std::size_t n, std::bool_constant<kHalo>) {
        const uint8_t* __restrict skip = kHalo ? halo + b : nullptr;
        auto finiteOrSkipped = [&](std::size_t k, float x, float v) {
            const int f = int(std::fabs(x) <= FLT_MAX) & int(std::fabs(v) <= FLT_MAX);
            if constexpr (kHalo) return f | int(skip[k] != 0);
            else return f;
        };
        int finite = 1;
        for (int a = 0; a < 3; ++a) {
            float* __restrict x = pos[a] + b;
            float* __restrict v = vel[a] + b;
            const float* __restrict ac = acc[a] ? acc[a] + b : nullptr;
            const float lo = dom.min[a], hi = dom.max[a];
            if (ac)
#pragma omp simd
                for (std::size_t k = 0; k < n; ++k) v[k] = v[k] + dt * ac[k];
            if ((periodic >> a) & 1) {  // a periodic axis wraps the particle round
                const float L = hi - lo;
#pragma omp simd reduction(& : finite)
                for (std::size_t k = 0; k < n; ++k) {
                    float xk = x[k] + dt * v[k];
                    xk = xk < lo ? xk + L : (xk >= hi ? xk - L : xk);
                    finite &= finiteOrSkipped(k, xk, v[k]);
                    x[k] = xk;
                }
                continue;
            }
            // Seed 3.4: a collision reflects the velocity component normal
            // to the wall (scaled by the restitution); the particle goes
            // back onto the wall. An open face lets it out
            // (SceneDynamics::removeDead).
            const float clo = wallClosed(2 * a) ? lo : -INFINITY, chi = wallClosed(2 * a + 1) ? hi : INFINITY;
#pragma omp simd reduction(& : finite)
            for (std::size_t k = 0; k < n; ++k) {
                float xk = x[k] + dt * v[k], vk = v[k];
                const bool below = xk < clo, above = !below && xk > chi;
                xk = below ? clo : (above ? chi : xk);
                vk = (below && vk < 0.f) || (above && vk > 0.f) ? -e * vk : vk;
                finite &= finiteOrSkipped(k, xk, vk);
                x[k] = xk;
                v[k] = vk;
            }
        }
        return finite != 0;
    };
    const bool ok = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, p_.size(), 1024), true,
        [&](const tbb::blocked_range<std::size_t>& r, bool okSoFar) {
            const std::size_t b = r.begin(), n = r.end() - r.begin();
            const bool blockOk = halo ? block(b, n, std::true_type{}) : block(b, n, std::false_type{});
            return okSoFar && blockOk;  // (every block is moved, whatever the others found)
        },
        [](bool p, bool q) { return p && q; });
    densityValid_ = false;
    sorted_ = false;
    phases_.integrate += since(t0);
    return ok;
}

double SphCore::chooseDt(double remaining) {
    double dt = stableDt();
    if (comm_) {  // the smallest over the ranks, exactly
        const auto t0 = Clock::now();
        dt = -comm_->maxAll(-dt);
        phases_.comm += since(t0);
    }
    // Land exactly on the frame boundary without leaving a sliver step.
    if (dt >= remaining) return remaining;
    if (2 * dt > remaining) return 0.5 * remaining;
    return dt;
}

void SphCore::measureDensityError(const ParticleFrame& f, FrameStats& s) const {
    // The literature's measures (and DFSPH's stopping rule): the largest
    // rho/rho0 - 1, and the average compression, the mean over particles of
    // max(rho/rho0 - 1, 0) (free-surface particles, under-dense by
    // construction, count as 0, not as an error).
    const std::size_t n = f.size();
    const uint8_t* fl = f.fluid.empty() ? nullptr : f.fluid.data();
    auto err = [&](std::size_t i) { return f.density[i] / restDensity_[fl ? fl[i] : 0] - 1.f; };
    s.maxDensityError = n ? tbb::parallel_reduce(
                                tbb::blocked_range<std::size_t>(0, n, kGrain), -1e30f,
                                [&](const auto& r, float m) {
                                    for (std::size_t i = r.begin(); i != r.end(); ++i) m = std::max(m, err(i));
                                    return m;
                                },
                                [](float a, float b) { return std::max(a, b); })
                          : 0.0;
    double sum = 0;  // serial: a fixed summation order keeps logs reproducible
    for (std::size_t i = 0; i < n; ++i) sum += std::max(err(i), 0.f);
    s.averageCompression = n ? sum / double(n) : 0.0;
}

void SphCore::dropNewbornsInFluid(std::size_t first, uint32_t firstId) {
    const std::size_t n = p_.size(), born = n - first;
    if (born == 0) return;
    const float h = h_, h2 = h_ * h_, vol = latticeVolume_;
    auto fixed = [](float term) { return int64_t(std::llround(double(term) * kFixedScale)); };
    // The newborns' box, grown by h; the particles there (not the newborns).
    Box3 box;
    for (int a = 0; a < 3; ++a) box.min[a] = FLT_MAX, box.max[a] = -FLT_MAX;
    const float* pos[3] = {p_.px.data(), p_.py.data(), p_.pz.data()};
    for (std::size_t i = first; i < n; ++i)
        for (int a = 0; a < 3; ++a) {
            box.min[a] = std::min(box.min[a], pos[a][i]);
            box.max[a] = std::max(box.max[a], pos[a][i]);
        }
    for (int a = 0; a < 3; ++a) box.min[a] -= h, box.max[a] += h;
    const std::vector<uint32_t> near = rowsWhere(first, [&](std::size_t i) {
        bool in = true;
        for (int a = 0; a < 3; ++a) in = in && pos[a][i] >= box.min[a] && pos[a][i] <= box.max[a];
        return in;
    });
    // One local grid over both: rows < near.size() are `near`, the rest the newborns.
    const std::size_t m = near.size() + born;
    std::vector<float> x(m), y(m), z(m);
    for (std::size_t k = 0; k < m; ++k) {
        const std::size_t i = k < near.size() ? near[k] : first + (k - near.size());
        x[k] = p_.px[i], y[k] = p_.py[i], z[k] = p_.pz[i];
    }
    NeighborGrid local(box, h);
    local.build(x.data(), y.data(), z.data(), m);
    const std::vector<uint32_t>& perm = local.perm();
    auto around = [&](std::size_t k, auto&& f) {  // rows within h of row k
        local.forEachNeighborRange(local.keyOf(x[k], y[k], z[k]), [&](uint32_t b, uint32_t e) {
            for (uint32_t r = b; r < e; ++r) {
                const uint32_t j = perm[r];
                const float dx = x[k] - x[j], dy = y[k] - y[j], dz = z[k] - z[j];
                const float r2 = dx * dx + dy * dy + dz * dz;
                if (r2 < h2) f(j, r2);
            }
        });
    };
    constexpr float kCrowded = 1.001f;  // a newborn may lift a neighbour to 0.1 % over its rest density
    // What the fluid there fills, and whether the newborn would lift some
    // particle there above the rest density (its density from this
    // substep's pass, walls included): this rank's particles, every rank's
    // summed ([born, 2 born): the count of such particles).
    std::vector<int64_t> filled(2 * born, 0);
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    tbb::parallel_for(std::size_t(0), born, [&](std::size_t b) {
        int64_t sum = 0, crowded = 0;
        around(near.size() + b, [&](uint32_t j, float r2) {
            if (j >= near.size()) return;
            const float w = vol * densityKernel(r2);
            sum += fixed(w);
            const std::size_t i = near[j];
            if (p_.density[i] / restDensity_[fl ? fl[i] : 0] + w > kCrowded) ++crowded;
        });
        filled[b] = sum;
        filled[born + b] = crowded;
    });
    if (comm_) comm_->sumAll(filled);
    // In emission order: each newborn also counts the earlier ones kept.
    const int64_t self = fixed(vol * densityKernel(0.f)), full = fixed(1.f);
    std::vector<uint8_t> keep(born, 0);
    std::size_t kept = 0;
    for (std::size_t b = 0; b < born; ++b) {
        int64_t sum = filled[b] + self;
        around(near.size() + b, [&](uint32_t j, float r2) {
            if (j >= near.size() && j - near.size() < b && keep[j - near.size()]) sum += fixed(vol * densityKernel(r2));
        });
        keep[b] = sum <= full && filled[born + b] == 0;
        if (keep[b]) ++kept;
        else counts_.addBlocked(newbornFrom_[b], 1);
    }
    if (kept == born) return;
    // The kept newborns move up in order (only the frame's tail moves) and
    // take consecutive ids again.
    std::vector<uint32_t> rows;
    rows.reserve(kept);
    for (std::size_t b = 0; b < born; ++b)
        if (keep[b]) rows.push_back(uint32_t(first + b));
    keepTailRows(p_, first, rows);
    for (std::size_t k = 0; k < kept; ++k) p_.id[first + k] = firstId + uint32_t(k);
    nextId_ = firstId + uint32_t(kept);
}

FrameStats SphCore::advanceTo(double endSeconds, int frame) {
    FrameStats s;
    phases_ = {};
    if (comm_) rebalance(s);
    int sub = 0;
    const bool stretch = params_.solver.stretchSubsteps;
    const double minDt = (endSeconds - p_.timeSeconds) / params_.solver.maxSubsteps;
    while (p_.timeSeconds < endSeconds) {
        if (sub >= params_.solver.maxSubsteps + (stretch ? 2 : 0))  // (+2: rounding of the last steps)
            throw SimulationError(fmt::format("frame {}: needed more than max_substeps = {} substeps (t = {:.6g} s "
                                              "of {:.6g} s); raise solver.max_substeps{}",
                                              frame, params_.solver.maxSubsteps, p_.timeSeconds, endSeconds,
                                              solverMethod(params_.solver.method).usesStiffness
                                                  ? " or soften the fluid (stiffness)"
                                                  : " or set solver.max_substeps_policy: stretch"),
                                  frame, sub);
        sortByCell();
        prepare();
        const double remaining = endSeconds - p_.timeSeconds;
        double dt = chooseDt(remaining);
        if (stretch && dt < minDt && dt < remaining) {
            const double stable = dt;
            dt = std::min(minDt, remaining);
            ++s.stretchedSubsteps;
            s.maxStretch = std::max(s.maxStretch, dt / stable);
        }
        finish(dt);
        bool ok = accelerationsPending_ ? integrate(float(dt), ax_.data(), ay_.data(), az_.data())
                                        : integrate(float(dt), nullptr, nullptr, nullptr);
        if (comm_) {
            ok = comm_->maxAll(ok ? 0.0 : 1.0) == 0.0;  // every rank stops together
            dropHalo();
        }
        if (!ok)
            throw SimulationError(fmt::format("frame {} substep {}: particle state became non-finite (NaN/inf) at "
                                              "t = {:.6g} s, dt = {:.3g} s; consider a smaller solver.cfl or {}",
                                              frame, sub, p_.timeSeconds, dt,
                                              solverMethod(params_.solver.method).usesStiffness
                                                  ? "a softer stiffness"
                                                  : "solver.max_dt, or slower emitters and colliders"),
                                  frame, sub);
        const double t0 = p_.timeSeconds;
        p_.timeSeconds = (dt == remaining) ? endSeconds : p_.timeSeconds + dt;
        if (scene_.hasColliders() || scene_.hasEmitters() || open_ || !p_.death.empty()) {
            const auto ts = Clock::now();
            counts_.collisions += scene_.collide(p_, t0, p_.timeSeconds);
            const std::size_t before = p_.size();
            const uint32_t firstId = nextId_;
            newbornFrom_.clear();
            if (scene_.emit(p_, t0, p_.timeSeconds, nextId_, &newbornFrom_)) dropNewbornsInFluid(before, firstId);
            // Several ranks: each emits the same (ids and emitter state stay
            // global; the room test's sums are every rank's); rank 0 keeps
            // them and the next sort migrates them.
            const uint64_t emitted = p_.size() - before;
            if (comm_ && comm_->rank() != 0) p_.resize(before);
            else counts_.emitted += emitted;
            scene_.removeDead(p_, p_.timeSeconds, counts_);
            phases_.integrate += since(ts);
        }
        s.minDtSeconds = std::min(s.minDtSeconds, dt);
        s.maxDtSeconds = std::max(s.maxDtSeconds, dt);
        ++sub;
        if (substepObserver_) substepObserver_(p_.timeSeconds, sub);
    }
    // Make density and pressure match the frame's positions (reused by the
    // next substep, so this costs nothing extra over a run): the pressure
    // carried through the sort, then WCSPH's recomputed with the density.
    sortByCell(true);
    computeDensity();
    p_.frame = frame;
    s.substeps = sub;
    if (sub == 0) s.minDtSeconds = 0;
    if (comm_) {
        const auto tg = Clock::now();
        gatherFrame();
        std::vector<int64_t> c = {int64_t(counts_.emitted), int64_t(counts_.removedOutside),
                                  int64_t(counts_.removedExpired), int64_t(counts_.removedInCollider),
                                  int64_t(counts_.collisions), haloBytes_, migrationBytes_, migrated_};
        comm_->sumAll(c);
        // (the blocked counts stay each rank's: every rank decides the same)
        counts_.emitted = uint64_t(c[0]), counts_.removedOutside = uint64_t(c[1]);
        counts_.removedExpired = uint64_t(c[2]), counts_.removedInCollider = uint64_t(c[3]);
        counts_.collisions = uint64_t(c[4]);
        s.haloBytes = c[5], s.migrationBytes = c[6], s.migrated = c[7];
        haloBytes_ = migrationBytes_ = migrated_ = 0;
        float v2 = 0;
        for (std::size_t i = 0; i < global_.size(); ++i)
            v2 = std::max(v2, global_.vx[i] * global_.vx[i] + global_.vy[i] * global_.vy[i] +
                                  global_.vz[i] * global_.vz[i]);
        s.maxSpeed = std::sqrt(v2);
        measureDensityError(global_, s);
        s.gatherSeconds = since(tg);
    } else {
        s.maxSpeed = maxSpeed();
        measureDensityError(p_, s);
    }
    frameStats(s);
    s.phases = phases_;
    s.scene = counts_;
    counts_ = {};
    return s;
}

} // namespace sphfx
