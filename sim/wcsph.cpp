#include "wcsph.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fmt/format.h>

namespace sphfx {

using wcsph_internal::CellBox;
using wcsph_internal::CellCandidates;

namespace {
constexpr std::size_t kGrain = 1024;
constexpr std::size_t kGhostBlock = 4096;
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// max over i of f(i), exact (order-independent), so deterministic.
template <class F>
float parallelMax(std::size_t n, F&& f) {
    return tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, n, kGrain), 0.f,
        [&](const tbb::blocked_range<std::size_t>& r, float m) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) m = std::max(m, f(i));
            return m;
        },
        [](float a, float b) { return std::max(a, b); });
}

Box3 expanded(const Box3& b, float by) {
    Box3 e = b;
    for (int a = 0; a < 3; ++a) {
        e.min[a] -= by;
        e.max[a] += by;
    }
    return e;
}

/// Read-only view of one particle set (real or images).
struct View {
    const float *x, *y, *z, *vx, *vy, *vz, *rho, *p;
    const uint8_t* fl;
};
View viewOf(const ParticleFrame& f) {
    return {f.px.data(), f.py.data(), f.pz.data(), f.vx.data(), f.vy.data(), f.vz.data(),
            f.density.data(), f.pressure.data(), f.fluid.empty() ? nullptr : f.fluid.data()};
}

/// Append candidates [b, e) of a view that can reach the cell box.
template <bool kForces>
void gather(CellCandidates& c, const View& v, uint32_t b, uint32_t e, const CellBox& box, float h2,
            const float* mass, const float* mu) {
    c.reserve(c.n + (e - b), kForces);
    std::size_t k = c.n;
    for (uint32_t j = b; j < e; ++j) {
        // Branch-free compaction: always write slot k, advance only if kept.
        const float px = v.x[j], py = v.y[j], pz = v.z[j];
        const float dx = std::max({box.lo[0] - px, 0.f, px - box.hi[0]});
        const float dy = std::max({box.lo[1] - py, 0.f, py - box.hi[1]});
        const float dz = std::max({box.lo[2] - pz, 0.f, pz - box.hi[2]});
        const int f = v.fl ? v.fl[j] : 0;
        c.x[k] = px;
        c.y[k] = py;
        c.z[k] = pz;
        c.m[k] = mass[f];
        if constexpr (kForces) {
            c.vx[k] = v.vx[j];
            c.vy[k] = v.vy[j];
            c.vz[k] = v.vz[j];
            const float vol = mass[f] / v.rho[j];
            c.vol[k] = vol;
            c.mp[k] = vol * v.p[j];
            c.rho[k] = v.rho[j];
            c.mu[k] = mu[f];
        }
        k += (dx * dx + dy * dy + dz * dz < h2) ? 1 : 0;
    }
    c.n = k;
}

/// Unnormalised poly6 sum: sum_j m_j (h^2 - r^2)^3.
inline float densitySum(const CellCandidates& c, float xi, float yi, float zi, float h2) {
    const float *X = c.x.data(), *Y = c.y.data(), *Z = c.z.data(), *M = c.m.data();
    const std::size_t n = c.n;
    float s = 0.f;
#pragma omp simd reduction(+ : s)
    for (std::size_t j = 0; j < n; ++j) {
        const float dx = xi - X[j], dy = yi - Y[j], dz = zi - Z[j];
        const float t = std::max(h2 - (dx * dx + dy * dy + dz * dz), 0.f);
        s += t * t * t * M[j];
    }
    return s;
}

struct ParticleI {
    float x, y, z, vx, vy, vz, p, mu, rho;
};
/// Constants of the pair loop.
struct PairConst {
    float h, h2;
    float cP;      ///< 45/(pi h^6) / 2 (pressure, with the 1/2 of (p_i+p_j)/2)
    float cV;      ///< 45/(pi h^6) (viscosity Laplacian)
    float cAV;     ///< alpha * c * h * 45/(pi h^6) * 2 (artificial viscosity, see below)
    float eps2;    ///< 0.01 h^2
};

