#include "dfsph.h"

#include <tbb/parallel_for.h>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <numbers>
#include <fmt/format.h>
#include <stdexcept>
#include <vector>

namespace sphfx {

using dfsph_internal::Cand;
using dfsph_internal::kImage;
using dfsph_internal::Near;
using dfsph_internal::NearArena;
using dfsph_internal::NearRange;

namespace {
constexpr float kWarmStart = 0.5f;  // share of the previous step's kappa a solve starts from (1 overshoots)
// Jacobi relaxation: 0.5 at most (1 diverges: the diagonal is not dominant),
// less where the lattice's spectrum needs it (latticeJacobiLambda).
constexpr double kOmegaMax = 0.5;
constexpr double kOmegaLambda = 1.5;  // omega lambda_max kept at most this (it must stay below 2)

/// Mass that makes a particle of the full cubic lattice sum (with the cubic
/// spline) to exactly the rest density.
float cubicLatticeMass(float restDensity, float spacing, const CubicKernel& k) {
    const int n = int(std::ceil(k.h / spacing)) + 1;
    double sum = 0;
    for (int a = -n; a <= n; ++a)
        for (int b = -n; b <= n; ++b)
            for (int c = -n; c <= n; ++c)
                sum += k.W(float(spacing * std::sqrt(double(a * a + b * b + c * c))));
    return float(restDensity / sum);
}

/// sum over the full lattice of |grad W|^2 (times m^2: the Jacobi diagonal
/// of an interior particle), and the number of neighbours within h.
void latticeGradSums(float spacing, const CubicKernel& k, double& grad2, int& neighbours) {
    const int n = int(std::ceil(k.h / spacing)) + 1;
    grad2 = 0;
    neighbours = 0;
    for (int a = -n; a <= n; ++a)
        for (int b = -n; b <= n; ++b)
            for (int c = -n; c <= n; ++c) {
                const double r = spacing * std::sqrt(double(a * a + b * b + c * c));
                if (r >= k.h) continue;
                ++neighbours;
                const double g = double(k.dWdrOverR(float(r))) * r;
                grad2 += g * g;
            }
}

/// The largest eigenvalue of the Jacobi iteration's D^-1 A on the full cubic
/// lattice. A pressure wave kappa_j = exp(i k.x_j) gives a_i = i S(k)
/// exp(i k.x_i) with S(k) = sum_j sin(k.r_j) m grad W(r_j) (the cosines cancel:
/// grad W is odd), and (A kappa)_i = -dt^2 |S(k)|^2 exp(i k.x_i); the diagonal
/// is dt^2 sum_j |m grad W(r_j)|^2 (sum_j grad W = 0 on the full lattice), so
/// lambda(k) = |S(k)|^2 / sum_j |grad W(r_j)|^2. Relaxed Jacobi converges while
/// omega lambda_max < 2. Searched on a 17^3 grid of wave vectors over the
/// positive octant of the Brillouin zone (the symbol is even in each
/// component): 2.815 at h = 2 s (omega 0.5: 1.41), 4.376 at 2.5 s, 7.467 at
/// 3 s, 17.58 at 4 s (an independent script gave the same), where omega 0.5 diverged (a resting pool at h = 2.5 s reached
/// 8.9 m/s in its second frame).
double latticeJacobiLambda(float spacing, const CubicKernel& k) {
    const int n = int(std::ceil(k.h / spacing)) + 1;
    std::vector<std::array<double, 6>> nb;  // offset, grad W
    double den = 0;
    for (int a = -n; a <= n; ++a)
        for (int b = -n; b <= n; ++b)
            for (int c = -n; c <= n; ++c) {
                const double r = spacing * std::sqrt(double(a * a + b * b + c * c));
                if (r <= 0 || r >= k.h) continue;
                const double g = k.dWdrOverR(float(r));
                nb.push_back({double(a), double(b), double(c), g * a * spacing, g * b * spacing, g * c * spacing});
                den += g * g * r * r;
            }
    constexpr int kSteps = 16;
    double best = 0;
    for (int u = 0; u <= kSteps; ++u)
        for (int v = 0; v <= kSteps; ++v)
            for (int w = 0; w <= kSteps; ++w) {
                const double kx = std::numbers::pi * u / kSteps, ky = std::numbers::pi * v / kSteps,
                             kz = std::numbers::pi * w / kSteps;  // times 1/s; the offsets are in spacings
                double sx = 0, sy = 0, sz = 0;
                for (const auto& e : nb) {
                    const double sn = std::sin(kx * e[0] + ky * e[1] + kz * e[2]);
                    sx += sn * e[3], sy += sn * e[4], sz += sn * e[5];
                }
                best = std::max(best, (sx * sx + sy * sy + sz * sz) / den);
            }
    return best;
}

/// sum over u < n of term(u) in four interleaved partial sums, added as
/// (s0 + s1) + (s2 + s3): four independent chains of additions instead of
/// one whose every step waits for the previous. The order depends on n
/// only (never on threads).
template <class V, class F>
inline V interleavedSum(uint32_t n, F&& term) {
    V a{}, b{}, c{}, d{};
    uint32_t u = 0;
    for (; u + 4 <= n; u += 4) {
        a += term(u);
        b += term(u + 1);
        c += term(u + 2);
        d += term(u + 3);
    }
    for (; u < n; ++u) a += term(u);
    return (a + b) + (c + d);
}
struct Sum3 {
    float x = 0, y = 0, z = 0;
    Sum3& operator+=(const Sum3& o) {
        x += o.x, y += o.y, z += o.z;
        return *this;
    }
    friend Sum3 operator+(Sum3 a, const Sum3& b) { return a += b; }
};

/// f(j, dx, dy, dz, r) for each of the n candidates within h of (x, y, z)
/// (positions X, Y, Z; d = x_i - x_j).
template <class F>
inline void forNear(const float* X, const float* Y, const float* Z, std::size_t n, float x, float y, float z,
                    float h2, F&& f) {
    for (std::size_t j = 0; j < n; ++j) {
        const float dx = x - X[j], dy = y - Y[j], dz = z - Z[j];
        const float r2 = dx * dx + dy * dy + dz * dz;
        if (r2 < h2) f(j, dx, dy, dz, std::sqrt(r2));
    }
}
/// The candidates j < n (a multiple of 16) with keep[j] = 1 as entries
/// {id[j], g[j]} in candidate order into out and their r[j] into outR
/// (room for n each); returns how
/// many, and sets `images` if one of them is an image (kImage). With
/// AVX-512 16 at a time (compress): read one by one right after the vector
/// loop's stores, the flags stalled on store forwarding (a third of the
/// density pass); else one at a time.
inline std::size_t compactNear(const uint32_t* id, const float* g, const float* r, const uint32_t* keep,
                               std::size_t n, Near* out, float* outR, bool& images) {
    std::size_t kept = 0;
#if defined(__AVX512F__)
    static_assert(sizeof(Near) == 8);
    const __m512i lo = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
    const __m512i hi = _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
    const __m512i image = _mm512_set1_epi32(int(kImage));
    __mmask16 any = 0;
    for (std::size_t j = 0; j < n; j += 16) {
        const __m512i kv = _mm512_loadu_si512(keep + j), idv = _mm512_loadu_si512(id + j);
        const __mmask16 k = _mm512_test_epi32_mask(kv, kv);
        any |= _mm512_mask_test_epi32_mask(k, idv, image);
        const __m512i iv = _mm512_maskz_compress_epi32(k, idv);
        const __m512i gv = _mm512_maskz_compress_epi32(k, _mm512_castps_si512(_mm512_loadu_ps(g + j)));
        _mm512_storeu_si512(out + kept, _mm512_permutex2var_epi32(iv, lo, gv));
        _mm512_storeu_si512(out + kept + 8, _mm512_permutex2var_epi32(iv, hi, gv));
        _mm512_storeu_ps(outR + kept, _mm512_maskz_compress_ps(k, _mm512_loadu_ps(r + j)));
        kept += std::size_t(std::popcount(unsigned(k)));
    }
    images = images || any != 0;
#else
    uint32_t ids = 0;
    for (std::size_t j = 0; j < n; ++j) {
        out[kept] = {id[j], g[j]};
        outR[kept] = r[j];
        ids |= id[j] & (0u - keep[j]);
        kept += keep[j];
    }
    images = images || (ids & kImage) != 0;
#endif
    return kept;
}

/// The solid candidates of a cell.
template <class F>
inline void solidNear(const Cand& c, float x, float y, float z, float h2, F&& f) {
    forNear(c.bx.data(), c.by.data(), c.bz.data(), c.nb, x, y, z, h2, f);
}
} // namespace

DfsphSolver::DfsphSolver(const SimParams& params, ParticleFrame initial, uint32_t nextId, Comm* comm)
    : SphCore(params, std::move(initial), nextId, kStateArrays, "DfsphSolver", comm),
      kern_(params.kernelRadius()),
      visc_(params.kernelRadius()) {
    for (const auto& f : params_.fluids) {
        mass_.push_back(cubicLatticeMass(f.restDensity, params_.particleSpacing, kern_));
        viscosity_.push_back(f.viscosity);
        kinematicViscosityMax_ = std::max(kinematicViscosityMax_, f.viscosity / f.restDensity);
        anyViscosity_ = anyViscosity_ || f.viscosity > 0.f;
    }
    latticeVolume_ = mass_[0] / params_.fluids[0].restDensity;
    accelerationsPending_ = false;
    keepImageFaces_ = true;  // images read kappa, accelerations and velocities of their sources
    double g2;
    latticeGradSums(params_.particleSpacing, kern_, g2, fullNeighbours_);
    // Below this diagonal a particle has (next to) no neighbours: no pressure.
    const float m = *std::min_element(mass_.begin(), mass_.end());
    alphaMin_ = float(1e-5 * double(m) * m * g2);
    omega_ = float(dfsphJacobiOmega(params_.solver.kernelRatio));
}

double dfsphJacobiOmega(double kernelRatio) {
    // in units of the spacing: lambda depends on h / s only
    return std::min(kOmegaMax, kOmegaLambda / latticeJacobiLambda(1.f, CubicKernel(float(kernelRatio))));
}

double DfsphSolver::solverBytes() const {
    std::size_t f = 0;
    for (const auto* a : {&alpha_, &rate_, &source_, &change_, &kappa_, &kappaV_, &anx_, &any_, &anz_}) f += a->capacity();
    std::size_t entries = 0;  // the recorded neighbours
    std::size_t distances = 0;
    for (const NearArena& a : arenas_) {
        entries += a.fluid.capacity() + a.solid.capacity();
        distances += a.fluidR.capacity() + a.solidR.capacity();
    }
    return f * 4.0 + near_.capacity() * double(sizeof(NearRange)) + entries * double(sizeof(Near)) +
           distances * 4.0;
}

template <class Body>
void DfsphSolver::forEach(Body&& body) {
    const float h2 = kern_.h2;
    const float vol = latticeVolume_;
    const float* mass = mass_.data();
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    const uint8_t* gfl = g_.fluid.empty() ? nullptr : g_.fluid.data();
    forEachCell(
        candidates_, true, true,
        [&](Cand& c, Source src, uint32_t b, uint32_t e, const CellBox& box) {
            if (src == Source::Boundary) {
                c.reserveBoundary(c.nb + (e - b));
                std::size_t k = c.nb;
                for (uint32_t j = b; j < e; ++j) {
                    c.bx[k] = b_.x[j];
                    c.by[k] = b_.y[j];
                    c.bz[k] = b_.z[j];
                    c.bv[k] = b_.frac[j] * vol;
                    c.bid[k] = j;
                    c.bq0[k] = b_.vx[j];
                    c.bq1[k] = b_.vy[j];
                    c.bq2[k] = b_.vz[j];
                    k += box.dist2(b_.x[j], b_.y[j], b_.z[j]) < h2 ? 1 : 0;
                }
                c.nb = k;
                return;
            }
            const bool img = src == Source::Image;
            const ParticleFrame& f = img ? g_ : p_;
            const uint8_t* ff = img ? gfl : fl;
            c.reserve(c.n + (e - b));
            std::size_t k = c.n;
            for (uint32_t j = b; j < e; ++j) {
                const float px = f.px[j], py = f.py[j], pz = f.pz[j];
                const int fj = ff ? ff[j] : 0;
                c.x[k] = px;
                c.y[k] = py;
                c.z[k] = pz;
                c.m[k] = mass[fj];
                c.id[k] = img ? kImage | j : j;
                c.q0[k] = f.vx[j];
                c.q1[k] = f.vy[j];
                c.q2[k] = f.vz[j];
                k += box.dist2(px, py, pz) < h2 ? 1 : 0;
            }
            c.n = k;
        },
        body);
}

/// What a recorded neighbour carries: a particle's values, or an image's
/// (its own position and velocity, its source's density, kappa and
/// acceleration, mirrored as the image is).
struct DfsphSolver::Neighbour {
    struct At {
        const ParticleFrame* f;  // the particles or the images
        uint32_t q;              // index in f
        uint32_t s;              // the source particle
        bool image;
    };
    const DfsphSolver& d;
    const uint8_t* fl;
    const uint8_t* gfl;
    explicit Neighbour(const DfsphSolver& solver)
        : d(solver),
          fl(solver.p_.fluid.empty() ? nullptr : solver.p_.fluid.data()),
          gfl(solver.g_.fluid.empty() ? nullptr : solver.g_.fluid.data()) {}
    /// kPlain: the entry is known to be a particle (NearRange::plain).
    template <bool kPlain>
    At at(uint32_t j) const {
        if constexpr (!kPlain)
            if (j & kImage) {
                const uint32_t q = j & ~kImage;
                return {&d.g_, q, d.g_.id[q], true};
            }
        return {&d.p_, j, j, false};
    }
    int fluid(const At& a) const {
        const uint8_t* ff = a.image ? gfl : fl;
        return ff ? ff[a.q] : 0;
    }
    template <bool kPlain>
    float mass(const At& a) const {
        if constexpr (kPlain) return d.mass_[0];  // one fluid
        else return d.mass_[fluid(a)];
    }
    float volume(uint32_t b) const { return d.b_.frac[b] * d.latticeVolume_; }
    /// x_i - x_j as the density pass computed it (positions have not moved
    /// since; the lists keep only dW/dr / r), to a neighbour and to a sample.
    struct Offset {
        float x, y, z;
    };
    Offset offset(const At& j, float xi, float yi, float zi) const {
        return {xi - j.f->px[j.q], yi - j.f->py[j.q], zi - j.f->pz[j.q]};
    }
    Offset solidOffset(uint32_t b, float xi, float yi, float zi) const {
        return {xi - d.b_.x[b], yi - d.b_.y[b], zi - d.b_.z[b]};
    }
};

template <class Body>
void DfsphSolver::forEachNear(Body&& body) {
    const std::size_t n = p_.size();
    // The lists hold while the density does: until the next sort or move.
    if (!densityValid_ || near_.size() != n)
        throw std::logic_error("DfsphSolver: neighbour lists used after the particles moved, before a density pass");
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 256), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            const NearRange& q = near_[i];
            if (q.arena == UINT32_MAX) continue;  // another rank's (halo)
            const NearArena& a = *arenaOf_[q.arena];
            const Near* f = a.fluid.data() + q.fluidBegin;
            const Near* b = a.solid.data() + q.solidBegin;
            const float* fr = a.fluidR.data() + q.fluidBegin;
            const float* br = a.solidR.data() + q.solidBegin;
            if (q.plain) body(std::true_type{}, uint32_t(i), f, uint32_t(q.fluidCount), b, q.solidCount, fr, br);
            else body(std::false_type{}, uint32_t(i), f, uint32_t(q.fluidCount), b, q.solidCount, fr, br);
        }
    });
}

