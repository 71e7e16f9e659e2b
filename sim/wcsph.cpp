#include "wcsph.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <fmt/format.h>
#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace sphfx {

using wcsph_internal::CellCandidates;

namespace {
constexpr std::size_t kGrain = 1024;

/// Read-only view of one particle set (real or images).
struct View {
    const float *x, *y, *z, *vx, *vy, *vz, *rho, *p;
    const uint8_t* fl;
};
View viewOf(const ParticleFrame& f) {
    return {f.px.data(), f.py.data(), f.pz.data(), f.vx.data(), f.vy.data(), f.vz.data(),
            f.density.data(), f.pressure.data(), f.fluid.empty() ? nullptr : f.fluid.data()};
}

/// The cell's box grown by a few ulps of the coordinates and the squared
/// reach a candidate must be within to matter to any particle of the cell.
/// A particle's cell comes from rounded arithmetic, so it may lie a few ulps
/// outside the box cellBounds gives; the reach has a relative margin over h^2
/// so that a candidate dropped by the box test is beyond h of every particle
/// of the cell also as the pair loops compute r^2 (their terms are exact zeros
/// beyond h): the candidates dropped are ones that add zero.
struct Reach {
    float lo[3], hi[3], r2;
};
Reach reachOf(const CellBox& box, const float slack[3], float h2) {
    Reach r;
    for (int a = 0; a < 3; ++a) r.lo[a] = box.lo[a] - slack[a], r.hi[a] = box.hi[a] + slack[a];
    r.r2 = h2 * (1.f + 1e-5f);
    return r;
}
inline bool withinReach(const Reach& q, float x, float y, float z) {
    const float dx = std::max(std::max(q.lo[0] - x, 0.f), x - q.hi[0]);
    const float dy = std::max(std::max(q.lo[1] - y, 0.f), y - q.hi[1]);
    const float dz = std::max(std::max(q.lo[2] - z, 0.f), z - q.hi[2]);
    return std::fma(dz, dz, std::fma(dy, dy, dx * dx)) < q.r2;  // fused as the vector path
}

/// Append the candidates [b, e) of a view that are within reach of the cell
/// (about three quarters of the 27 cells' particles: the corners of the 3x3x3
/// block beyond h of the cell box are dropped), in their order; for the
/// forces also each candidate's m/rho and p m/rho (one division per
/// candidate and cell instead of one per pair). One loop over all arrays:
/// a call to memmove per array and range (~20 candidates) took 18 % of a
/// 10M-particle substep (perf), more than the copying. With AVX-512 16
/// candidates at a time (compress in registers, then a full store: the
/// candidate arrays keep 16 entries of room), otherwise one by one: the same
/// candidates in the same order.
template <bool kForces, bool kMulti>
void gather(CellCandidates& c, const View& v, uint32_t b, uint32_t e, const float* mass, const float* mu,
            const Reach& q) {
    const std::size_t n = e - b;
    std::size_t k = c.n;
    c.reserve(k + n + 16, kForces, kMulti);
    const float *sx = v.x + b, *sy = v.y + b, *sz = v.z + b;
#if defined(__AVX512F__)
    if constexpr (!kMulti) {
        const __m512 lo0 = _mm512_set1_ps(q.lo[0]), lo1 = _mm512_set1_ps(q.lo[1]), lo2 = _mm512_set1_ps(q.lo[2]);
        const __m512 hi0 = _mm512_set1_ps(q.hi[0]), hi1 = _mm512_set1_ps(q.hi[1]), hi2 = _mm512_set1_ps(q.hi[2]);
        const __m512 r2 = _mm512_set1_ps(q.r2), zero = _mm512_setzero_ps(), m = _mm512_set1_ps(mass[0]);
        auto put = [](float* out, __mmask16 keep, __m512 a) { _mm512_storeu_ps(out, _mm512_maskz_compress_ps(keep, a)); };
        // (_mm512_max_ps trips GCC 12's -Wmaybe-uninitialized inside its own header)
        auto vmax = [](__m512 a, __m512 b) { return _mm512_maskz_max_ps(__mmask16(0xFFFF), a, b); };
        for (std::size_t j = 0; j < n; j += 16) {
            const __mmask16 tail = n - j >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << (n - j)) - 1u);
            const __m512 x = _mm512_maskz_loadu_ps(tail, sx + j), y = _mm512_maskz_loadu_ps(tail, sy + j),
                         z = _mm512_maskz_loadu_ps(tail, sz + j);
            const __m512 dx = vmax(vmax(_mm512_sub_ps(lo0, x), zero), _mm512_sub_ps(x, hi0));
            const __m512 dy = vmax(vmax(_mm512_sub_ps(lo1, y), zero), _mm512_sub_ps(y, hi1));
            const __m512 dz = vmax(vmax(_mm512_sub_ps(lo2, z), zero), _mm512_sub_ps(z, hi2));
            const __m512 d2 = _mm512_fmadd_ps(dz, dz, _mm512_fmadd_ps(dy, dy, _mm512_mul_ps(dx, dx)));
            const __mmask16 keep = _mm512_mask_cmp_ps_mask(tail, d2, r2, _CMP_LT_OQ);
            if (!keep) continue;
            put(c.x.data() + k, keep, x);
            put(c.y.data() + k, keep, y);
            put(c.z.data() + k, keep, z);
            if constexpr (kForces) {
                const __m512 rho = _mm512_maskz_loadu_ps(tail, v.rho + b + j);
                const __m512 vol = _mm512_maskz_div_ps(keep, m, rho);
                put(c.vx.data() + k, keep, _mm512_maskz_loadu_ps(tail, v.vx + b + j));
                put(c.vy.data() + k, keep, _mm512_maskz_loadu_ps(tail, v.vy + b + j));
                put(c.vz.data() + k, keep, _mm512_maskz_loadu_ps(tail, v.vz + b + j));
                put(c.rho.data() + k, keep, rho);
                put(c.vol.data() + k, keep, vol);
                put(c.pv.data() + k, keep, _mm512_mul_ps(_mm512_maskz_loadu_ps(tail, v.p + b + j), vol));
            }
            k += std::size_t(__builtin_popcount(keep));
        }
        c.n = k;
        return;
    }