/// Pressure + viscosity force density on particle i from the candidates.
///
/// kAV adds Monaghan's artificial viscosity (Monaghan 1992) to the seed's
/// forces: for approaching pairs (v_ij . r_ij < 0)
///   a_i += m_j alpha c h (-v_ij . r_ij) / (rho_ij (r^2 + 0.01 h^2)) |grad W_spiky| r_ij / r,
/// rho_ij = (rho_i + rho_j)/2. It is what stops particles passing through
/// one another where the clamped pressure is zero (rarefactions, the free
/// surface); pairwise antisymmetric, so momentum stays conserved, and it
/// only ever removes kinetic energy. alpha = 0 gives the seed's equations.
template <bool kMulti, bool kVisc, bool kAV>
inline void forceSum(const CellCandidates& c, const ParticleI& pi, const PairConst& k, float out[3]) {
    const float *X = c.x.data(), *Y = c.y.data(), *Z = c.z.data();
    const float *VX = c.vx.data(), *VY = c.vy.data(), *VZ = c.vz.data();
    const float *VOL = c.vol.data(), *MP = c.mp.data(), *M = c.m.data(), *RHO = c.rho.data(), *MU = c.mu.data();
    const std::size_t n = c.n;
    float sx = 0.f, sy = 0.f, sz = 0.f;
#pragma omp simd reduction(+ : sx, sy, sz)
    for (std::size_t j = 0; j < n; ++j) {
        const float dx = pi.x - X[j], dy = pi.y - Y[j], dz = pi.z - Z[j];
        const float r2 = dx * dx + dy * dy + dz * dz;
        const bool in = r2 < k.h2 && r2 > 0.f;  // r2 == 0: itself (or coincident: no direction)
        const float rr = std::sqrt(in ? r2 : k.h2);
        const float t = in ? k.h - rr : 0.f;
        const float tt = t * t / rr;  // |grad W_spiky| / r up to its constant
        // -m_j (p_i+p_j)/(2 rho_j) grad W_spiky, grad W = -45/(pi h^6) (h-r)^2 r_ij/r
        float fp = (pi.p * VOL[j] + MP[j]) * k.cP * tt;
        const float dvx = VX[j] - pi.vx, dvy = VY[j] - pi.vy, dvz = VZ[j] - pi.vz;
        if constexpr (kAV) {
            const float vr = -(dvx * dx + dvy * dy + dvz * dz);  // v_ij . r_ij
            const float approach = vr < 0.f ? -vr : 0.f;
            // multiplied by rho_i: the sum is divided by rho_i at the end
            fp += pi.rho * M[j] * k.cAV * approach / ((pi.rho + RHO[j]) * (r2 + k.eps2)) * tt;
        }
        sx += fp * dx;
        sy += fp * dy;
        sz += fp * dz;
        if constexpr (kVisc) {
            const float muij = kMulti ? 0.5f * (pi.mu + MU[j]) : pi.mu;
            const float fv = muij * VOL[j] * k.cV * t;  // mu m_j (v_j - v_i)/rho_j lap W_visc
            sx += fv * dvx;
            sy += fv * dvy;
            sz += fv * dvz;
        }
    }
    out[0] = sx;
    out[1] = sy;
    out[2] = sz;
}
} // namespace

float latticeParticleMass(float restDensity, float spacing, float kernelRadius) {
    const SphKernels k(kernelRadius);
    const int n = int(std::ceil(kernelRadius / spacing)) + 1;
    double sum = 0;
    for (int a = -n; a <= n; ++a)
        for (int b = -n; b <= n; ++b)
            for (int c = -n; c <= n; ++c) {
                const double r2 = double(spacing) * spacing * (a * a + b * b + c * c);
                sum += k.poly6(float(r2));
            }
    return float(restDensity / sum);
}