void DfsphSolver::densityPass() {
    const std::size_t n = p_.size();
    for (auto* a : {&alpha_, &rate_}) a->resize(n);
    // Record every neighbour (the later passes of the substep and every
    // Jacobi iteration read these instead of gathering again).
    for (NearArena& a : arenas_) a.fluid.clear(), a.solid.clear(), a.fluidR.clear(), a.solidR.clear();
    near_.assign(n, NearRange{});
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    const CubicKernel k = kern_;
    forEach([&](uint32_t i, const Cand& c) {
        NearArena& arena = arenas_.local();
        if (arena.id == UINT32_MAX) arena.id = arenaCount_++;
        // Room for every candidate, grown by an eighth (not doubled: the
        // lists are most of DFSPH's memory, and capacity is kept).
        auto room = [](auto& v, std::size_t more) {
            if (v.capacity() - v.size() < more) v.reserve(v.size() + std::max(more, v.size() / 8));
        };
        room(arena.fluid, c.n);
        room(arena.solid, c.nb);
        room(arena.fluidR, c.n);
        room(arena.solidR, c.nb);
        NearRange& range = near_[i];
        range.arena = arena.id;
        range.fluidBegin = uint32_t(arena.fluid.size());
        range.solidBegin = uint32_t(arena.solid.size());
        const int fi = fl ? fl[i] : 0;
        const float xi = p_.px[i], yi = p_.py[i], zi = p_.pz[i];
        const float vxi = p_.vx[i], vyi = p_.vy[i], vzi = p_.vz[i];
        // Every fluid candidate in one vector loop (padded to whole vectors;
        // a term beyond h is an exact zero), dW/dr / r and "within h" kept
        // per candidate; then the ones within h are recorded in candidate
        // order, without a branch.
        float rho = 0, gx = 0, gy = 0, gz = 0, g2 = 0, div = 0;
        {
            const float *X = c.x.data(), *Y = c.y.data(), *Z = c.z.data(), *M = c.m.data();
            const float *U = c.q0.data(), *V = c.q1.data(), *W = c.q2.data();
            float* G = c.g.data();  // the cell's scratch (this thread's)
            float* R = c.r.data();
            uint32_t* in = c.keep.data();
            const float h2 = k.h2, invH = k.invH, coef = k.coef, gradCoef = k.gradCoef;
#pragma omp simd reduction(+ : rho, gx, gy, gz, g2, div)
            for (std::size_t j = 0; j < c.n; ++j) {
                const float dx = xi - X[j], dy = yi - Y[j], dz = zi - Z[j];
                const float r2 = dx * dx + dy * dy + dz * dz;
                const float r = std::sqrt(r2);
                const float q = r * invH, t = 1.f - q;
                // CubicKernel::W and dWdrOverR, written out: with the two
                // calls inlined here instead the pass ran 1.2-1.4x slower
                // (six alternated runs of bench_solver --scene block)
                const bool within = r2 < h2, support = within && q < 1.f;
                const float wq = q <= 0.5f ? coef * (6.f * q * q * (q - 1.f) + 1.f) : coef * 2.f * t * t * t;
                const float w = support ? wq : 0.f;
                const float dq = q <= 0.5f ? q * (3.f * q - 2.f) : -(1.f - q) * (1.f - q);
                const float d = support && r > 0.f ? gradCoef * dq / r : 0.f;
                G[j] = d;
                R[j] = r;
                in[j] = within ? 1u : 0u;
                const float m = M[j];
                rho += m * w;
                const float wx = d * dx, wy = d * dy, wz = d * dz;
                gx += m * wx;
                gy += m * wy;
                gz += m * wz;
                g2 += m * (wx * wx + wy * wy + wz * wz);
                div += m * ((vxi - U[j]) * wx + (vyi - V[j]) * wy + (vzi - W[j]) * wz);
            }
        }
        bool images = false;
        const std::size_t kept =
            compactNear(c.id.data(), c.g.data(), c.r.data(), c.keep.data(), c.n, c.near.data(), c.nearR.data(), images);
        arena.fluid.insert(arena.fluid.end(), c.near.begin(), c.near.begin() + std::ptrdiff_t(kept));
        arena.fluidR.insert(arena.fluidR.end(), c.nearR.begin(), c.nearR.begin() + std::ptrdiff_t(kept));
        const float rho0 = restDensity_[fi];
        float bx = 0, by = 0, bz = 0;
        solidNear(c, xi, yi, zi, k.h2, [&](std::size_t j, float dx, float dy, float dz, float r) {
            const float V = rho0 * c.bv[j];
            rho += V * k.W(r);
            const float d = k.dWdrOverR(r);
            arena.solid.push_back({c.bid[j], d});
            arena.solidR.push_back(r);
            const float wx = d * dx, wy = d * dy, wz = d * dz;
            bx += V * wx;
            by += V * wy;
            bz += V * wz;
            div += V * ((vxi - c.bq0[j]) * wx + (vyi - c.bq1[j]) * wy + (vzi - c.bq2[j]) * wz);
        });
        p_.density[i] = rho;
        // alpha = (G_f + G_b) . (G_f + 2 G_b) + m_i sum_j m_j |grad W_ij|^2
        const float Gx = gx + bx, Gy = gy + by, Gz = gz + bz;
        alpha_[i] = Gx * (Gx + bx) + Gy * (Gy + by) + Gz * (Gz + bz) + mass_[fi] * g2;
        rate_[i] = div;
        const std::size_t nf = arena.fluid.size() - range.fluidBegin;
        if (nf >= (std::size_t(1) << 31))
            throw std::length_error("DfsphSolver: more than 2^31 neighbours of one particle");
        range.fluidCount = uint32_t(nf);
        range.plain = !fl && !images;
        range.solidCount = uint32_t(arena.solid.size() - range.solidBegin);
    });
    arenaOf_.assign(arenaCount_, nullptr);
    for (NearArena& a : arenas_) {
        if (a.id == UINT32_MAX) continue;
        if (a.fluid.size() > UINT32_MAX || a.solid.size() > UINT32_MAX)
            throw std::length_error("DfsphSolver: more than 2^32 neighbour entries in one thread");
        // Capacity is kept from pass to pass, but the threads' shares of the
        // cells are not: a thread held up by other work records 10 % in one
        // pass and 90 % in the next, and every arena kept room for its
        // largest share (489 bytes per particle in a loaded test run against
        // 384-399 unloaded, over the registry's 460). Room beyond a quarter
        // is given back.
        auto giveBack = [](auto& v) {
            if (v.capacity() > v.size() + v.size() / 4 + 4096) v.shrink_to_fit();
        };
        giveBack(a.fluid), giveBack(a.solid), giveBack(a.fluidR), giveBack(a.solidR);
        arenaOf_[a.id] = &a;
    }
    exchangeHalo({&p_.density});  // several ranks: neighbours read it (viscosity, XSPH)
}