#endif
    for (std::size_t j = 0; j < n; ++j) {
        const bool keep = withinReach(q, sx[j], sy[j], sz[j]);
        c.x[k] = sx[j], c.y[k] = sy[j], c.z[k] = sz[j];
        if constexpr (kForces) {
            const float m = mass[kMulti ? v.fl[b + j] : 0];
            c.vx[k] = v.vx[b + j], c.vy[k] = v.vy[b + j], c.vz[k] = v.vz[b + j];
            c.rho[k] = v.rho[b + j];
            c.vol[k] = m / v.rho[b + j];
            c.pv[k] = v.p[b + j] * c.vol[k];
            if constexpr (kMulti) c.mu[k] = mu[v.fl[b + j]];
        }
        if constexpr (kMulti) c.m[k] = mass[v.fl[b + j]];
        k += keep ? 1 : 0;
    }
    c.n = k;
}

/// Append the boundary samples [b, e) that can reach the cell box.
void gatherBoundary(CellCandidates& c, const BoundarySamples& s, uint32_t b, uint32_t e, const CellBox& box, float h2,
                    float latticeVolume) {
    c.reserveBoundary(c.nb + (e - b));
    std::size_t k = c.nb;
    for (uint32_t j = b; j < e; ++j) {
        const float px = s.x[j], py = s.y[j], pz = s.z[j];
        c.bx[k] = px;
        c.by[k] = py;
        c.bz[k] = pz;
        c.bvx[k] = s.vx[j];
        c.bvy[k] = s.vy[j];
        c.bvz[k] = s.vz[j];
        c.bvol[k] = s.frac[j] * latticeVolume;
        c.bp[k] = s.p.empty() ? 0.f : s.p[j];  // empty in a density pass before the first
        k += box.dist2(px, py, pz) < h2 ? 1 : 0;
    }
    c.nb = k;
}