float latticePressureGradientScale(float spacing, float kernelRadius) {
    // G = sum_j V_j z_j d/dz_i W_spiky(x_i - x_j) at a lattice site x_i = 0,
    // V_j = 1 / sum_j W_poly6 (the calibrated m / rho0): the discrete
    // estimate of d p / dz for p = z. The seed's operator
    // sum_j V_j (p_i + p_j)/2 grad W then estimates G/2 grad p.
    const SphKernels k(kernelRadius);
    const int n = int(std::ceil(kernelRadius / spacing)) + 1;
    double G = 0, Wsum = 0;
    for (int a = -n; a <= n; ++a)
        for (int b = -n; b <= n; ++b)
            for (int c = -n; c <= n; ++c) {
                const double x = a * double(spacing), y = b * double(spacing), z = c * double(spacing);
                const double r = std::sqrt(x * x + y * y + z * z);
                Wsum += k.poly6(float(r * r));
                if (r > 0) G += -z * double(k.spikyDerivative(float(r))) * (-z) / r;
            }
    // dW(x_i - x_j)/dz_i = W'(r) (z_i - z_j)/r = W'(r) (-z)/r; times p_j = z.
    G = -G;  // W' < 0: make G positive
    return float(2.0 / (G / Wsum));
}

WcsphSolver::WcsphSolver(const SimParams& params, ParticleFrame initial, uint32_t nextId)
    : params_(params),
      scene_(params),
      kern_(params.kernelRadius()),
      grid_(expanded(params.domain, params.kernelRadius()), params.kernelRadius()),
      ghostGrid_(expanded(params.domain, params.kernelRadius()), params.kernelRadius()),
      p_(std::move(initial)) {
    if (params_.fluids.empty()) throw std::invalid_argument("WcsphSolver: no fluids");
    if (params_.fluids.size() > 255) throw std::invalid_argument("WcsphSolver: more than 255 fluids");
    const bool multi = params_.fluids.size() > 1;
    if (multi && p_.fluid.size() != p_.size())
        throw std::invalid_argument("WcsphSolver: several fluids but no per-particle fluid index");
    if (!multi) p_.fluid.clear();
    for (const auto& f : params_.fluids) {
        mass_.push_back(latticeParticleMass(f.restDensity, params_.particleSpacing, kern_.h));
        restDensity_.push_back(f.restDensity);
        stiffness_.push_back(f.stiffness);
        viscosity_.push_back(f.viscosity);
        soundSpeedMax_ = std::max(soundSpeedMax_, std::sqrt(f.stiffness));
        kinematicViscosityMax_ = std::max(kinematicViscosityMax_, f.viscosity / f.restDensity);
        anyViscosity_ = anyViscosity_ || f.viscosity > 0.f;
    }
    pressureScale_ = latticePressureGradientScale(params_.particleSpacing, kern_.h);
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
    // Fluid placed inside a collider (a fill box around an obstacle) is
    // removed, not shot out of it; the first frame's log counts it.
    counts_.removedInCollider = scene_.removeInsideColliders(p_, p_.timeSeconds);
}

double WcsphSolver::bytesPerParticle() const {
    const double n = double(std::max<std::size_t>(p_.size(), 1));
    auto frameBytes = [](const ParticleFrame& f) {
        return (f.px.capacity() + f.py.capacity() + f.pz.capacity() + f.vx.capacity() + f.vy.capacity() +
                f.vz.capacity() + f.density.capacity() + f.pressure.capacity()) * 4.0 +
               f.id.capacity() * 4.0 + f.fluid.capacity() + f.death.capacity() * 4.0;
    };
    const double bytes = frameBytes(p_) + frameBytes(g_) + (ax_.capacity() + ay_.capacity() + az_.capacity()) * 4.0 +
                         idScratch_.capacity() * 4.0 + fluidScratch_.capacity() + grid_.bytesHeld() +
                         ghostGrid_.bytesHeld();
    return bytes / n;
}