void DfsphSolver::velocitiesChanged() {
    exchangeHalo({&p_.vx, &p_.vy, &p_.vz});
    refreshImageVelocities();
}

void DfsphSolver::computeDensity() {
    if (densityValid_) return;
    const auto t0 = Clock::now();
    densityPass();
    densityValid_ = true;
    phases_.density += since(t0);
}

void DfsphSolver::ratePass() {
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    const Neighbour nb(*this);
    forEachNear([&](auto plain, uint32_t i, const Near* f, uint32_t nf, const Near* b, uint32_t ns, const float*,
                    const float*) {
        constexpr bool kPlain = decltype(plain)::value;
        const float vxi = p_.vx[i], vyi = p_.vy[i], vzi = p_.vz[i];
        const float xi = p_.px[i], yi = p_.py[i], zi = p_.pz[i];
        const float div = interleavedSum<float>(nf, [&](uint32_t u) {
            const Near& e = f[u];
            const Neighbour::At j = nb.template at<kPlain>(e.j);
            const auto [dx, dy, dz] = nb.offset(j, xi, yi, zi);
            const float d = nb.template mass<kPlain>(j) * e.g;
            return d * ((vxi - j.f->vx[j.q]) * dx + (vyi - j.f->vy[j.q]) * dy + (vzi - j.f->vz[j.q]) * dz);
        });
        float bdiv = 0;
        for (uint32_t u = 0; u < ns; ++u) {
            const Near& e = b[u];
            const auto [dx, dy, dz] = nb.solidOffset(e.j, xi, yi, zi);
            const float d = nb.volume(e.j) * e.g;
            bdiv += d * ((vxi - b_.vx[e.j]) * dx + (vyi - b_.vy[e.j]) * dy + (vzi - b_.vz[e.j]) * dz);
        }
        rate_[i] = div + restDensity_[fl ? fl[i] : 0] * bdiv;
    });
}

