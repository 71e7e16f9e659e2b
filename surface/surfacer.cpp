#include "surfacer.h"

#include "anisotropy.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetFilter.h>
#include <openvdb/tools/LevelSetMeasure.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <tuple>
#include <utility>

namespace sphfx {

namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

void initOpenVdb() {
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

inline float metaball(float r2, float invR2) {
    const float q = 1.f - r2 * invR2;
    return q > 0.f ? q * q * q : 0.f;
}

struct LeafBins {
    openvdb::Coord origin;  // bin (= leaf) coordinate of the first bin
    int dims[3];
    std::vector<uint32_t> start;  // per bin, into order
    std::vector<uint32_t> order;  // particle indices sorted by bin, stable
    std::size_t index(int i, int j, int k) const { return (std::size_t(k) * dims[1] + j) * dims[0] + i; }
};

/// Kernel centres binned by the leaf (8^3 voxels) their centre voxel lies in:
/// bounds, keys and a stable counting sort over contiguous chunks, all in
/// parallel (one serial pass over 10M particles took 0.76 s of a frame with
/// the page faults of its arrays). The order is stable whatever the
/// chunking, so it does not depend on threads.
LeafBins binByLeaf(const float* px, const float* py, const float* pz, std::size_t n, double dx) {
    LeafBins b;
    auto leafOf = [&](std::size_t i) {
        return openvdb::Coord(int(std::floor(px[i] / dx + 0.5)) >> 3, int(std::floor(py[i] / dx + 0.5)) >> 3,
                              int(std::floor(pz[i] / dx + 0.5)) >> 3);
    };
    using Bounds = std::pair<openvdb::Coord, openvdb::Coord>;
    const Bounds bounds = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, n, 1 << 14),
        Bounds(openvdb::Coord(std::numeric_limits<int>::max()), openvdb::Coord(std::numeric_limits<int>::min())),
        [&](const auto& r, Bounds acc) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                const openvdb::Coord c = leafOf(i);
                acc.first.minComponent(c);
                acc.second.maxComponent(c);
            }
            return acc;
        },
        [](Bounds a, const Bounds& o) {
            a.first.minComponent(o.first);
            a.second.maxComponent(o.second);
            return a;
        });
    const openvdb::Coord lo = bounds.first;
    b.origin = lo;
    for (int a = 0; a < 3; ++a) b.dims[a] = bounds.second[a] - lo[a] + 1;
    const std::size_t bins = std::size_t(b.dims[0]) * b.dims[1] * b.dims[2];
    std::vector<uint32_t> key(n);
    // At most 8 chunks: each holds a count per bin.
    const std::size_t chunks = std::max<std::size_t>(
        1, std::min<std::size_t>({(n + (1 << 16) - 1) >> 16, std::size_t(tbb::this_task_arena::max_concurrency()),
                                  std::size_t(8)}));
    const std::size_t per = (n + chunks - 1) / chunks;
    std::vector<uint32_t> count(chunks * bins, 0u);
    tbb::parallel_for(std::size_t(0), chunks, [&](std::size_t c) {
        uint32_t* cnt = count.data() + c * bins;
        for (std::size_t i = c * per, e = std::min(n, i + per); i < e; ++i) {
            const openvdb::Coord v = leafOf(i);
            key[i] = uint32_t(b.index(v.x() - lo.x(), v.y() - lo.y(), v.z() - lo.z()));
            ++cnt[key[i]];
        }
    });
    // Per bin its start, and within it each chunk's offset (chunk order).
    b.start.resize(bins + 1);
    uint32_t run = 0;
    for (std::size_t k = 0; k < bins; ++k) {
        b.start[k] = run;
        for (std::size_t c = 0; c < chunks; ++c) {
            const uint32_t m = count[c * bins + k];
            count[c * bins + k] = run;
            run += m;
        }
    }
    b.start[bins] = run;
    b.order.resize(n);
    tbb::parallel_for(std::size_t(0), chunks, [&](std::size_t c) {
        uint32_t* off = count.data() + c * bins;
        for (std::size_t i = c * per, e = std::min(n, i + per); i < e; ++i) b.order[off[key[i]]++] = uint32_t(i);
    });
    return b;
}