bool WcsphSolver::nearWall(float x, float y, float z) const {
    const Box3& d = params_.domain;
    const float h = kern_.h;
    if (open_)
        return (wallClosed(0) && x - d.min[0] < h) || (wallClosed(1) && d.max[0] - x < h) ||
               (wallClosed(2) && y - d.min[1] < h) || (wallClosed(3) && d.max[1] - y < h) ||
               (wallClosed(4) && z - d.min[2] < h) || (wallClosed(5) && d.max[2] - z < h);
    return x - d.min[0] < h || d.max[0] - x < h || y - d.min[1] < h || d.max[1] - y < h || z - d.min[2] < h ||
           d.max[2] - z < h;
}

void WcsphSolver::sortByCell() {
    // Density and pressure are not permuted: they are valid only for an
    // order that has not changed since they were computed.
    if (sorted_) return;
    const auto t0 = Clock::now();
    const std::size_t n = p_.size();
    grid_.build(p_.px.data(), p_.py.data(), p_.pz.data(), n);
    const auto& perm = grid_.perm();
    // The acceleration arrays are dead between substeps: use them as scratch.
    applyPermutation(p_.px, perm, ax_);
    applyPermutation(p_.py, perm, ax_);
    applyPermutation(p_.pz, perm, ax_);
    applyPermutation(p_.vx, perm, ax_);
    applyPermutation(p_.vy, perm, ax_);
    applyPermutation(p_.vz, perm, ax_);
    applyPermutation(p_.id, perm, idScratch_);
    if (!p_.fluid.empty()) applyPermutation(p_.fluid, perm, fluidScratch_);
    if (!p_.death.empty()) applyPermutation(p_.death, perm, ax_);
    ax_.resize(n);
    ay_.resize(n);
    az_.resize(n);
    buildCellRuns();
    if (params_.solver.wallGhosts) buildGhosts();
    sorted_ = true;
    densityValid_ = false;
    phases_.sort += since(t0);
}