void DfsphSolver::nonPressurePass() {
    const std::size_t n = p_.size();
    for (auto* a : {&anx_, &any_, &anz_}) a->resize(n);
    const auto gt = scene_.uniformAcceleration(p_.timeSeconds);
    if (!anyViscosity_) {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) anx_[i] = gt[0], any_[i] = gt[1], anz_[i] = gt[2];
        });
    } else {
        // The seed's viscosity: mu sum_j m_j (v_j - v_i)/rho_j lap W_visc / rho_i
        // (mu_ij the mean of the two fluids'); a solid moves with the body.
        const bool multi = !p_.fluid.empty();
        const uint8_t* fl = multi ? p_.fluid.data() : nullptr;
        // (The same kernel radius as the cubic spline's: the recorded neighbours.)
        const float h = visc_.h, cV = visc_.viscLapCoef;
        const Neighbour nb(*this);
        forEachNear([&](auto plain, uint32_t i, const Near* f, uint32_t nf, const Near* b, uint32_t ns,
                        const float* fr, const float* br) {
            constexpr bool kPlain = decltype(plain)::value;
            const int fi = fl ? fl[i] : 0;
            const float vxi = p_.vx[i], vyi = p_.vy[i], vzi = p_.vz[i];
            const float mui = viscosity_[fi];
            const Sum3 sum = interleavedSum<Sum3>(nf, [&](uint32_t u) {
                const Near& e = f[u];
                const Neighbour::At j = nb.template at<kPlain>(e.j);
                const int fj = kPlain ? 0 : nb.fluid(j);
                const float r = fr[u];
                const float muij = multi ? 0.5f * (mui + viscosity_[fj]) : mui;
                const float fv = muij * (mass_[fj] / p_.density[j.s]) * cV * (h - r);
                return Sum3{fv * (j.f->vx[j.q] - vxi), fv * (j.f->vy[j.q] - vyi), fv * (j.f->vz[j.q] - vzi)};
            });
            float sx = sum.x, sy = sum.y, sz = sum.z;
            for (uint32_t u = 0; u < ns; ++u) {
                const Near& e = b[u];
                const float r = br[u];
                const float fv = mui * nb.volume(e.j) * cV * (h - r);
                sx += fv * (b_.vx[e.j] - vxi);
                sy += fv * (b_.vy[e.j] - vyi);
                sz += fv * (b_.vz[e.j] - vzi);
            }
            const float inv = 1.f / p_.density[i];
            anx_[i] = sx * inv + gt[0];
            any_[i] = sy * inv + gt[1];
            anz_[i] = sz * inv + gt[2];
        });
    }
    scene_.addFieldAccelerations(p_, p_.timeSeconds, anx_.data(), any_.data(), anz_.data());
    maxAccel_ = std::sqrt(parallelMax([&](std::size_t i) {
        return anx_[i] * anx_[i] + any_[i] * any_[i] + anz_[i] * anz_[i];
    }));
}

