#include "anisotropy.h"

#include "neighbor_grid.h"

#include <Eigen/Dense>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace sphfx {

namespace {
/// Positions sorted by the cells of a uniform grid of the given cell size.
struct CellSorted {
    NeighborGrid grid;
    std::vector<float> x, y, z;
    CellSorted(const ParticleFrame& p, float cell) : grid(bounds(p, cell), cell) {
        const std::size_t n = p.size();
        grid.build(p.px.data(), p.py.data(), p.pz.data(), n);
        const auto& perm = grid.perm();
        x.resize(n), y.resize(n), z.resize(n);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14), [&](const auto& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                x[i] = p.px[perm[i]];
                y[i] = p.py[perm[i]];
                z[i] = p.pz[perm[i]];
            }
        });
    }
    /// The particles' bounding box (min and max are exact in any order, so
    /// the parallel reduction gives the serial loop's box).
    static Box3 bounds(const ParticleFrame& p, float cell) {
        Box3 init;
        for (int a = 0; a < 3; ++a) init.min[a] = 1e30f, init.max[a] = -1e30f;
        Box3 bb = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, p.size(), 1 << 14), init,
            [&](const auto& r, Box3 b) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    const float q[3] = {p.px[i], p.py[i], p.pz[i]};
                    for (int a = 0; a < 3; ++a) b.min[a] = std::min(b.min[a], q[a]), b.max[a] = std::max(b.max[a], q[a]);
                }
                return b;
            },
            [](Box3 a, const Box3& o) {
                for (int k = 0; k < 3; ++k) a.min[k] = std::min(a.min[k], o.min[k]), a.max[k] = std::max(a.max[k], o.max[k]);
                return a;
            });
        for (int a = 0; a < 3; ++a) bb.max[a] = std::max(bb.max[a], bb.min[a] + cell);
        return bb;
    }
    /// body(cell rank c, ranges) for every occupied cell, in parallel;
    /// `ranges` are the sorted-index ranges of the cells at most `reach`
    /// cells from it along each axis (the 27 around it for reach 1).
    template <class Body>
    void forEachPoint(Body&& body, int reach = 1) const {
        const auto& start = grid.cellStart();
        const auto& keys = grid.cellKeys();
        using Key = NeighborGrid::Key;
        const Key nx = Key(grid.dim(0)), ny = Key(grid.dim(1)), nz = Key(grid.dim(2)), r = Key(reach);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, keys.size(), 64), [&](const auto& br) {
            std::vector<std::pair<uint32_t, uint32_t>> ranges;
            NeighborGrid::Cursor cur;  // the cells come in key order: rows without hash look-ups
            for (std::size_t c = br.begin(); c != br.end(); ++c) {
                ranges.clear();
                if (reach == 1) {
                    grid.forEachNeighborRange(keys[c], cur, [&](uint32_t b, uint32_t e) { ranges.emplace_back(b, e); });
                } else {
                    // The occupied cells of one row segment are consecutive in
                    // key order: one binary search for each end.
                    const Key k = keys[c], cx = k % nx, cy = (k / nx) % ny, cz = k / (nx * ny);
                    const Key x0 = cx >= r ? cx - r : 0, x1 = std::min(cx + r, nx - 1);
                    for (Key z = cz >= r ? cz - r : 0; z <= std::min(cz + r, nz - 1); ++z)
                        for (Key y = cy >= r ? cy - r : 0; y <= std::min(cy + r, ny - 1); ++y) {
                            const Key row = (z * ny + y) * nx;
                            const auto lo = std::lower_bound(keys.begin(), keys.end(), row + x0);
                            const auto hi = std::upper_bound(lo, keys.end(), row + x1);
                            if (lo != hi)
                                ranges.emplace_back(start[std::size_t(lo - keys.begin())],
                                                    start[std::size_t(hi - keys.begin())]);
                        }
                }
                body(c, ranges);
            }
        });
    }
};