void WcsphSolver::buildGhosts() {
    // Images of particle i: reflect in (or, on a periodic axis, shift across)
    // every subset of the faces within h, except the empty subset. Counted per block, prefix-summed over blocks,
    // then filled, so the image order is fixed whatever the thread count.
    const std::size_t n = p_.size();
    const std::size_t blocks = (n + kGhostBlock - 1) / kGhostBlock;
    const Box3& d = params_.domain;
    const float h = kern_.h;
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
            // Images sit at least half a spacing behind the wall (where the
            // lattice puts them at rest), so a particle pressed onto the wall
            // never meets its own image at r = 0 and is pushed back out.
            if (wallClosed(2 * a) && pos[a] - d.min[a] < h)
                face[a][c] = 2 * a, mirror[a][c++] = std::min(2.f * d.min[a] - pos[a], d.min[a] - halfS);
            if (wallClosed(2 * a + 1) && d.max[a] - pos[a] < h)
                face[a][c] = 2 * a + 1, mirror[a][c++] = std::max(2.f * d.max[a] - pos[a], d.max[a] + halfS);
            count[a] = c;
        }
    };
    const uint8_t noSlip = params_.scene.noSlipFaces;
    const bool freeSlipOnly = noSlip == 0 && periodic == 0;
    const auto& wallV = params_.scene.wallVelocity;
    // Image velocity: free slip reverses the normal component; no slip
    // reflects the whole velocity about the wall's (2 u_wall - v), so the
    // viscous sum sees the wall's velocity at the wall; a periodic copy
    // keeps it. Corners compose the walls in axis order.
    auto reflect = [&](float v[3], int f) {  // one axis's image: f = face, or 6, or -1
        if (f < 0 || f == 6) return;
        if ((noSlip >> f) & 1) {
            for (int q = 0; q < 3; ++q) v[q] = 2.f * wallV[std::size_t(f)][std::size_t(q)] - v[q];
        } else {
            v[f / 2] = -v[f / 2];
        }
    };
    std::vector<std::size_t> offset(blocks + 1, 0);
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        std::size_t c = 0;
        for (std::size_t i = b * kGhostBlock, e = std::min(n, i + kGhostBlock); i < e; ++i) {
            if (!nearWall(p_.px[i], p_.py[i], p_.pz[i])) continue;
            float m[3][3];
            int k[3], fc[3][3];
            options(i, m, k, fc);
            c += std::size_t(k[0] * k[1] * k[2] - 1);
        }
        offset[b + 1] = c;
    });
    for (std::size_t b = 0; b < blocks; ++b) offset[b + 1] += offset[b];
    const bool multi = !p_.fluid.empty();
    g_.fluid.clear();
    g_.pressure.assign(1, 0.f);  // mark as in use so resize() sizes it
    if (multi) g_.fluid.assign(1, 0);
    g_.resize(offset[blocks]);
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        std::size_t o = offset[b];
        for (std::size_t i = b * kGhostBlock, e = std::min(n, i + kGhostBlock); i < e; ++i) {
            if (!nearWall(p_.px[i], p_.py[i], p_.pz[i])) continue;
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
                        if (freeSlipOnly) {  // the common case: reflected components reverse
                            g_.vx[o] = a ? -v[0] : v[0];
                            g_.vy[o] = bb ? -v[1] : v[1];
                            g_.vz[o] = c ? -v[2] : v[2];
                        } else {
                            float w[3] = {v[0], v[1], v[2]};
                            reflect(w, fc[0][a]);
                            reflect(w, fc[1][bb]);
                            reflect(w, fc[2][c]);
                            g_.vx[o] = w[0];
                            g_.vy[o] = w[1];
                            g_.vz[o] = w[2];
                        }
                        g_.id[o] = uint32_t(i);
                        if (multi) g_.fluid[o] = p_.fluid[i];
                        ++o;
                    }
        }
    });
    ghostGrid_.build(g_.px.data(), g_.py.data(), g_.pz.data(), g_.size());
    const auto& perm = ghostGrid_.perm();
    applyPermutation(g_.px, perm, g_.density);
    applyPermutation(g_.py, perm, g_.density);
    applyPermutation(g_.pz, perm, g_.density);
    applyPermutation(g_.vx, perm, g_.density);
    applyPermutation(g_.vy, perm, g_.density);
    applyPermutation(g_.vz, perm, g_.density);
    applyPermutation(g_.id, perm, idScratch_);
    if (multi) applyPermutation(g_.fluid, perm, fluidScratch_);
    g_.density.resize(g_.size());
}

template <bool kForces, class PerParticle>
void WcsphSolver::forEachCell(PerParticle&& body) {
    const View real = viewOf(p_), img = viewOf(g_);
    const float* mass = mass_.data();
    const float* mu = viscosity_.data();
    const bool ghosts = params_.solver.wallGhosts && !g_.empty();
    const float h2 = kern_.h2;
    const std::size_t cells = cellRuns_.size() - 1;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 16), [&](const auto& r) {
        CellCandidates& c = candidates_.local();
        for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
            const uint32_t s = cellRuns_[ci], e = cellRuns_[ci + 1];
            const uint32_t key = grid_.keyOf(real.x[s], real.y[s], real.z[s]);
            CellBox box;
            grid_.cellBounds(key, box.lo, box.hi);
            c.n = 0;
            grid_.forEachNeighborRange(key, [&](uint32_t b, uint32_t en) {
                gather<kForces>(c, real, b, en, box, h2, mass, mu);
            });
            if (ghosts && boxNearWall(box))
                ghostGrid_.forEachNeighborRange(key, [&](uint32_t b, uint32_t en) {
                    gather<kForces>(c, img, b, en, box, h2, mass, mu);
                });
            for (uint32_t i = s; i < e; ++i) body(i, c);
        }
    });
}