void DfsphSolver::xsphPass(float eps) {
    // Fluid neighbours only (real and images: images mirror their source's
    // velocity as the wall type says, so a free-slip wall keeps its tangential
    // flow); the pair weight 2 m_j / (rho_i + rho_j) is symmetric, so the sum
    // of m v holds. Increments into anx_ (consumed) first: a Jacobi update.
    const CubicKernel k = kern_;
    const Neighbour nb(*this);
    forEachNear([&](auto plain, uint32_t i, const Near* f, uint32_t nf, const Near*, uint32_t, const float* fr,
                    const float*) {
        constexpr bool kPlain = decltype(plain)::value;
        const float vxi = p_.vx[i], vyi = p_.vy[i], vzi = p_.vz[i];
        const float rhoi = p_.density[i];
        const Sum3 sum = interleavedSum<Sum3>(nf, [&](uint32_t u) {
            const Near& e = f[u];
            const Neighbour::At j = nb.template at<kPlain>(e.j);
            const float m = nb.template mass<kPlain>(j);
            const float r = fr[u];
            const float w = 2.f * m / (rhoi + p_.density[j.s]) * k.W(r);
            return Sum3{w * (j.f->vx[j.q] - vxi), w * (j.f->vy[j.q] - vyi), w * (j.f->vz[j.q] - vzi)};
        });
        anx_[i] = eps * sum.x;
        any_[i] = eps * sum.y;
        anz_[i] = eps * sum.z;
    });
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, p_.size(), 1024), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            p_.vx[i] += anx_[i];
            p_.vy[i] += any_[i];
            p_.vz[i] += anz_[i];
        }
    });
    velocitiesChanged();
}