/// Unnormalised poly6 sum over the boundary samples: sum_b V_b (h^2 - r^2)^3.
inline float boundaryDensitySum(const CellCandidates& c, float xi, float yi, float zi, float h2) {
    float s = 0.f;
    for (std::size_t j = 0; j < c.nb; ++j) {
        const float dx = xi - c.bx[j], dy = yi - c.by[j], dz = zi - c.bz[j];
        const float t = std::max(h2 - (dx * dx + dy * dy + dz * dz), 0.f);
        s += t * t * t * c.bvol[j];
    }
    return s;
}

/// Unnormalised poly6 sum: sum_j m_j (h^2 - r^2)^3 (several fluids), or
/// sum_j (h^2 - r^2)^3 for one fluid (the caller multiplies by its mass).
template <bool kMulti>
inline float densitySum(const CellCandidates& c, float xi, float yi, float zi, float h2) {
    const float *X = c.x.data(), *Y = c.y.data(), *Z = c.z.data(), *M = c.m.data();
    const std::size_t n = c.n;
    float s = 0.f;
#pragma omp simd reduction(+ : s)
    for (std::size_t j = 0; j < n; ++j) {
        const float dx = xi - X[j], dy = yi - Y[j], dz = zi - Z[j];
        const float t = std::max(h2 - (dx * dx + dy * dy + dz * dz), 0.f);
        if constexpr (kMulti) s += t * t * t * M[j];
        else s += t * t * t;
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
    float m;       ///< the particle mass (one fluid)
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
    const float *RHO = c.rho.data(), *VOL = c.vol.data(), *PV = c.pv.data(), *M = c.m.data(), *MU = c.mu.data();
    const std::size_t n = c.n;
    // Artificial viscosity, multiplied by rho_i: the sum is divided by rho_i at the end.
    const float av = pi.rho * k.cAV;
    float sx = 0.f, sy = 0.f, sz = 0.f;
#pragma omp simd reduction(+ : sx, sy, sz)
    for (std::size_t j = 0; j < n; ++j) {
        const float dx = pi.x - X[j], dy = pi.y - Y[j], dz = pi.z - Z[j];
        const float r2 = dx * dx + dy * dy + dz * dz;
        const bool in = r2 < k.h2 && r2 > 0.f;  // r2 == 0: itself (or coincident: no direction)
        const float rr = std::sqrt(in ? r2 : k.h2);
        const float t = in ? k.h - rr : 0.f;     // 0 beyond h: the candidate adds exact zeros
        // -m_j (p_i+p_j)/(2 rho_j) grad W_spiky, grad W = -45/(pi h^6) (h-r)^2 r_ij/r:
        // (p_i m_j/rho_j + p_j m_j/rho_j) cP (h-r)^2 / r
        const float fpre = (pi.p * VOL[j] + PV[j]) * k.cP;
        const float dvx = VX[j] - pi.vx, dvy = VY[j] - pi.vy, dvz = VZ[j] - pi.vz;
        float fp;
        if constexpr (kAV) {
            const float vr = -(dvx * dx + dvy * dy + dvz * dz);  // v_ij . r_ij
            const float approach = vr < 0.f ? -vr : 0.f;
            const float mj = kMulti ? M[j] : k.m;
            // both terms over one denominator: r (rho_i + rho_j)(r^2 + 0.01 h^2)
            const float d = (pi.rho + RHO[j]) * (r2 + k.eps2);
            fp = t * t * (fpre * d + av * mj * approach) / (rr * d);
        } else {
            fp = fpre * t * t / rr;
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

/// The boundary samples' share: solid at the fluid's rest density rho0_i
/// with the sample's interpolated pressure p_b, moving with the body; same
/// terms as forceSum.
template <bool kVisc, bool kAV>
inline void boundaryForceSum(const CellCandidates& c, const ParticleI& pi, float rho0, const PairConst& k,
                             float out[3]) {
    float sx = 0.f, sy = 0.f, sz = 0.f;
    for (std::size_t j = 0; j < c.nb; ++j) {
        const float dx = pi.x - c.bx[j], dy = pi.y - c.by[j], dz = pi.z - c.bz[j];
        const float r2 = dx * dx + dy * dy + dz * dz;
        if (!(r2 < k.h2 && r2 > 0.f)) continue;
        const float rr = std::sqrt(r2);
        const float t = k.h - rr;
        const float tt = t * t / rr;
        const float V = c.bvol[j];
        float fp = (pi.p + c.bp[j]) * V * k.cP * tt;
        const float dvx = c.bvx[j] - pi.vx, dvy = c.bvy[j] - pi.vy, dvz = c.bvz[j] - pi.vz;
        if constexpr (kAV) {
            const float vr = -(dvx * dx + dvy * dy + dvz * dz);
            const float approach = vr < 0.f ? -vr : 0.f;
            fp += pi.rho * rho0 * V * k.cAV * approach / ((pi.rho + rho0) * (r2 + k.eps2)) * tt;
        }
        sx += fp * dx;
        sy += fp * dy;
        sz += fp * dz;
        if constexpr (kVisc) {
            const float fv = pi.mu * V * k.cV * t;
            sx += fv * dvx;
            sy += fv * dvy;
            sz += fv * dvz;
        }
    }
    out[0] += sx;
    out[1] += sy;
    out[2] += sz;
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

WcsphSolver::WcsphSolver(const SimParams& params, ParticleFrame initial, uint32_t nextId, Comm* comm)
    : SphCore(params, std::move(initial), nextId, 0, "WcsphSolver", comm), kern_(params.kernelRadius()) {
    for (const auto& f : params_.fluids) {
        mass_.push_back(latticeParticleMass(f.restDensity, params_.particleSpacing, kern_.h));
        stiffness_.push_back(f.stiffness);
        viscosity_.push_back(f.viscosity);
        soundSpeedMax_ = std::max(soundSpeedMax_, std::sqrt(f.stiffness));
        kinematicViscosityMax_ = std::max(kinematicViscosityMax_, f.viscosity / f.restDensity);
        anyViscosity_ = anyViscosity_ || f.viscosity > 0.f;
    }
    latticeVolume_ = mass_[0] / params_.fluids[0].restDensity;
    pressureScale_ = latticePressureGradientScale(params_.particleSpacing, kern_.h);
}

template <bool kForces, bool kMulti, class Body>
void WcsphSolver::forEach(Body&& body) {
    const View real = viewOf(p_), img = viewOf(g_);
    const float* mass = mass_.data();
    const float* mu = viscosity_.data();
    const float h2 = kern_.h2;
    const float vol = latticeVolume_;
    float slack[3];  // a few ulps of the grid's coordinates (see Reach)
    for (int a = 0; a < 3; ++a)
        slack[a] = 16 * std::numeric_limits<float>::epsilon() *
                   (std::abs(params_.domain.min[a]) + std::abs(params_.domain.max[a]) + 2 * kern_.h);
    forEachCell(
        candidates_, true, true,
        [&](CellCandidates& c, Source src, uint32_t b, uint32_t e, const CellBox& box) {
            if (src == Source::Boundary) return gatherBoundary(c, b_, b, e, box, h2, vol);
            const Reach q = reachOf(box, slack, h2);
            gather<kForces, kMulti>(c, src == Source::Real ? real : img, b, e, mass, mu, q);
        },
        body);
}

void WcsphSolver::densityPass() {
    const float h2 = kern_.h2;
    const bool clamp = params_.solver.negativePressure == NegativePressure::Clamp;
    auto run = [&]<bool kMulti>() {
        const uint8_t* fl = kMulti ? p_.fluid.data() : nullptr;
        const float scale = kern_.poly6Coef * (kMulti ? 1.f : mass_[0]);
        forEach<false, kMulti>([&](uint32_t i, const CellCandidates& c) {
            const int f = kMulti ? fl[i] : 0;
            float rho = scale * densitySum<kMulti>(c, p_.px[i], p_.py[i], p_.pz[i], h2);
            if (c.nb) rho += kern_.poly6Coef * restDensity_[f] * boundaryDensitySum(c, p_.px[i], p_.py[i], p_.pz[i], h2);
            p_.density[i] = rho;
            const float pr = stiffness_[f] * (rho - restDensity_[f]);
            p_.pressure[i] = clamp ? std::max(pr, 0.f) : pr;
        });
    };
    if (p_.fluid.empty()) run.template operator()<false>();
    else run.template operator()<true>();
    exchangeHalo({&p_.density, &p_.pressure});  // several ranks: the halo's from their owners
    if (hasImages())  // an image carries its source's density and pressure
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, g_.size(), kGrain), [&](const auto& r) {
            for (std::size_t k = r.begin(); k != r.end(); ++k) {
                g_.density[k] = p_.density[g_.id[k]];
                g_.pressure[k] = p_.pressure[g_.id[k]];
            }
        });
    if (hasBoundary()) {
        const auto gt = scene_.uniformAcceleration(p_.timeSeconds);
        const float g[3] = {gt[0], gt[1], gt[2]};
        interpolateBoundaryPressure(g, clamp);
    }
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
    k.m = mass_[0];
    const auto gt = scene_.uniformAcceleration(p_.timeSeconds);  // gravity + keyframed accelerations
    const float g[3] = {gt[0], gt[1], gt[2]};
    auto run = [&]<bool kVisc, bool kAV>() {
        forEach<true, kMulti>([&](uint32_t i, const CellCandidates& c) {
            const int fi = fl ? fl[i] : 0;
            const ParticleI pi{p_.px[i], p_.py[i], p_.pz[i], p_.vx[i],      p_.vy[i],
                               p_.vz[i], p_.pressure[i], mu[fi], p_.density[i]};
            float f[3];
            forceSum<kMulti, kVisc, kAV>(c, pi, k, f);
            if (c.nb) boundaryForceSum<kVisc, kAV>(c, pi, restDensity_[fi], k, f);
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
    maxAccel_ = std::sqrt(parallelMax([&](std::size_t i) {
        return ax_[i] * ax_[i] + ay_[i] * ay_[i] + az_[i] * az_[i];
    }));
    maxSpeed_ = maxSpeed();
    phases_.forces += since(t0);
}

void WcsphSolver::prepare() {
    computeDensity();
    computeForces();
}

double WcsphSolver::restStep(const SimParams& p) {
    float c = 0;
    for (const auto& f : p.fluids) c = std::max(c, std::sqrt(f.stiffness));
    return p.solver.cfl * p.kernelRadius() / c;
}

double WcsphSolver::stableDt() const {
    const double h = kern_.h;
    double dt = params_.solver.cfl * h / (double(soundSpeedMax_) + maxSpeed_);
    if (maxAccel_ > 0) dt = std::min(dt, params_.solver.forceFactor * std::sqrt(h / maxAccel_));
    // Explicit viscosity is stable while dt * lambda_max <= 2, with
    // lambda_max <= 2 nu sum_j V_j lap W = 2 nu * 15 / h^2 for this kernel.
    if (kinematicViscosityMax_ > 0)
        dt = std::min(dt, params_.solver.viscousFactor * h * h / (15.0 * kinematicViscosityMax_));
    return dt;
}

} // namespace sphfx