void WcsphSolver::buildCellRuns() {
    // Start index of every occupied cell in the sorted order (+ end).
    cellRuns_.clear();
    const std::size_t n = p_.size();
    uint32_t prev = ~0u;
    for (std::size_t i = 0; i < n; ++i) {
        const uint32_t k = grid_.keyOf(p_.px[i], p_.py[i], p_.pz[i]);
        if (k != prev) cellRuns_.push_back(uint32_t(i));
        prev = k;
    }
    cellRuns_.push_back(uint32_t(n));
}

bool WcsphSolver::boxNearWall(const CellBox& b) const {
    const Box3& d = params_.domain;
    const float h = kern_.h;
    for (int a = 0; a < 3; ++a)
        if ((wallClosed(2 * a) && b.lo[a] - d.min[a] < h) || (wallClosed(2 * a + 1) && d.max[a] - b.hi[a] < h))
            return true;
    return false;
}

void WcsphSolver::densityPass() {
    const float h2 = kern_.h2;
    const bool clamp = params_.solver.negativePressure == NegativePressure::Clamp;
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    forEachCell<false>([&](uint32_t i, const CellCandidates& c) {
        const float rho = kern_.poly6Coef * densitySum(c, p_.px[i], p_.py[i], p_.pz[i], h2);
        const int f = fl ? fl[i] : 0;
        p_.density[i] = rho;
        const float pr = stiffness_[f] * (rho - restDensity_[f]);
        p_.pressure[i] = clamp ? std::max(pr, 0.f) : pr;
    });
    if (params_.solver.wallGhosts && !g_.empty())  // an image carries its source's density and pressure
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, g_.size(), kGrain), [&](const auto& r) {
            for (std::size_t k = r.begin(); k != r.end(); ++k) {
                g_.density[k] = p_.density[g_.id[k]];
                g_.pressure[k] = p_.pressure[g_.id[k]];
            }
        });
}

void WcsphSolver::computeDensity() {
    if (densityValid_) return;
    const auto t0 = Clock::now();
    densityPass();
    densityValid_ = true;
    phases_.density += since(t0);
}

template <bool kMulti>
void WcsphSolver::forcePass() {
    const float* mu = viscosity_.data();
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    PairConst k;
    k.h = kern_.h;
    k.h2 = kern_.h2;
    k.cP = 0.5f * kern_.spikyGradCoef * pressureScale_;
    k.cV = kern_.viscLapCoef;
    k.cAV = float(2.0 * params_.solver.artificialViscosity * soundSpeedMax_ * kern_.h) * kern_.spikyGradCoef;
    k.eps2 = 0.01f * kern_.h2;
    const auto gt = scene_.uniformAcceleration(p_.timeSeconds);  // gravity + keyframed accelerations
    const float g[3] = {gt[0], gt[1], gt[2]};
    auto run = [&]<bool kVisc, bool kAV>() {
        forEachCell<true>([&](uint32_t i, const CellCandidates& c) {
            const ParticleI pi{p_.px[i], p_.py[i], p_.pz[i],          p_.vx[i],         p_.vy[i],
                               p_.vz[i], p_.pressure[i], mu[fl ? fl[i] : 0], p_.density[i]};
            float f[3];
            forceSum<kMulti, kVisc, kAV>(c, pi, k, f);
            const float invRho = 1.f / pi.rho;
            ax_[i] = f[0] * invRho + g[0];
            ay_[i] = f[1] * invRho + g[1];
            az_[i] = f[2] * invRho + g[2];
        });
    };
    const bool av = params_.solver.artificialViscosity > 0;
    if (anyViscosity_) {
        if (av) run.template operator()<true, true>();
        else run.template operator()<true, false>();
    } else {
        if (av) run.template operator()<false, true>();
        else run.template operator()<false, false>();
    }
}