inline float metaball(float r2, float invR2) {
    const float q = 1.f - r2 * invR2;
    return q > 0.f ? q * q * q : 0.f;
}

/// Yu & Turk's covariance weight 1 - (r / rc)^3 for r < rc.
inline double covarianceWeight(double r2, double invRc2) {
    const double q2 = r2 * invRc2;
    return q2 < 1.0 ? 1.0 - q2 * std::sqrt(q2) : 0.0;
}

void check(const AnisotropyParams& ap) {
    auto bad = [](const std::string& what) { throw std::invalid_argument("anisotropic kernels: " + what); };
    if (!(ap.kernelRadius > 0) || !(ap.particleSpacing > 0)) bad("need kernel radius > 0 and particle spacing > 0");
    if (!(ap.smoothing >= 0 && ap.smoothing <= 1)) bad("smoothing must be in [0, 1]");
    if (!(ap.maxStretch >= 1)) bad("max stretch must be >= 1");
    if (ap.minNeighbours < 0) bad("min neighbours must be >= 0");
    if (!(ap.isolatedScale > 0 && ap.isolatedScale <= kMaxScale)) bad("isolated scale must be in (0, 2]");
}
} // namespace

std::vector<float> metaballSelfDensity(const ParticleFrame& p, float R) {
    const std::size_t n = p.size();
    std::vector<float> rho(n);
    if (n == 0) return rho;
    const CellSorted s(p, R);
    const float invR2 = 1.f / (R * R);
    const auto& perm = s.grid.perm();
    const auto& cst = s.grid.cellStart();
    s.forEachPoint([&](std::size_t c, const auto& ranges) {
        for (uint32_t i = cst[c]; i < cst[c + 1]; ++i) {
            float sum = 0.f;
            for (const auto& [b, e] : ranges)
                for (uint32_t j = b; j < e; ++j) {
                    const float dx = s.x[i] - s.x[j], dy = s.y[i] - s.y[j], dz = s.z[i] - s.z[j];
                    sum += metaball(dx * dx + dy * dy + dz * dz, invR2);
                }
            rho[perm[i]] = sum;  // >= 1: the particle itself
        }
    });
    return rho;
}

double latticeNeighbourhoodVariance(double spacing, double kernelRadius) {
    const double rc = 2 * kernelRadius, invRc2 = 1 / (rc * rc);
    const int n = int(std::ceil(rc / spacing)) + 1;
    double w = 0, wxx = 0;
    for (int a = -n; a <= n; ++a)
        for (int b = -n; b <= n; ++b)
            for (int c = -n; c <= n; ++c) {
                const double dx = a * spacing, r2 = spacing * spacing * double(a * a + b * b + c * c);
                const double wi = covarianceWeight(r2, invRc2);
                w += wi;
                wxx += wi * dx * dx;
            }
    return wxx / w;
}