void DfsphSolver::accelPass(std::vector<float>& kappa, bool densitySolve) {
    exchangeHalo({&kappa});
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    // The density solve: a collider's samples carry the pressure of the
    // fluid around them plus the hydrostatic step to each (Adami et al.
    // 2012, as WCSPH's), recomputed from this iteration's kappa: with the
    // mirror rule p_b = p_i a wall carries no pressure gradient, and a
    // column in a collider tank moved at 0.4 m/s (README). The divergence
    // solve keeps p_b = p_i: its kappa is a correction, not a pressure
    // field (interpolating it too changed nothing measurable).
    const bool interpolated = densitySolve && hasBoundary();
    if (interpolated) {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, p_.size(), 1024), [&](const auto& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) p_.pressure[i] = kappa[i] * p_.density[i] * p_.density[i];
        });
        if (hasImages())  // an image carries its source's density and pressure
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, g_.size(), 1024), [&](const auto& r) {
                for (std::size_t q = r.begin(); q != r.end(); ++q) {
                    g_.density[q] = p_.density[g_.id[q]];
                    g_.pressure[q] = p_.pressure[g_.id[q]];
                }
            });
        const auto gt = scene_.uniformAcceleration(p_.timeSeconds);
        const float g[3] = {gt[0], gt[1], gt[2]};
        interpolateBoundaryPressure(g, true);
    }
    const Neighbour nb(*this);
    const float* bp = b_.p.empty() ? nullptr : b_.p.data();
    forEachNear([&](auto plain, uint32_t i, const Near* fn, uint32_t nf, const Near* b, uint32_t ns, const float*,
                    const float*) {
        constexpr bool kPlain = decltype(plain)::value;
        const float ki = kappa[i];
        const float xi = p_.px[i], yi = p_.py[i], zi = p_.pz[i];
        const Sum3 sum = interleavedSum<Sum3>(nf, [&](uint32_t u) {
            const Near& e = fn[u];
            const Neighbour::At j = nb.template at<kPlain>(e.j);
            const auto [dx, dy, dz] = nb.offset(j, xi, yi, zi);
            const float d = nb.template mass<kPlain>(j) * (ki + kappa[j.s]) * e.g;
            return Sum3{d * dx, d * dy, d * dz};
        });
        float sx = sum.x, sy = sum.y, sz = sum.z, bx = 0, by = 0, bz = 0;
        const float rho0 = restDensity_[fl ? fl[i] : 0];
        float f;  // a_i = -(fluid + f * sum_b V_b (...) grad W)
        if (interpolated) {  // rho0 V_b (kappa_i + p_b / rho0^2)
            const float inv = 1.f / (rho0 * rho0);
            for (uint32_t u = 0; u < ns; ++u) {
                const Near& e = b[u];
                const auto [dx, dy, dz] = nb.solidOffset(e.j, xi, yi, zi);
                const float d = nb.volume(e.j) * (ki + (bp ? bp[e.j] : 0.f) * inv) * e.g;
                bx += d * dx;
                by += d * dy;
                bz += d * dz;
            }
            f = rho0;
        } else {  // mirrored: p_b = p_i
            if (ki > 0.f)
                for (uint32_t u = 0; u < ns; ++u) {
                    const Near& e = b[u];
                    const auto [dx, dy, dz] = nb.solidOffset(e.j, xi, yi, zi);
                    const float d = nb.volume(e.j) * e.g;
                    bx += d * dx;
                    by += d * dy;
                    bz += d * dz;
                }
            f = 2.f * ki * rho0;
        }
        ax_[i] = -(sx + f * bx);
        ay_[i] = -(sy + f * by);
        az_[i] = -(sz + f * bz);
    });
    exchangeHalo({&ax_, &ay_, &az_});  // the next pass reads its neighbours'
}