void WcsphSolver::computeForces() {
    const auto t0 = Clock::now();
    if (p_.fluid.empty()) forcePass<false>();
    else forcePass<true>();
    scene_.addFieldAccelerations(p_, p_.timeSeconds, ax_.data(), ay_.data(), az_.data());
    const std::size_t n = p_.size();
    maxAccel_ = std::sqrt(parallelMax(n, [&](std::size_t i) {
        return ax_[i] * ax_[i] + ay_[i] * ay_[i] + az_[i] * az_[i];
    }));
    maxSpeed_ = std::sqrt(parallelMax(n, [&](std::size_t i) {
        return p_.vx[i] * p_.vx[i] + p_.vy[i] * p_.vy[i] + p_.vz[i] * p_.vz[i];
    }));
    phases_.forces += since(t0);
}

double WcsphSolver::chooseDt(double remaining) const {
    const double h = kern_.h;
    double dt = params_.solver.cfl * h / (double(soundSpeedMax_) + maxSpeed_);
    if (maxAccel_ > 0) dt = std::min(dt, params_.solver.forceFactor * std::sqrt(h / maxAccel_));
    // Explicit viscosity is stable while dt * lambda_max <= 2, with
    // lambda_max <= 2 nu sum_j V_j lap W = 2 nu * 15 / h^2 for this kernel.
    if (kinematicViscosityMax_ > 0)
        dt = std::min(dt, params_.solver.viscousFactor * h * h / (15.0 * kinematicViscosityMax_));
    // Land exactly on the frame boundary without leaving a sliver step.
    if (dt >= remaining) return remaining;
    if (2 * dt > remaining) return 0.5 * remaining;
    return dt;
}

bool WcsphSolver::integrate(float dt) {
    const auto t0 = Clock::now();
    const Box3& dom = params_.domain;
    const float e = params_.solver.restitution;
    const uint8_t periodic = params_.scene.periodicAxes;
    float* pos[3] = {p_.px.data(), p_.py.data(), p_.pz.data()};
    float* vel[3] = {p_.vx.data(), p_.vy.data(), p_.vz.data()};
    const float* acc[3] = {ax_.data(), ay_.data(), az_.data()};
    const float bad = parallelMax(p_.size(), [&](std::size_t i) {
        float nonFinite = 0.f;
        for (int a = 0; a < 3; ++a) {
            float v = vel[a][i] + dt * acc[a][i];
            float x = pos[a][i] + dt * v;
            // Seed 3.4: a collision reflects the velocity component normal to
            // the wall (scaled by the restitution); the particle goes back
            // onto the wall.
            // Open faces let the particle out (SceneDynamics::removeDead);
            // periodic axes wrap it round.
            if ((periodic >> a) & 1) {
                const float L = dom.max[a] - dom.min[a];
                if (x < dom.min[a]) x += L;
                else if (x >= dom.max[a]) x -= L;
            } else if (x < dom.min[a] && wallClosed(2 * a)) {
                x = dom.min[a];
                if (v < 0.f) v = -e * v;
            } else if (x > dom.max[a] && wallClosed(2 * a + 1)) {
                x = dom.max[a];
                if (v > 0.f) v = -e * v;
            }
            if (!std::isfinite(x) || !std::isfinite(v)) nonFinite = 1.f;
            pos[a][i] = x;
            vel[a][i] = v;
        }
        return nonFinite;
    });
    densityValid_ = false;
    sorted_ = false;
    phases_.integrate += since(t0);
    return bad == 0.f;
}