/// Narrow-band signed distance from the field, to first order:
///   d(x) = (iso - phi(x)) / |grad phi(x)|,
/// with grad phi by central differences, kept where |d| < halfWidth voxels;
/// outside the band the value is +-halfWidth * dx (inactive), as a VDB level
/// set expects. The surface (d = 0) is exactly the mesh's phi = iso; the
/// distance is exact to first order in the distance from it.
openvdb::FloatGrid::Ptr distanceFromField(const openvdb::FloatGrid& phi, float iso, float halfWidth) {
    const double dx = phi.voxelSize()[0];
    const float w = float(halfWidth * dx);
    openvdb::FloatGrid::Ptr d = openvdb::FloatGrid::create(w);
    d->setTransform(phi.transform().copy());
    d->setGridClass(openvdb::GRID_LEVEL_SET);
    // Same topology as phi (leaves cover the fluid and a kernel radius
    // around it), one leaf at a time in parallel.
    d->tree().topologyUnion(phi.tree());
    std::vector<openvdb::FloatTree::LeafNodeType*> leaves;
    d->tree().getNodes(leaves);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 8), [&](const auto& r) {
        auto acc = phi.getConstAccessor();
        const float inv2dx = float(0.5 / dx);
        for (std::size_t l = r.begin(); l != r.end(); ++l) {
            auto* leaf = leaves[l];
            for (openvdb::Index o = 0; o < openvdb::FloatTree::LeafNodeType::SIZE; ++o) {
                const openvdb::Coord c = leaf->offsetToGlobalCoord(o);
                const float v = acc.getValue(c);
                const float gx = (acc.getValue(c.offsetBy(1, 0, 0)) - acc.getValue(c.offsetBy(-1, 0, 0))) * inv2dx;
                const float gy = (acc.getValue(c.offsetBy(0, 1, 0)) - acc.getValue(c.offsetBy(0, -1, 0))) * inv2dx;
                const float gz = (acc.getValue(c.offsetBy(0, 0, 1)) - acc.getValue(c.offsetBy(0, 0, -1))) * inv2dx;
                const float g = std::sqrt(gx * gx + gy * gy + gz * gz);
                const float inside = v > iso ? -1.f : 1.f;
                float dist = g > 0.f ? (iso - v) / g : inside * w;
                if (std::fabs(dist) < w) leaf->setValueOn(o, dist);
                else leaf->setValueOff(o, inside * w);
            }
        }
    });
    openvdb::tools::pruneLevelSet(d->tree());
    return d;
}

/// |enclosed volume| [m^3] and area [m^2] of volumeToMesh's output
/// (divergence theorem over triangles and split quads, in double).
std::pair<double, double> meshVolumeAndArea(const std::vector<openvdb::Vec3s>& pts,
                                            const std::vector<openvdb::Vec3I>& tris,
                                            const std::vector<openvdb::Vec4I>& quads) {
    double vol = 0, area = 0;
    auto tri = [&](unsigned a, unsigned b, unsigned c) {
        const openvdb::Vec3d p(pts[a]), q(pts[b]), r(pts[c]);
        vol += p.dot(q.cross(r)) / 6.0;
        area += 0.5 * (q - p).cross(r - p).length();
    };
    for (const auto& t : tris) tri(t[0], t[1], t[2]);
    for (const auto& q : quads) {
        tri(q[0], q[1], q[2]);
        tri(q[0], q[2], q[3]);
    }
    return {std::fabs(vol), area};
}