void DfsphSolver::solve(std::vector<float>& kappa, double dt, int k, SolveStats& stats) {
    const std::size_t n = p_.size();
    const double dtk = k == 2 ? dt * dt : dt;
    const float fdtk = float(dtk);
    const bool densitySolve = k == 2;
    const double eta = densitySolve ? params_.solver.maxDensityError : params_.solver.maxDivergenceError / dt;
    const int minIt = densitySolve ? params_.solver.minDensityIterations : params_.solver.minDivergenceIterations;
    const int maxIt = densitySolve ? params_.solver.maxDensityIterations : params_.solver.maxDivergenceIterations;
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    change_.resize(n);
    const int64_t count = globalCount();
    const Neighbour nb(*this);
    int it = 0;
    double err = 0;
    bool converged = false;
    // A solve that starts from kappa = 0 everywhere (on every rank) without
    // interpolated sample pressures needs no pass for its first iteration:
    // a(0) = -0 and (A 0) = +0 exactly, what the two passes give, so the
    // result is bitwise the same. The divergence solve of a flow whose
    // compression rate is within its tolerance is one: its kappa_v is never
    // updated and its warm start stays 0 (all 549 of the peer scene's, the
    // first check converged every time).
    const bool fromZero = !(densitySolve && hasBoundary()) &&
                          globalMax(parallelMax([&](std::size_t i) { return kappa[i] != 0.f ? 1.f : 0.f; })) == 0.f;
    while (true) {
        if (it == 0 && fromZero) {
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) ax_[i] = ay_[i] = az_[i] = -0.f, change_[i] = 0.f;
            });
        } else {
            accelPass(kappa, densitySolve);
            forEachNear([&](auto plain, uint32_t i, const Near* f, uint32_t nf, const Near* b, uint32_t ns,
                            const float*, const float*) {
                constexpr bool kPlain = decltype(plain)::value;
                const float axi = ax_[i], ayi = ay_[i], azi = az_[i];
                const float xi = p_.px[i], yi = p_.py[i], zi = p_.pz[i];
                const float s = interleavedSum<float>(nf, [&](uint32_t u) {
                    const Near& e = f[u];
                    const Neighbour::At j = nb.template at<kPlain>(e.j);
                    const auto [dx, dy, dz] = nb.offset(j, xi, yi, zi);
                    float axj = ax_[j.s], ayj = ay_[j.s], azj = az_[j.s];
                    if (j.image) {  // the source's acceleration, mirrored as the image is
                        const uint8_t fx = mirroredAxes(imageFaces_[j.q]);
                        axj = fx & 1 ? -axj : axj;
                        ayj = fx & 2 ? -ayj : ayj;
                        azj = fx & 4 ? -azj : azj;
                    }
                    const float d = nb.template mass<kPlain>(j) * e.g;
                    return d * ((axi - axj) * dx + (ayi - ayj) * dy + (azi - azj) * dz);
                });
                float sb = 0;
                for (uint32_t u = 0; u < ns; ++u) {
                    const Near& e = b[u];
                    const auto [dx, dy, dz] = nb.solidOffset(e.j, xi, yi, zi);
                    sb += nb.volume(e.j) * e.g * (axi * dx + ayi * dy + azi * dz);
                }
                change_[i] = fdtk * (s + restDensity_[fl ? fl[i] : 0] * sb);
            });
        }
        ++it;
        // the mean over all ranks' particles, summed exactly (exactSum)
        err = count ? exactSum([&](std::size_t i) {
                          return double(std::max(change_[i] - source_[i], 0.f)) / restDensity_[fl ? fl[i] : 0];
                      }) / double(count)
                    : 0.0;
        converged = err <= eta;
        if ((it >= minIt && converged) || it >= maxIt) break;
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                const float a = alpha_[i];
                kappa[i] = a > alphaMin_ ? std::max(kappa[i] - omega_ * (source_[i] - change_[i]) / (fdtk * a), 0.f)
                                         : 0.f;
            }
        });
    }
    stats.add(it, densitySolve ? err : err * dt, converged);
    // Stopped at the first check of a solve from zero: a = -0, v + dt (-0)
    // is v itself (every rank stops alike: err is global).
    if (fromZero && it == 1) return;
    // v += dt a(kappa): ax_ holds the acceleration of the final kappa.
    const float fdt = float(dt);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            p_.vx[i] += fdt * ax_[i];
            p_.vy[i] += fdt * ay_[i];
            p_.vz[i] += fdt * az_[i];
        }
    });
    velocitiesChanged();
}

void DfsphSolver::prepare() {
    computeDensity();
    const auto t0 = Clock::now();
    const std::size_t n = p_.size();
    for (auto* a : {&source_, &kappa_, &kappaV_}) a->resize(n);
    // The divergence solve's step: the flow-speed limit at the current
    // velocities (its result barely depends on it: kappa_v scales as 1/dt).
    boundaryMaxSpeed_ = 0;
    for (std::size_t k = 0; boundaryMoves() && k < b_.size(); ++k)
        boundaryMaxSpeed_ = std::max(boundaryMaxSpeed_, std::sqrt(b_.vx[k] * b_.vx[k] + b_.vy[k] * b_.vy[k] + b_.vz[k] * b_.vz[k]));
    const double v0 = std::max(double(globalMax(maxSpeed())), double(boundaryMaxSpeed_));
    divergenceDt_ = params_.solver.maxDt;
    if (v0 > 0) divergenceDt_ = std::min(divergenceDt_, params_.solver.cfl * kern_.h / v0);
    // Full neighbourhood count (3D, h = 2 s: 33); fewer than 60 % of it and
    // the particle is at a free surface: its divergence is not corrected.
    // Nor is it next to a collider's samples: there the solve's sample term
    // mirrors the particle's kappa_v (p_b = p_i), which the density solve's
    // interpolated sample pressures do not, and with that source a column
    // in a collider tank kept moving (docs/solver.md, Rest: the tank's largest speed
    // over its fourth second 3.5-19 mm/s in four realisations, 1.9-3.5
    // without it); the density solve still holds those particles.
    const int minNeighbours = int(0.6 * fullNeighbours_);
    // Warm start stored as kappa_v dt: the divergence solve's source does not
    // scale with dt, so kappa_v scales as 1/dt and kappa_v dt carries over.
    std::vector<float>& warmV = p_.state[kWarmDivergence];
    const float fdt = float(divergenceDt_);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            const NearRange& q = near_[i];
            const bool corrected = q.solidCount == 0 && int64_t(q.fluidCount) >= minNeighbours;
            source_[i] = corrected ? -std::max(rate_[i], 0.f) : 0.f;
            kappaV_[i] = kWarmStart * warmV[i] / fdt;
        }
    });
    const bool any = globalCount() > 0;  // every rank joins a solve's collectives
    if (any) solve(kappaV_, divergenceDt_, 1, divergence_);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) warmV[i] = kappaV_[i] * fdt;
    });
    phases_.forces += since(t0);
    const auto t1 = Clock::now();
    nonPressurePass();
    maxSpeed_ = std::max(maxSpeed(), boundaryMaxSpeed_);
    phases_.forces += since(t1);
}