AnisotropicKernels anisotropicKernels(const ParticleFrame& p, const AnisotropyParams& ap) {
    check(ap);
    const std::size_t n = p.size();
    AnisotropicKernels k;
    k.cx.resize(n), k.cy.resize(n), k.cz.resize(n);
    k.m.resize(n), k.amplitude.resize(n), k.half.resize(n);
    if (n == 0)
        return k;
    const double R = ap.kernelRadius, rc = 2 * R, invRc2 = 1 / (rc * rc);
    const double ks = 1 / latticeNeighbourhoodVariance(ap.particleSpacing, R);
    const double lambda = ap.smoothing, kr = ap.maxStretch, kn = ap.isolatedScale;
    // Cells of R, neighbours within two cells: 5^3 R^3 of candidates for a
    // ball of radius 2R (27 cells of 2R would be 216 R^3).
    const CellSorted s(p, float(R));
    const auto& perm = s.grid.perm();
    std::vector<uint8_t> kind(n);  // 0 isotropic, 1 stretched, 2 isolated
    const auto& cst = s.grid.cellStart();
    const auto& ckeys = s.grid.cellKeys();
    tbb::enumerable_thread_specific<std::array<ThreadArray<float>, 3>> scratch;  // (whole cache lines: neighbor_grid.h)
    s.forEachPoint(
        [&](std::size_t c, const auto& ranges) {
            // The candidates within rc of this cell's box, compacted once for its particles.
            auto& buf = scratch.local();
            float lo[3], hi[3];
            s.grid.cellBounds(ckeys[c], lo, hi);
            const float rc2 = float(rc * rc);
            std::size_t m = 0;
            for (const auto& [b, e] : ranges) {
                for (auto& v : buf)
                    if (v.size() < m + (e - b))
                        v.resize(2 * (m + (e - b)));
                for (uint32_t j = b; j < e; ++j) {
                    const float px = s.x[j], py = s.y[j], pz = s.z[j];
                    const float ex = std::max({lo[0] - px, 0.f, px - hi[0]}),
                                ey = std::max({lo[1] - py, 0.f, py - hi[1]}),
                                ez = std::max({lo[2] - pz, 0.f, pz - hi[2]});
                    buf[0][m] = px, buf[1][m] = py, buf[2][m] = pz;
                    m += ex * ex + ey * ey + ez * ez < rc2 ? 1 : 0;
                }
            }
            for (uint32_t i = cst[c]; i < cst[c + 1]; ++i) {
                // Sums relative to x_i (no cancellation for far-off coordinates), in
                // float: ~270 terms of one sign each (the weights, the squares).
                const float xi = s.x[i], yi = s.y[i], zi = s.z[i], invRc2f = float(invRc2);
                float Wf = 0, sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0;
                const float *X = buf[0].data(), *Y = buf[1].data(), *Z = buf[2].data();
                int within = 0;
#pragma omp simd reduction(+ : Wf, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz, within)
                for (std::size_t j = 0; j < m; ++j) {
                    const float dx = X[j] - xi, dy = Y[j] - yi, dz = Z[j] - zi;
                    const float q2 = (dx * dx + dy * dy + dz * dz) * invRc2f;
                    const float w = q2 < 1.f ? 1.f - q2 * std::sqrt(q2) : 0.f;
                    within += q2 < 1.f ? 1 : 0;
                    Wf += w;
                    sx += w * dx, sy += w * dy, sz += w * dz;
                    sxx += w * dx * dx, sxy += w * dx * dy, sxz += w * dx * dz;
                    syy += w * dy * dy, syz += w * dy * dz, szz += w * dz * dz;
                }
                const int neighbours = within - 1;  // the particle itself is in the sums, not a neighbour
                const double W = Wf, xx = sxx, xy = sxy, xz = sxz, yy = syy, yz = syz, zz = szz;
                double mx = sx, my = sy, mz = sz;
                mx /= W, my /= W, mz /= W;
                const uint32_t o = perm[i];
                k.cx[o] = float(s.x[i] + lambda * mx);
                k.cy[o] = float(s.y[i] + lambda * my);
                k.cz[o] = float(s.z[i] + lambda * mz);
                Eigen::Matrix3d Q = Eigen::Matrix3d::Identity();
                Eigen::Vector3d scale = Eigen::Vector3d::Constant(kn);
                uint8_t what = 2;
                if (neighbours > ap.minNeighbours) {
                    Eigen::Matrix3d C;
                    C << xx / W - mx * mx, xy / W - mx * my, xz / W - mx * mz,  //
                        xy / W - mx * my, yy / W - my * my, yz / W - my * mz,   //
                        xz / W - mx * mz, yz / W - my * mz, zz / W - mz * mz;
                    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
                    es.computeDirect(C);
                    const Eigen::Vector3d ev = es.eigenvalues();  // ascending
                    const double s1 = ev(2);
                    if (s1 > 0) {
                        Q = es.eigenvectors();
                        for (int a = 0; a < 3; ++a)
                            scale(a) = std::min(ks * std::max(ev(a), s1 / kr), double(kMaxScale));
                        const bool iso = (scale.array() - 1.0).abs().maxCoeff() < 1e-6;
                        what = iso ? 0 : 1;
                        if (iso)
                            Q.setIdentity(), scale.setOnes();
                    }
                }
                kind[o] = what;
                const Eigen::Matrix3d M = Q * (R * scale).cwiseInverse().cwiseAbs2().asDiagonal() * Q.transpose();
                k.m[o] = {float(M(0, 0)), float(M(0, 1)), float(M(0, 2)),
                          float(M(1, 1)), float(M(1, 2)), float(M(2, 2))};
                k.amplitude[o] = float(1 / scale.prod());
                for (int a = 0; a < 3; ++a)
                    k.half[o][std::size_t(a)] =
                        float(R * std::sqrt((Q.row(a).transpose().cwiseProduct(scale)).squaredNorm()));
            }
        },
        2);
    for (std::size_t i = 0; i < n; ++i) {
        k.stretched += kind[i] != 0;
        k.isolated += kind[i] == 2;
        for (float h : k.half[i])
            k.maxHalfExtent = std::max(k.maxHalfExtent, h);
    }
    return k;
}