/// surface.min_component_volume: split the level set into its closed
/// pieces (OpenVDB's segmentSDF), measure each (levelSetVolume, on the
/// level set renormalised first if no filter has done it), and rebuild the
/// level set from the pieces kept (csgUnion). The fog and `vel` lose their
/// voxels within `fieldReach` metres (the longest kernel axis: R for the
/// metaball, up to 2R for anisotropic kernels) of a dropped piece, except
/// where a kept piece is as near. Returns whether anything was dropped.
/// Deterministic: the decision per piece depends only on the piece.
bool dropSmallComponents(SurfaceResult& out, const SurfaceParams& sp, bool renormalised, double fieldReach) {
    if (!renormalised) {
        openvdb::tools::LevelSetFilter<openvdb::FloatGrid> f(*out.levelSet);
        f.normalize();
    }
    std::vector<openvdb::FloatGrid::Ptr> pieces;
    openvdb::tools::segmentSDF(*out.levelSet, pieces);
    SurfaceFiltering& fl = out.filtering;
    fl.components = pieces.size();
    std::vector<openvdb::FloatGrid::Ptr> kept, dropped;
    for (auto& g : pieces) {
        const double v = openvdb::tools::levelSetVolume(*g);
        if (v < sp.minComponentVolume) {
            fl.volumeRemoved += std::max(v, 0.0);
            dropped.push_back(g);
        } else {
            kept.push_back(g);
        }
    }
    fl.componentsRemoved = dropped.size();
    if (dropped.empty()) return false;
    // Where the dropped pieces' fields reach (a kernel's extent beyond
    // their band), minus where the kept ones' do.
    const int reach = int(std::ceil(fieldReach / sp.voxelSize)) + 1;
    auto reachOf = [&](const std::vector<openvdb::FloatGrid::Ptr>& gs) {
        openvdb::BoolTree::Ptr m(new openvdb::BoolTree(false));
        for (const auto& g : gs) {
            m->topologyUnion(g->tree());  // the band
            // and what is inside it, which for a closed piece lies within its
            // band's box: clipped there, a piece segmentSDF hands back inside
            // out (seen with a one-particle filament of anisotropic kernels)
            // cannot flood the mask with root tiles and exhaust the memory
            auto inside = openvdb::tools::sdfInteriorMask(*g);
            inside->tree().clip(g->evalActiveVoxelBoundingBox());
            m->topologyUnion(inside->tree());
        }
        openvdb::tools::dilateActiveValues(*m, reach, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                           openvdb::tools::EXPAND_TILES);
        return m;
    };
    openvdb::BoolTree::Ptr clear = reachOf(dropped);
    if (!kept.empty()) clear->topologyDifference(*reachOf(kept));
    // The level set: the kept pieces' union (all outside if none is kept).
    const float background = out.levelSet->background();
    openvdb::FloatGrid::Ptr ls = openvdb::FloatGrid::create(background);
    ls->setTransform(out.levelSet->transform().copy());
    ls->setGridClass(openvdb::GRID_LEVEL_SET);
    ls->setName(out.levelSet->getName());
    for (auto& g : kept) openvdb::tools::csgUnion(*ls, *g);
    out.levelSet = ls;
    // The fog and velocity lose the dropped pieces' voxels.
    auto clearIn = [&](auto& grid) {
        using GridT = std::remove_reference_t<decltype(grid)>;
        typename GridT::Accessor acc = grid.getAccessor();
        for (auto it = clear->cbeginValueOn(); it; ++it) {
            openvdb::CoordBBox box;
            it.getBoundingBox(box);
            for (auto c = box.begin(); c; ++c) acc.setValueOff(*c, grid.background());
        }
        openvdb::tools::pruneInactive(grid.tree());
    };
    clearIn(*out.density);
    if (out.velocity) clearIn(*out.velocity);
    return true;
}

void flipIfInward(TriangleMesh& m) {
    double vol = 0;  // divergence theorem: sum of signed tetra volumes
    for (const auto& t : m.triangles) {
        const auto &a = m.vertices[t[0]], &b = m.vertices[t[1]], &c = m.vertices[t[2]];
        vol += (double(a[0]) * (double(b[1]) * c[2] - double(b[2]) * c[1]) -
                double(a[1]) * (double(b[0]) * c[2] - double(b[2]) * c[0]) +
                double(a[2]) * (double(b[0]) * c[1] - double(b[1]) * c[0])) / 6.0;
    }
    if (vol < 0)
        for (auto& t : m.triangles) std::swap(t[1], t[2]);
}
} // namespace