float DfsphSolver::pressureSpeed() const {
    // Several ranks: every maximum over all of them (each rank calls this).
    if (!distributed() && p_.empty()) return 0.f;
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    const std::vector<float>& kappa = p_.state[kWarmDensity];
    // p / rho = kappa rho, with rho0 for rho: the last density solve's
    // pressures (the checkpointed warm start: a resume takes the same step).
    const float pr = globalMax(parallelMax([&](std::size_t i) { return kappa[i] * restDensity_[fl ? fl[i] : 0]; }));
    if (pr > 0.f) return std::sqrt(pr);
    if (globalCount() == 0) return 0.f;
    // No pressure yet (the first step, or free fall): the hydrostatic
    // pressure of the fluid's height along gravity, sqrt(|g| H).
    const float* g = params_.gravity;
    const float gm = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
    if (gm == 0.f) return 0.f;
    const float ux = g[0] / gm, uy = g[1] / gm, uz = g[2] / gm;
    // Depths along gravity below the domain's highest corner, so that every
    // rank measures from the same point (all are >= 0: parallelMax starts
    // from 0); the fluid's height is the largest minus the smallest.
    const Box3& dom = params_.domain;
    const float lo[3] = {ux > 0 ? dom.min[0] : dom.max[0], uy > 0 ? dom.min[1] : dom.max[1],
                         uz > 0 ? dom.min[2] : dom.max[2]};
    auto d = [&](std::size_t i) { return ux * (p_.px[i] - lo[0]) + uy * (p_.py[i] - lo[1]) + uz * (p_.pz[i] - lo[2]); };
    const float top = globalMax(parallelMax(d));
    const float span = dom.max[0] - dom.min[0] + dom.max[1] - dom.min[1] + dom.max[2] - dom.min[2];
    const float bottom = span - globalMax(parallelMax([&](std::size_t i) { return span - d(i); }));
    const float H = std::max(top - bottom, 0.f) + params_.particleSpacing;
    return std::sqrt(gm * H);
}

double DfsphSolver::restStep(const SimParams& p) {
    const double gm = std::hypot(p.gravity[0], p.gravity[1], p.gravity[2]);
    double dt = p.solver.maxDt;
    if (gm == 0) return dt;
    auto extent = [&](const Box3& b) {
        double e = 0;
        for (int a = 0; a < 3; ++a) e += std::abs(p.gravity[a] / gm) * (double(b.max[a]) - b.min[a]);
        return e;
    };
    double depth = 0;
    bool onlyBoxes = p.scene.emitters.empty();
    for (const auto& f : p.fluids) {
        onlyBoxes = onlyBoxes && f.fills.empty();
        for (const auto& b : f.boxSources) depth = std::max(depth, extent(b));
    }
    if (!onlyBoxes || depth == 0) depth = extent(p.domain);
    const double h = p.kernelRadius();
    dt = std::min(dt, p.solver.cfl * h / std::sqrt(gm * depth));
    return std::min(dt, p.solver.forceFactor * std::sqrt(h / gm));
}

double DfsphSolver::stableDt() const {
    const double h = kern_.h;
    double dt = params_.solver.maxDt;
    if (maxSpeed_ > 0) dt = std::min(dt, params_.solver.cfl * h / maxSpeed_);
    if (const float ps = pressureSpeed(); ps > 0) dt = std::min(dt, params_.solver.cfl * h / ps);
    if (maxAccel_ > 0) dt = std::min(dt, params_.solver.forceFactor * std::sqrt(h / maxAccel_));
    if (kinematicViscosityMax_ > 0)
        dt = std::min(dt, params_.solver.viscousFactor * h * h / (15.0 * kinematicViscosityMax_));
    return dt;
}

void DfsphSolver::finish(double dt) {
    const auto t0 = Clock::now();
    const std::size_t n = p_.size();
    const float fdt = float(dt);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            p_.vx[i] += fdt * anx_[i];
            p_.vy[i] += fdt * any_[i];
            p_.vz[i] += fdt * anz_[i];
        }
    });
    velocitiesChanged();
    if (params_.solver.xsph > 0) xsphPass(float(params_.solver.xsph));
    ratePass();  // Drho*/Dt at v*
    const uint8_t* fl = p_.fluid.empty() ? nullptr : p_.fluid.data();
    std::vector<float>& warm = p_.state[kWarmDensity];
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            const float rho0 = restDensity_[fl ? fl[i] : 0];
            const float rhoStar = p_.density[i] + fdt * rate_[i];
            source_[i] = rho0 - rhoStar;
            kappa_[i] = rhoStar > rho0 ? kWarmStart * warm[i] : 0.f;  // kappa itself: a pressure, whatever dt
        }
    });
    if (globalCount() > 0) solve(kappa_, dt, 2, density_);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            warm[i] = kappa_[i];
            p_.pressure[i] = kappa_[i] * p_.density[i] * p_.density[i];
        }
    });
    phases_.forces += since(t0);
}

void DfsphSolver::frameStats(FrameStats& s) {
    s.densitySolve = density_;
    s.divergenceSolve = divergence_;
    density_ = {};
    divergence_ = {};
}

} // namespace sphfx