double anisotropicFieldAt(const AnisotropicKernels& k, const std::vector<float>& rho, double x, double y, double z) {
    double phi = 0;
    for (std::size_t j = 0; j < k.size(); ++j) {
        const double dx = x - k.cx[j], dy = y - k.cy[j], dz = z - k.cz[j];
        const auto& m = k.m[j];
        const double q = m[0] * dx * dx + m[3] * dy * dy + m[5] * dz * dz +
                         2 * (m[1] * dx * dy + m[2] * dx * dz + m[4] * dy * dz);
        if (q < 1) phi += k.amplitude[j] * (1 - q) * (1 - q) * (1 - q) / rho[j];
    }
    return phi;
}

double anisotropicFaceIsoValue(const AnisotropyParams& ap) {
    check(ap);
    // A lattice block whose top face is the plane z = 0, wide and deep
    // enough that its sides and bottom (whose kernels are stretched too)
    // reach neither the face's centre nor the kernels that cover it.
    const double s = ap.particleSpacing, R = ap.kernelRadius;
    const int L = int(std::ceil((2 * R + 2 * kMaxScale * R) / s)) + 1, D = L;
    ParticleFrame block;
    for (int k = 0; k < D; ++k)
        for (int b = -L; b <= L; ++b)
            for (int a = -L; a <= L; ++a) {
                const std::size_t i = block.append(1, false, 0, false);
                block.px[i] = float(a * s), block.py[i] = float(b * s), block.pz[i] = float(-(k + 0.5) * s);
            }
    const AnisotropicKernels kern = anisotropicKernels(block, ap);
    const std::vector<float> rho = metaballSelfDensity(block, float(R));
    double sum = 0;
    int samples = 0;
    for (double ox : {0.0, 0.25, 0.5})
        for (double oy : {0.0, 0.25, 0.5}) {
            sum += anisotropicFieldAt(kern, rho, ox * s, oy * s, 0.0);
            ++samples;
        }
    return sum / samples;
}

double anisotropicLoneParticleRadius(const AnisotropyParams& ap, double iso) {
    // A lone particle has no neighbours: an isolated kernel of scale k_n,
    // amplitude k_n^-3, rho = 1: phi(r) = k_n^-3 (1 - (r / (k_n R))^2)^3.
    const double kn = ap.isolatedScale, a = 1 / (kn * kn * kn);
    return iso < a ? kn * ap.kernelRadius * std::sqrt(1 - std::cbrt(iso / a)) : 0.0;
}

} // namespace sphfx