SurfaceResult surfaceParticles(const ParticleFrame& p, const SurfaceParams& sp) {
    const float iso = float(resolvedIso(sp));
    if (!(sp.voxelSize > 0) || !(sp.kernelRadius > 0) || !(iso > 0 && iso < 1))
        throw std::invalid_argument("surfaceParticles: need voxel size > 0, kernel radius > 0, 0 < iso < 1");
    initOpenVdb();
    SurfaceResult out;
    const double dx = sp.voxelSize;
    const float R = sp.kernelRadius, invR2 = 1.f / (R * R);
    auto xform = openvdb::math::Transform::createLinearTransform(dx);
    out.density = openvdb::FloatGrid::create(0.f);
    out.density->setTransform(xform);
    out.density->setName("density");
    out.density->setGridClass(openvdb::GRID_FOG_VOLUME);
    if (sp.velocity) {
        out.velocity = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
        out.velocity->setTransform(xform);
        out.velocity->setName("vel");
        out.velocity->setVectorType(openvdb::VEC_CONTRAVARIANT_RELATIVE);
    }
    const auto t0 = Clock::now();
    const std::size_t n = p.size();
    double fieldReach = R;  // [m] farthest a kernel's field reaches from its centre
    if (n > 0) {
        const std::vector<float> rho = metaballSelfDensity(p, R);
        // Kernels: the metaball of radius R at each particle, or Yu & Turk's
        // ellipsoids at the smoothed centres (anisotropy.h).
        const bool aniso = sp.method == SurfaceParams::Method::Anisotropic;
        AnisotropicKernels ak;
        if (aniso) ak = anisotropicKernels(p, anisotropyOf(sp));
        const float* cx = aniso ? ak.cx.data() : p.px.data();
        const float* cy = aniso ? ak.cy.data() : p.py.data();
        const float* cz = aniso ? ak.cz.data() : p.pz.data();
        const double extent = aniso ? double(ak.maxHalfExtent) : double(R);
        fieldReach = extent;
        out.stretchedKernels = ak.stretched;
        const LeafBins bins = binByLeaf(cx, cy, cz, n, dx);
        const int reach = int(std::ceil(extent / (8.0 * dx)));  // leaves a kernel can touch beyond its own
        // Candidate leaves: every leaf within `reach` of an occupied bin.
        std::vector<uint8_t> want(std::size_t(bins.dims[0] + 2 * reach) * (bins.dims[1] + 2 * reach) *
                                      (bins.dims[2] + 2 * reach),
                                  0);
        const int W[3] = {bins.dims[0] + 2 * reach, bins.dims[1] + 2 * reach, bins.dims[2] + 2 * reach};
        auto wantIndex = [&](int i, int j, int k) { return (std::size_t(k) * W[1] + j) * W[0] + i; };
        for (int k = 0; k < bins.dims[2]; ++k)
            for (int j = 0; j < bins.dims[1]; ++j)
                for (int i = 0; i < bins.dims[0]; ++i) {
                    const std::size_t bi = bins.index(i, j, k);
                    if (bins.start[bi] == bins.start[bi + 1]) continue;
                    for (int c = 0; c <= 2 * reach; ++c)
                        for (int b = 0; b <= 2 * reach; ++b)
                            for (int a = 0; a <= 2 * reach; ++a) want[wantIndex(i + a, j + b, k + c)] = 1;
                }
        // Create the leaves serially (fixed order), fill them in parallel.
        std::vector<openvdb::FloatTree::LeafNodeType*> leaves;
        std::vector<openvdb::Vec3STree::LeafNodeType*> vleaves;
        std::vector<openvdb::Coord> leafBin;
        for (int k = 0; k < W[2]; ++k)
            for (int j = 0; j < W[1]; ++j)
                for (int i = 0; i < W[0]; ++i) {
                    if (!want[wantIndex(i, j, k)]) continue;
                    const openvdb::Coord bc(bins.origin.x() + i - reach, bins.origin.y() + j - reach,
                                            bins.origin.z() + k - reach);
                    const openvdb::Coord org(bc.x() * 8, bc.y() * 8, bc.z() * 8);
                    leaves.push_back(out.density->tree().touchLeaf(org));
                    if (sp.velocity) vleaves.push_back(out.velocity->tree().touchLeaf(org));
                    leafBin.push_back(bc);
                }
        // Add one kernel to a leaf's voxels (phi, and the velocity's weights).
        auto splat = [&]<bool A>(uint32_t pi, const openvdb::Coord& org, std::vector<float>& phi,
                                 std::vector<float>& wsum, std::vector<openvdb::Vec3s>& vel) {
            const float c[3] = {cx[pi], cy[pi], cz[pi]};
            int lo[3], hi[3];
            for (int d = 0; d < 3; ++d) {
                const double u = c[d] / dx, e = (A ? double(ak.half[pi][std::size_t(d)]) : double(R)) / dx;
                lo[d] = std::max(int(std::ceil(u - e)) - org[d], 0);
                hi[d] = std::min(int(std::floor(u + e)) - org[d], 7);
                if (lo[d] > hi[d]) return;
            }
            const float amp = (A ? ak.amplitude[pi] : 1.f) / rho[pi];
            std::array<float, 6> m{};
            if constexpr (A) m = ak.m[pi];
            // A row of the leaf along z is 8 voxels: every row runs all 8
            // lanes (one vector), the voxels outside [lo, hi] masked to an
            // exact 0. The vector code rounds a few voxels' last bits
            // differently from the scalar loop it replaced (measured: the
            // meshes differ there); the same for any thread count.
            float dz[8];
            for (int z = 0; z < 8; ++z) dz[z] = float((org[2] + z) * dx) - c[2];
            const int zlo = lo[2], zhi = hi[2];
            for (int x = lo[0]; x <= hi[0]; ++x) {
                const float ddx = float((org[0] + x) * dx) - c[0];
                for (int y = lo[1]; y <= hi[1]; ++y) {
                    const float ddy = float((org[1] + y) * dx) - c[1];
                    const int row = (x << 6) | (y << 3);
                    float* ph = phi.data() + row;
                    float w[8];
#pragma omp simd
                    for (int z = 0; z < 8; ++z) {
                        const float ddz = dz[z];
                        float wz;
                        if constexpr (A) {
                            const float qf = m[0] * ddx * ddx + m[3] * ddy * ddy + m[5] * ddz * ddz +
                                             2.f * (m[1] * ddx * ddy + m[2] * ddx * ddz + m[4] * ddy * ddz);
                            const float t = 1.f - qf;
                            wz = t > 0.f ? t * t * t : 0.f;
                        } else {
                            wz = metaball(ddx * ddx + ddy * ddy + ddz * ddz, invR2);
                        }
                        wz = (z >= zlo && z <= zhi) ? wz : 0.f;
                        w[z] = wz;
                        ph[z] += amp * wz;
                    }
                    if (sp.velocity)
                        for (int z = zlo; z <= zhi; ++z)
                            if (w[z] > 0.f) {
                                wsum[row | z] += amp * w[z];
                                vel[row | z] += amp * w[z] * openvdb::Vec3s(p.vx[pi], p.vy[pi], p.vz[pi]);
                            }
                }
            }
        };
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 4), [&](const auto& r) {
            std::vector<float> phi(512), wsum(512);
            std::vector<openvdb::Vec3s> vel(512);
            for (std::size_t l = r.begin(); l != r.end(); ++l) {
                std::fill(phi.begin(), phi.end(), 0.f);
                if (sp.velocity) {
                    std::fill(wsum.begin(), wsum.end(), 0.f);
                    std::fill(vel.begin(), vel.end(), openvdb::Vec3s(0.f));
                }
                const openvdb::Coord org = leaves[l]->origin();
                const openvdb::Coord bc = leafBin[l];
                for (int c = -reach; c <= reach; ++c)
                    for (int b = -reach; b <= reach; ++b)
                        for (int a = -reach; a <= reach; ++a) {
                            const int i = bc.x() + a - bins.origin.x(), j = bc.y() + b - bins.origin.y(),
                                      k = bc.z() + c - bins.origin.z();
                            if (i < 0 || j < 0 || k < 0 || i >= bins.dims[0] || j >= bins.dims[1] ||
                                k >= bins.dims[2])
                                continue;
                            const std::size_t bi = bins.index(i, j, k);
                            for (uint32_t q = bins.start[bi]; q < bins.start[bi + 1]; ++q) {
                                const uint32_t pi = bins.order[q];
                                if (aniso) splat.template operator()<true>(pi, org, phi, wsum, vel);
                                else splat.template operator()<false>(pi, org, phi, wsum, vel);
                            }
                        }
                auto* leaf = leaves[l];
                for (int o = 0; o < 512; ++o) {
                    if (phi[o] > 0.f) leaf->setValueOn(openvdb::Index(o), phi[o]);
                    else leaf->setValueOff(openvdb::Index(o), 0.f);
                }
                if (sp.velocity)
                    for (int o = 0; o < 512; ++o) {
                        if (wsum[o] > 0.f) vleaves[l]->setValueOn(openvdb::Index(o), vel[o] / wsum[o]);
                        else vleaves[l]->setValueOff(openvdb::Index(o), openvdb::Vec3s(0.f));
                    }
            }
        });
        openvdb::tools::pruneInactive(out.density->tree());
        if (sp.velocity) openvdb::tools::pruneInactive(out.velocity->tree());
    }
    out.timings.field = since(t0);

    // Mesh phi = iso directly; volumeToMesh takes values below the iso as
    // inside, so its winding is inward here and flipIfInward turns it.
    const auto t1 = Clock::now();
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> tris;
    std::vector<openvdb::Vec4I> quads;
    openvdb::tools::volumeToMesh(*out.density, points, tris, quads, double(iso), 0.0);
    out.levelSet = distanceFromField(*out.density, iso, 3.f);
    bool filtered = (sp.smoothingIterations > 0 || sp.offset != 0.f) && !points.empty();
    if (filtered) {
        // Volumes and areas from the meshes themselves (what is written),
        // not from the level set: before the filter's first pass renormalises
        // it, the level set's first-order distances make OpenVDB's
        // levelSetVolume disagree with the mesh by several per cent.
        auto remesh = [&] {
            points.clear();
            tris.clear();
            quads.clear();
            openvdb::tools::volumeToMesh(*out.levelSet, points, tris, quads, 0.0, 0.0);
        };
        openvdb::tools::LevelSetFilter<openvdb::FloatGrid> filter(*out.levelSet);
        SurfaceFiltering& fl = out.filtering;
        fl.volumeBefore = meshVolumeAndArea(points, tris, quads).first;
        for (int i = 0; i < sp.smoothingIterations; ++i) filter.gaussian(1);
        remesh();
        auto [volume, area] = meshVolumeAndArea(points, tris, quads);
        fl.volumeSmoothed = fl.volumeAfter = volume;
        // Give back what the passes took: move out by (V0 - V) / A, again
        // while more than 0.1 % off (the area changes as the surface moves).
        for (int round = 0; sp.preserveVolume && sp.smoothingIterations > 0 && round < 4; ++round) {
            if (!(std::fabs(fl.volumeAfter - fl.volumeBefore) > 1e-3 * fl.volumeBefore) || !(area > 0)) break;
            const double grow = (fl.volumeBefore - fl.volumeAfter) / area;
            filter.offset(float(-grow));  // a level set's offset moves it inwards
            fl.volumeCorrection += grow;
            remesh();
            std::tie(volume, area) = meshVolumeAndArea(points, tris, quads);
            fl.volumeAfter = volume;
        }
        if (sp.offset != 0.f) {
            filter.offset(-sp.offset);
            remesh();
        }
    }
    if (sp.minComponentVolume > 0 && !points.empty()) {
        if (dropSmallComponents(out, sp, filtered, fieldReach)) {
            points.clear();
            tris.clear();
            quads.clear();
            openvdb::tools::volumeToMesh(*out.levelSet, points, tris, quads, 0.0, 0.0);
            filtered = true;  // the mesh and its normals now come from the level set
        }
    }
    out.levelSet->setName("surface");
    out.levelSet->setGridClass(openvdb::GRID_LEVEL_SET);
    out.timings.levelSet = since(t1);

    const auto t2 = Clock::now();
    TriangleMesh& m = out.mesh;
    m.vertices.resize(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) m.vertices[i] = {points[i][0], points[i][1], points[i][2]};
    m.triangles.reserve(tris.size() + 2 * quads.size());
    for (const auto& t : tris) m.triangles.push_back({t[0], t[1], t[2]});
    for (const auto& q : quads) {
        m.triangles.push_back({q[0], q[1], q[2]});
        m.triangles.push_back({q[0], q[2], q[3]});
    }
    flipIfInward(m);
    // Normals: -grad phi (the field falls outwards), central differences.
    m.normals.resize(m.vertices.size());
    const openvdb::FloatGrid& field = filtered ? *out.levelSet : *out.density;
    const float sign = filtered ? 1.f : -1.f;  // SDF grows outwards
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, m.vertices.size(), 1024), [&](const auto& r) {
        // GridSampler keeps a reference to the accessor: it must outlive the
        // sampler (a temporary here was a use-after-scope, found by ASan).
        const openvdb::FloatGrid::ConstAccessor acc = field.getConstAccessor();
        openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> s(acc, field.transform());
        const double e = 0.5 * dx;
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            const auto& v = m.vertices[i];
            const openvdb::Vec3d c(v[0], v[1], v[2]);
            openvdb::Vec3d g(s.wsSample(c + openvdb::Vec3d(e, 0, 0)) - s.wsSample(c - openvdb::Vec3d(e, 0, 0)),
                             s.wsSample(c + openvdb::Vec3d(0, e, 0)) - s.wsSample(c - openvdb::Vec3d(0, e, 0)),
                             s.wsSample(c + openvdb::Vec3d(0, 0, e)) - s.wsSample(c - openvdb::Vec3d(0, 0, e)));
            g *= sign;
            const double len = g.length();
            m.normals[i] = len > 0 ? std::array<float, 3>{float(g[0] / len), float(g[1] / len), float(g[2] / len)}
                                   : std::array<float, 3>{0.f, 1.f, 0.f};
        }
    });
    // Vertex velocity for motion blur: the `vel` grid (the kernel-weighted
    // mean of the particles' velocities) sampled trilinearly. At the
    // defaults the surface is within 0.8 spacings of a particle and `vel` is
    // active up to R (two spacings) from one, so all eight corners around a
    // vertex hold a mean; with R barely above the lone-particle radius the
    // outermost corners are inactive (zero) and the rim's velocity is low.
    if (sp.velocity) {
        m.velocities.resize(m.vertices.size());
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, m.vertices.size(), 1024), [&](const auto& r) {
            const openvdb::Vec3SGrid::ConstAccessor acc = out.velocity->getConstAccessor();
            openvdb::tools::GridSampler<openvdb::Vec3SGrid::ConstAccessor, openvdb::tools::BoxSampler> s(
                acc, out.velocity->transform());
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                const auto& v = m.vertices[i];
                const openvdb::Vec3s u = s.wsSample(openvdb::Vec3d(v[0], v[1], v[2]));
                m.velocities[i] = {u[0], u[1], u[2]};
            }
        });
    }
    out.timings.mesh = since(t2);
    return out;
}

} // namespace sphfx