void WcsphSolver::measureDensityError(FrameStats& s) const {
    const std::size_t n = p_.size();
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    auto err = [&](std::size_t i) { return p_.density[i] / restDensity_[fl ? fl[i] : 0] - 1.f; };
    s.maxDensityError = n ? tbb::parallel_reduce(
                                tbb::blocked_range<std::size_t>(0, n, kGrain), -1e30f,
                                [&](const auto& r, float m) {
                                    for (std::size_t i = r.begin(); i != r.end(); ++i) m = std::max(m, err(i));
                                    return m;
                                },
                                [](float a, float b) { return std::max(a, b); })
                          : 0.0;
    double sum = 0;  // serial: a fixed summation order keeps logs reproducible
    for (std::size_t i = 0; i < n; ++i) sum += std::fabs(err(i));
    s.meanDensityError = n ? sum / double(n) : 0.0;
}

FrameStats WcsphSolver::advanceTo(double endSeconds, int frame) {
    FrameStats s;
    phases_ = {};
    int sub = 0;
    const bool stretch = params_.solver.stretchSubsteps;
    const double minDt = (endSeconds - p_.timeSeconds) / params_.solver.maxSubsteps;
    while (p_.timeSeconds < endSeconds) {
        if (sub >= params_.solver.maxSubsteps + (stretch ? 2 : 0))  // (+2: rounding of the last steps)
            throw SimulationError(fmt::format("frame {}: needed more than max_substeps = {} substeps (t = {:.6g} s "
                                              "of {:.6g} s); raise solver.max_substeps or soften the fluid",
                                              frame, params_.solver.maxSubsteps, p_.timeSeconds, endSeconds),
                                  frame, sub);
        sortByCell();
        computeDensity();
        computeForces();
        const double remaining = endSeconds - p_.timeSeconds;
        double dt = chooseDt(remaining);
        if (stretch && dt < minDt && dt < remaining) {
            const double stable = dt;
            dt = std::min(minDt, remaining);
            ++s.stretchedSubsteps;
            s.maxStretch = std::max(s.maxStretch, dt / stable);
        }
        if (!integrate(float(dt)))
            throw SimulationError(fmt::format("frame {} substep {}: particle state became non-finite (NaN/inf) at "
                                              "t = {:.6g} s, dt = {:.3g} s; consider a smaller solver.cfl or a "
                                              "softer stiffness",
                                              frame, sub, p_.timeSeconds, dt),
                                  frame, sub);
        const double t0 = p_.timeSeconds;
        p_.timeSeconds = (dt == remaining) ? endSeconds : p_.timeSeconds + dt;
        if (scene_.hasColliders() || scene_.hasEmitters() || open_ || !p_.death.empty()) {
            const auto ts = Clock::now();
            counts_.collisions += scene_.collide(p_, t0, p_.timeSeconds);
            counts_.emitted += scene_.emit(p_, t0, p_.timeSeconds, nextId_);
            scene_.removeDead(p_, p_.timeSeconds, counts_);
            phases_.integrate += since(ts);
        }
        s.minDtSeconds = std::min(s.minDtSeconds, dt);
        s.maxDtSeconds = std::max(s.maxDtSeconds, dt);
        ++sub;
    }
    // Make density and pressure match the frame's positions (reused by the
    // next substep, so this costs nothing extra over a run).
    sortByCell();
    computeDensity();
    p_.frame = frame;
    s.substeps = sub;
    if (sub == 0) s.minDtSeconds = 0;
    s.maxSpeed = std::sqrt(parallelMax(p_.size(), [&](std::size_t i) {
        return p_.vx[i] * p_.vx[i] + p_.vy[i] * p_.vy[i] + p_.vz[i] * p_.vz[i];
    }));
    measureDensityError(s);
    s.phases = phases_;
    s.scene = counts_;
    counts_ = {};
    return s;
}

std::unique_ptr<FluidSolver> makeSolver(const SimParams& params, ParticleFrame initial, uint32_t nextId) {
    if (params.solver.method == "wcsph") return std::make_unique<WcsphSolver>(params, std::move(initial), nextId);
    throw std::invalid_argument("unknown solver method '" + params.solver.method + "' (expected: wcsph)");
}

} // namespace sphfx
