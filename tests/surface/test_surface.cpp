// Surfacing: metaball and anisotropic fields -> closed, manifold, outward
// mesh (checked with CGAL Polygon_mesh_processing), sphere radius, volume,
// flat faces, determinism.
#include "anisotropy.h"
#include "reference_scenes.h"
#include "solver.h"
#include "sources.h"
#include "surfacer.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/connected_components.h>
#include <CGAL/Polygon_mesh_processing/manifoldness.h>
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Polygon_mesh_processing/orientation.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>
#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <vector>

using namespace sphfx;
namespace PMP = CGAL::Polygon_mesh_processing;
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using SM = CGAL::Surface_mesh<K::Point_3>;

namespace {
struct Built {
    SM sm;
    std::size_t rejectedFaces = 0;
};
// Build a halfedge mesh; a face the structure refuses means a non-manifold
// edge or inconsistent orientation.
Built toSurfaceMesh(const TriangleMesh& m) {
    Built b;
    std::vector<SM::Vertex_index> v;
    for (const auto& p : m.vertices) v.push_back(b.sm.add_vertex(K::Point_3(p[0], p[1], p[2])));
    for (const auto& t : m.triangles)
        if (b.sm.add_face(v[t[0]], v[t[1]], v[t[2]]) == SM::null_face()) ++b.rejectedFaces;
    return b;
}

void expectClosedManifoldOutward(const TriangleMesh& m, const char* what) {
    ASSERT_FALSE(m.empty()) << what;
    std::set<std::array<float, 3>> unique(m.vertices.begin(), m.vertices.end());
    EXPECT_EQ(unique.size(), m.vertices.size()) << what << ": duplicate vertices";
    EXPECT_EQ(m.normals.size(), m.vertices.size());
    Built b = toSurfaceMesh(m);
    EXPECT_EQ(b.rejectedFaces, 0u) << what << ": non-manifold or inconsistently wound faces";
    EXPECT_TRUE(CGAL::is_closed(b.sm)) << what;
    std::size_t nm = 0;
    for (auto v : b.sm.vertices()) nm += PMP::is_non_manifold_vertex(v, b.sm) ? 1 : 0;
    EXPECT_EQ(nm, 0u) << what << ": non-manifold vertices";
    EXPECT_TRUE(PMP::is_outward_oriented(b.sm)) << what;
    EXPECT_FALSE(PMP::does_self_intersect(b.sm)) << what;
}

ParticleFrame lattice(float s, float radius, float cx, float cy, float cz) {
    ParticleFrame p;
    const int n = int(radius / s) + 1;
    uint32_t id = 0;
    for (int i = -n; i <= n; ++i)
        for (int j = -n; j <= n; ++j)
            for (int k = -n; k <= n; ++k) {
                const float x = i * s, y = j * s, z = k * s;
                if (x * x + y * y + z * z > radius * radius) continue;
                p.px.push_back(cx + x);
                p.py.push_back(cy + y);
                p.pz.push_back(cz + z);
                p.vx.push_back(1.f);
                p.vy.push_back(0.f);
                p.vz.push_back(0.f);
                p.density.push_back(1000.f);
                p.id.push_back(id++);
            }
    return p;
}
/// Append `from`'s particles to `to`, at rest, with ids after `to`'s.
void appendAtRest(ParticleFrame& to, const ParticleFrame& from) {
    for (std::size_t i = 0; i < from.size(); ++i) {
        to.px.push_back(from.px[i]);
        to.py.push_back(from.py[i]);
        to.pz.push_back(from.pz[i]);
        to.vx.push_back(0);
        to.vy.push_back(0);
        to.vz.push_back(0);
        to.density.push_back(1000);
        to.id.push_back(uint32_t(to.id.size()));
    }
}
} // namespace

TEST(Surface, LoneParticleIsASphereOfTheStatedRadius) {
    ParticleFrame p = lattice(1.f, 0.f, 0.013f, -0.4f, 0.21f);  // one particle, off the voxel grid
    ASSERT_EQ(p.size(), 1u);
    SurfaceParams sp;
    sp.kernelRadius = 0.2f;
    sp.particleSpacing = 0.1f;
    sp.voxelSize = 0.01f;
    for (auto method : {SurfaceParams::Method::Metaball, SurfaceParams::Method::Anisotropic}) {
        sp.method = method;
        const SurfaceResult r = surfaceParticles(p, sp);
        expectClosedManifoldOutward(r.mesh, "lone particle");
        const double r0 = loneParticleRadius(sp);
        if (method == SurfaceParams::Method::Metaball) {
            EXPECT_NEAR(r0, 0.2 * std::sqrt(1 - std::cbrt(faceIsoValue(0.1, 0.2))), 1e-6);
        } else {  // an isolated kernel: a sphere of k_n R = 0.5 R at most
            EXPECT_GT(r0, 0.2 * sp.kernelRadius);
            EXPECT_LT(r0, 0.5 * sp.kernelRadius);
        }
        for (const auto& v : r.mesh.vertices) {
            const double d = std::sqrt(std::pow(v[0] - 0.013, 2) + std::pow(v[1] + 0.4, 2) + std::pow(v[2] - 0.21, 2));
            ASSERT_NEAR(d, r0, sp.voxelSize);
        }
        // normals point away from the centre
        for (std::size_t i = 0; i < r.mesh.vertices.size(); ++i) {
            const auto& v = r.mesh.vertices[i];
            const auto& n = r.mesh.normals[i];
            EXPECT_GT(n[0] * (v[0] - 0.013) + n[1] * (v[1] + 0.4) + n[2] * (v[2] - 0.21), 0.0);
        }
    }
}

TEST(Surface, PackedSphereIsClosedAndHoldsTheParticlesVolume) {
    const float s = 0.01f;
    // centred near the origin: the ball straddles VDB leaves in all octants
    ParticleFrame p = lattice(s, 10 * s, 0.003f, -0.002f, 0.001f);
    SurfaceParams sp;
    sp.kernelRadius = 2 * s;
    sp.particleSpacing = s;
    sp.voxelSize = 0.5f * s;
    const SurfaceResult r = surfaceParticles(p, sp);
    expectClosedManifoldOutward(r.mesh, "packed sphere");
    Built b = toSurfaceMesh(r.mesh);
    const double vol = PMP::volume(b.sm), expected = double(p.size()) * s * s * s;
    std::printf("packed sphere: %zu particles, %zu triangles, volume %.4g vs N s^3 %.4g (%.2f%%)\n", p.size(),
                r.mesh.triangles.size(), vol, expected, 100 * (vol / expected - 1));
    EXPECT_NEAR(vol / expected, 1.0, 0.03);
}

TEST(Surface, SmoothingKeepsTheVolumeWithinOnePercent) {
    // Gaussian passes on the level set round edges and corners off and so
    // shrink the fluid; with preserve_volume (the default) the surface is
    // moved back out until it holds its unsmoothed volume.
    const float s = 0.01f;
    ParticleFrame ball = lattice(s, 10 * s, 0.003f, -0.002f, 0.001f);
    ParticleFrame block;
    for (int i = 0; i < 24; ++i)
        for (int j = 0; j < 12; ++j)
            for (int k = 0; k < 12; ++k) {
                block.px.push_back((i + 0.5f) * s);
                block.py.push_back((j + 0.5f) * s);
                block.pz.push_back((k + 0.5f) * s);
                block.vx.push_back(0);
                block.vy.push_back(0);
                block.vz.push_back(0);
                block.density.push_back(1000);
                block.id.push_back(uint32_t(block.id.size()));
            }
    for (const auto& [name, p] : {std::pair{"ball", &ball}, std::pair{"block", &block}}) {
        SurfaceParams sp;
        sp.kernelRadius = 2 * s;
        sp.particleSpacing = s;
        sp.voxelSize = 0.5f * s;
        auto volume = [&](const SurfaceParams& q, SurfaceResult* keep = nullptr) {
            SurfaceResult r = surfaceParticles(*p, q);
            if (keep || q.smoothingIterations == 0) expectClosedManifoldOutward(r.mesh, name);
            Built b = toSurfaceMesh(r.mesh);
            const double v = PMP::volume(b.sm);
            if (keep) *keep = std::move(r);
            return v;
        };
        const double v0 = volume(sp);
        for (int passes : {2, 8}) {
            sp.smoothingIterations = passes;
            sp.preserveVolume = false;
            const double shrunk = volume(sp);
            sp.preserveVolume = true;
            SurfaceResult r;
            const double kept = volume(sp, &r);
            std::printf("%s, %d passes: unsmoothed %.5g m^3, smoothed %+.2f %%, volume-preserving %+.3f %% "
                        "(moved out %.3g voxels)\n",
                        name, passes, v0, 100 * (shrunk / v0 - 1), 100 * (kept / v0 - 1),
                        r.filtering.volumeCorrection / sp.voxelSize);
            EXPECT_NEAR(kept / v0, 1.0, 0.01) << name << ", " << passes << " passes";
            // the filter's own measure agrees with the mesh's
            EXPECT_NEAR(r.filtering.volumeAfter / r.filtering.volumeBefore, 1.0, 2e-3) << name;
            EXPECT_GT(r.filtering.volumeCorrection, 0.0) << name;
        }
    }
}

TEST(Surface, OffsetMovesTheSurfaceByTheGivenDistance) {
    // A lone particle is a sphere of known radius: an offset of d metres
    // makes it a sphere of radius r0 + d, out and in, beyond the level
    // set's narrow band (3 voxels) too.
    ParticleFrame p = lattice(1.f, 0.f, 0.013f, -0.4f, 0.21f);
    SurfaceParams sp;
    sp.kernelRadius = 0.2f;
    sp.particleSpacing = 0.1f;
    sp.voxelSize = 0.01f;
    const double r0 = loneParticleRadius(sp);
    for (float d : {0.05f, 0.012f, -0.03f}) {
        sp.offset = d;
        const SurfaceResult r = surfaceParticles(p, sp);
        expectClosedManifoldOutward(r.mesh, "offset sphere");
        double worst = 0;
        for (const auto& v : r.mesh.vertices) {
            const double dist =
                std::sqrt(std::pow(v[0] - 0.013, 2) + std::pow(v[1] + 0.4, 2) + std::pow(v[2] - 0.21, 2));
            worst = std::max(worst, std::fabs(dist - (r0 + d)));
        }
        std::printf("offset %+.3f m: radius %.4f m expected, largest vertex error %.2f voxels\n", d, r0 + d,
                    worst / sp.voxelSize);
        EXPECT_LT(worst, sp.voxelSize) << "offset " << d;
    }
}

TEST(Surface, PiecesSmallerThanTheMinimumVolumeAreDroppedEverywhere) {
    // A ball of ~2,100 particles and three stray drops (one particle each,
    // the nearest 3 kernel radii from the ball's surface): with a minimum
    // volume between a drop's and the ball's, the mesh, the level set and
    // the fog keep only the ball, and the ball is as it was.
    const float s = 0.01f;
    ParticleFrame p = lattice(s, 8 * s, 0, 0, 0);
    const std::array<std::array<float, 3>, 3> drops{{{0.2f, 0.05f, 0.f}, {0.f, 0.14f, 0.01f}, {-0.15f, -0.1f, 0.f}}};
    for (const auto& d : drops) appendAtRest(p, lattice(1.f, 0.f, d[0], d[1], d[2]));
    SurfaceParams sp;
    sp.kernelRadius = 2 * s;
    sp.particleSpacing = s;
    sp.voxelSize = 0.5f * s;
    const SurfaceResult all = surfaceParticles(p, sp);
    Built a = toSurfaceMesh(all.mesh);
    auto fa = a.sm.add_property_map<SM::Face_index, std::size_t>("f:cc").first;
    ASSERT_EQ(PMP::connected_components(a.sm, fa), 4u);
    const double drop = 4.0 / 3.0 * M_PI * std::pow(loneParticleRadius(sp), 3);
    const double ball = PMP::volume(a.sm) - 3 * drop;
    {
        sp.minComponentVolume = 10 * drop;  // far below the ball (~240 drops)
        const SurfaceResult r = surfaceParticles(p, sp);
        expectClosedManifoldOutward(r.mesh, "ball without drops");
        Built b = toSurfaceMesh(r.mesh);
        auto fb = b.sm.add_property_map<SM::Face_index, std::size_t>("f:cc").first;
        EXPECT_EQ(PMP::connected_components(b.sm, fb), 1u);
        EXPECT_EQ(r.filtering.components, 4u);
        EXPECT_EQ(r.filtering.componentsRemoved, 3u);
        EXPECT_GT(r.filtering.volumeRemoved, 0.0);
        EXPECT_NEAR(PMP::volume(b.sm) / ball, 1.0, 0.01);
        for (const auto& v : r.mesh.vertices) EXPECT_LT(std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), 0.1);
        // the drops are gone from the level set (outside) and the fog (no density)
        auto ls = r.levelSet->getConstAccessor();
        auto fog = r.density->getConstAccessor();
        for (const auto& d : drops) {
            const openvdb::Coord c = r.levelSet->transform().worldToIndexCellCentered(openvdb::Vec3d(d[0], d[1], d[2]));
            EXPECT_GT(ls.getValue(c), 0.f) << d[0];
            EXPECT_EQ(fog.getValue(c), 0.f) << d[0];
            EXPECT_FALSE(fog.isValueOn(c)) << d[0];
        }
        // the ball's fog is untouched at its centre
        EXPECT_GT(fog.getValue(openvdb::Coord(0, 0, 0)), 0.5f);
        std::printf("%zu pieces, %zu dropped (%.3g m^3 measured, 3 drops %.3g m^3 as spheres), ball %.5g -> %.5g m^3\n",
                    r.filtering.components, r.filtering.componentsRemoved,
                    r.filtering.volumeRemoved, 3 * drop, ball, PMP::volume(b.sm));
    }
    // a piece thick enough to have an inside beyond the level set's band
    // and the clearing's reach (a ball of radius 6 spacings, 12 voxels:
    // under half the big ball's volume) loses its fog inside too
    {
        ParticleFrame q = p;
        appendAtRest(q, lattice(s, 6 * s, -0.3f, 0.2f, 0.f));
        sp.minComponentVolume = 0.5 * ball;
        const SurfaceResult r = surfaceParticles(q, sp);
        EXPECT_EQ(r.filtering.componentsRemoved, 4u);
        const openvdb::Coord c = r.density->transform().worldToIndexCellCentered(openvdb::Vec3d(-0.3, 0.2, 0));
        EXPECT_FALSE(r.density->getConstAccessor().isValueOn(c));
        EXPECT_GT(r.levelSet->getConstAccessor().getValue(c), 0.f);
        EXPECT_GT(r.density->getConstAccessor().getValue(openvdb::Coord(0, 0, 0)), 0.5f);
    }
    // a dropped filament of anisotropic kernels (12 particles in a line,
    // each stretched along it) leaves no fog at all. Its first run ran out
    // of memory: segmentSDF gave a piece whose inside mask was root tiles,
    // and dilating them voxelised the whole index space
    {
        ParticleFrame q = p;
        ParticleFrame line;
        for (int i = 0; i < 12; ++i) appendAtRest(line, lattice(1.f, 0.f, -0.06f + i * s, -0.3f, 0.1f));
        appendAtRest(q, line);
        sp.method = SurfaceParams::Method::Anisotropic;
        sp.minComponentVolume = 0.5 * ball;
        const SurfaceResult r = surfaceParticles(q, sp);
        EXPECT_GE(r.filtering.componentsRemoved, 4u);
        std::size_t left = 0;
        const float reach = 2.5f * sp.kernelRadius;
        for (auto it = r.density->cbeginValueOn(); it; ++it) {
            const openvdb::Vec3d w = r.density->transform().indexToWorld(it.getCoord());
            left += w[0] > -0.06 - reach && w[0] < 0.05 + reach && std::fabs(w[1] + 0.3) < reach &&
                    std::fabs(w[2] - 0.1) < reach;
        }
        EXPECT_EQ(left, 0u) << "fog voxels left around the dropped filament";
        EXPECT_GT(r.density->getConstAccessor().getValue(openvdb::Coord(0, 0, 0)), 0.5f);
        sp.method = SurfaceParams::Method::Metaball;
    }
    // a minimum above everything leaves an empty surface, not an error
    sp.minComponentVolume = 1.0;
    const SurfaceResult none = surfaceParticles(p, sp);
    EXPECT_TRUE(none.mesh.triangles.empty());
}

TEST(Surface, TwoSeparatedBlobsGiveTwoComponents) {
    const float s = 0.01f;
    ParticleFrame a = lattice(s, 4 * s, 0, 0, 0);
    appendAtRest(a, lattice(s, 4 * s, 0.2f, 0.05f, 0));
    SurfaceParams sp;
    sp.kernelRadius = 2 * s;
    sp.particleSpacing = s;
    sp.voxelSize = 0.5f * s;
    const SurfaceResult r = surfaceParticles(a, sp);
    expectClosedManifoldOutward(r.mesh, "two blobs");
    Built m = toSurfaceMesh(r.mesh);
    auto fcc = m.sm.add_property_map<SM::Face_index, std::size_t>("f:cc").first;
    EXPECT_EQ(PMP::connected_components(m.sm, fcc), 2u);
}

TEST(Surface, RandomCloudAcrossManyLeavesHasNoCracks) {
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(-0.15f, 0.15f);
    ParticleFrame p;
    for (int i = 0; i < 4000; ++i) {
        const float x = u(rng), y = u(rng), z = u(rng);
        if (x * x + y * y + z * z > 0.15f * 0.15f) continue;
        p.px.push_back(x);
        p.py.push_back(y);
        p.pz.push_back(z);
        p.vx.push_back(0);
        p.vy.push_back(0);
        p.vz.push_back(0);
        p.density.push_back(1000);
        p.id.push_back(uint32_t(i));
    }
    SurfaceParams sp;
    sp.kernelRadius = 0.04f;
    sp.particleSpacing = 0.02f;
    sp.voxelSize = 0.006f;  // leaves of 4.8 cm: the cloud spans ~7 per axis
    expectClosedManifoldOutward(surfaceParticles(p, sp).mesh, "random cloud");
    sp.method = SurfaceParams::Method::Anisotropic;  // kernels stretched up to twice R: reach across leaves
    const SurfaceResult a = surfaceParticles(p, sp);
    EXPECT_GT(a.stretchedKernels, p.size() / 2);
    expectClosedManifoldOutward(a.mesh, "random cloud, anisotropic");
}

TEST(Surface, VertexVelocityOfATranslatingBlockIsItsVelocity) {
    // Motion blur needs the fluid's velocity on the mesh: a block moving at
    // a known velocity gives it at every vertex, within 1 %.
    ParticleFrame p = lattice(0.01f, 0.06f, 0.3f, 0.2f, 0.1f);
    const float v[3] = {0.3f, -2.0f, 0.7f};
    for (std::size_t i = 0; i < p.size(); ++i) p.vx[i] = v[0], p.vy[i] = v[1], p.vz[i] = v[2];
    SurfaceParams sp;
    sp.particleSpacing = 0.01f;
    sp.velocity = true;
    const SurfaceResult r = surfaceParticles(p, sp);
    ASSERT_FALSE(r.mesh.empty());
    ASSERT_EQ(r.mesh.velocities.size(), r.mesh.vertices.size());
    const double speed = std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]);
    double worst = 0;
    for (const auto& u : r.mesh.velocities) {
        const double d[3] = {u[0] - v[0], u[1] - v[1], u[2] - v[2]};
        worst = std::max(worst, std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / speed);
    }
    EXPECT_LE(worst, 0.01) << r.mesh.vertices.size() << " vertices";
    sp.velocity = false;
    EXPECT_TRUE(surfaceParticles(p, sp).mesh.velocities.empty());
}

TEST(Surface, EmptyFrameGivesEmptyMeshAndGrids) {
    SurfaceParams sp;
    const SurfaceResult r = surfaceParticles(ParticleFrame{}, sp);
    EXPECT_TRUE(r.mesh.empty());
    EXPECT_EQ(r.density->activeVoxelCount(), 0u);
    EXPECT_EQ(r.levelSet->activeVoxelCount(), 0u);
}

TEST(Surface, BitwiseIdenticalAcrossRunsAndThreadCounts) {
    const float s = 0.01f;
    ParticleFrame p = lattice(s, 8 * s, 0.001f, 0.002f, 0.003f);
    std::mt19937 rng(1);
    std::normal_distribution<float> nd(0.f, 0.2f * s);
    for (std::size_t i = 0; i < p.size(); ++i) p.px[i] += nd(rng);
    SurfaceParams sp;
    sp.kernelRadius = 2 * s;
    sp.particleSpacing = s;
    sp.voxelSize = 0.5f * s;
    sp.velocity = true;
    for (auto method : {SurfaceParams::Method::Metaball, SurfaceParams::Method::Anisotropic}) {
    sp.method = method;
    auto runWith = [&](int threads) {
        SurfaceResult r;
        tbb::task_arena(threads).execute([&] { r = surfaceParticles(p, sp); });
        return r;
    };
    const SurfaceResult a = runWith(2), b = runWith(2), c = runWith(1);
    for (const SurfaceResult* x : {&b, &c}) {
        EXPECT_EQ(a.mesh.vertices, x->mesh.vertices);
        EXPECT_EQ(a.mesh.triangles, x->mesh.triangles);
        EXPECT_EQ(a.mesh.normals, x->mesh.normals);
        ASSERT_EQ(a.density->activeVoxelCount(), x->density->activeVoxelCount());
        auto acc = x->density->getConstAccessor();
        for (auto it = a.density->cbeginValueOn(); it; ++it) ASSERT_EQ(*it, acc.getValue(it.getCoord()));
        auto lacc = x->levelSet->getConstAccessor();
        for (auto it = a.levelSet->cbeginValueOn(); it; ++it) ASSERT_EQ(*it, lacc.getValue(it.getCoord()));
    }
    // the splatted velocity is the particles' (all move at +x 1 m/s)
    for (auto it = a.velocity->cbeginValueOn(); it; ++it) ASSERT_NEAR((*it)[0], 1.f, 1e-5);
    }
}

namespace {
/// A box of particles on the lattice of spacing s: nx x ny x nz, the top
/// layer's centres at y = 0 (face at s/2), corner at x = z = 0.
ParticleFrame slab(float s, int nx, int ny, int nz) {
    ParticleFrame p;
    for (int j = 0; j < ny; ++j)
        for (int k = 0; k < nz; ++k)
            for (int i = 0; i < nx; ++i) {
                const std::size_t q = p.append(1, false, 0, false);
                p.px[q] = i * s, p.py[q] = -j * s, p.pz[q] = k * s;
                p.vx[q] = p.vy[q] = p.vz[q] = 0, p.density[q] = 1000, p.id[q] = uint32_t(q);
            }
    return p;
}
/// RMS angle [degrees] from +y of the upward vertex normals within a
/// spacing of the highest vertex, at least `margin` inside [0, xmax] x [0, zmax].
double topFaceNormalRmsDegrees(const TriangleMesh& m, float s, float xmax, float zmax, float margin) {
    float top = -1e30f;
    for (const auto& v : m.vertices) top = std::max(top, v[1]);
    double sum = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < m.vertices.size(); ++i) {
        const auto& v = m.vertices[i];
        if (v[1] < top - s || m.normals[i][1] < 0.5f || v[0] < margin || v[0] > xmax - margin || v[2] < margin ||
            v[2] > zmax - margin)
            continue;
        const double a = std::acos(std::min(1.0, double(m.normals[i][1])));
        sum += a * a;
        ++n;
    }
    EXPECT_GT(n, 100u);
    return std::sqrt(sum / double(n)) * 180.0 / M_PI;
}
} // namespace

TEST(Surface, AnisotropicKernelsAreTheMetaballInsideAndFlatOnAFace) {
    const float s = 0.01f;
    const ParticleFrame p = slab(s, 20, 12, 20);
    AnisotropyParams ap;
    ap.kernelRadius = 2 * s;
    ap.particleSpacing = s;
    const AnisotropicKernels k = anisotropicKernels(p, ap);
    const float R2 = ap.kernelRadius * ap.kernelRadius;
    auto at = [&](int i, int j, int kk) { return std::size_t((j * 20 + kk) * 20 + i); };
    // deep inside (a full neighbourhood within 2R = 4 s): exactly the isotropic kernel
    const std::size_t in = at(10, 6, 10);
    EXPECT_NEAR(k.amplitude[in], 1.f, 1e-5);
    for (int d : {0, 3, 5}) EXPECT_NEAR(k.m[in][std::size_t(d)] * R2, 1.f, 1e-5);
    for (int d : {1, 2, 4}) EXPECT_NEAR(k.m[in][std::size_t(d)] * R2, 0.f, 1e-5);
    EXPECT_FLOAT_EQ(k.cy[in], p.py[in]);  // no smoothing by default
    // the middle of the top face: thinner along the normal (y) than along the face
    const std::size_t top = at(10, 0, 10);
    EXPECT_GT(k.m[top][3], 1.5f * k.m[top][0]);
    EXPECT_NEAR(k.m[top][0], k.m[top][5], 1e-3f * k.m[top][0]);
    EXPECT_GT(k.amplitude[top], 1.f);  // same volume, so a higher peak
    EXPECT_LT(k.half[top][1], k.half[top][0]);
    // smoothing moves the face's centres towards their neighbours (down)
    ap.smoothing = 0.5f;
    const AnisotropicKernels sm = anisotropicKernels(p, ap);
    EXPECT_LT(sm.cy[top], p.py[top] - 0.2f * s);
    EXPECT_NEAR(sm.cy[in], p.py[in], 1e-6f);
    // parameters out of range are refused
    ap.maxStretch = 0.5f;
    EXPECT_THROW(anisotropicKernels(p, ap), std::invalid_argument);
}

TEST(Surface, AnisotropicFaceOfASettledPoolIsFlatterThanTheMetaballOne) {
    // Water settled 0.3 s in a 0.16 x 0.05 x 0.1 m box at 4 mm (the default
    // solver): its free surface is flat, but the metaball shows each surface
    // particle as a bump (what shading shows). bench/surface_quality measures
    // the larger pool of issue 14: metaball 3.6 degrees RMS, anisotropic 1.4.
    // At 0.3 s the pool still moves at 30-40 mm/s and the figure is one draw
    // of its particles' arrangement: over 11 fill heights 0.0496-0.0506 m the
    // anisotropic face read 0.87-1.83 degrees (one above 1.5) before 0.3.6
    // and 0.88-1.67 (one above 1.5) after it, where 0.3.6 changed only the
    // last bits of WCSPH's sums. So three fills, and their median is the
    // figure: one draw above the target no longer decides, two would.
    const float s = 0.004f, size[3] = {0.16f, 0.08f, 0.1f};
    std::vector<double> metaball, aniso;
    for (const float fill : {0.0498f, 0.05f, 0.0502f}) {
        const SimParams sim = poolScene(size, fill, s);
        const Box3& pool = sim.domain;
        uint32_t id = 0;
        auto solver = makeSolver(sim, buildInitialParticles(sim, id), id);
        solver->advanceTo(0.3, 1);
        const ParticleFrame& p = solver->particles();
        SurfaceParams sp;
        sp.kernelRadius = 2 * s;
        sp.particleSpacing = s;
        sp.voxelSize = 0.5f * s;
        const SurfaceResult m = surfaceParticles(p, sp);
        metaball.push_back(topFaceNormalRmsDegrees(m.mesh, s, pool.max[0], pool.max[2], 6 * s));
        sp.method = SurfaceParams::Method::Anisotropic;
        const SurfaceResult a = surfaceParticles(p, sp);
        expectClosedManifoldOutward(a.mesh, "settled pool, anisotropic");
        aniso.push_back(topFaceNormalRmsDegrees(a.mesh, s, pool.max[0], pool.max[2], 6 * s));
        std::printf("settled pool filled to %.4f m, top-face normals RMS from vertical: metaball %.2f deg, "
                    "anisotropic %.2f deg\n",
                    fill, metaball.back(), aniso.back());
        // the face stays where the metaball's is (both isos are face-calibrated)
        EXPECT_NEAR(boundsOf(a.mesh).max[1], boundsOf(m.mesh).max[1], 0.5f * s);
    }
    auto median = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v[v.size() / 2];
    };
    EXPECT_LE(median(aniso), 1.5);  // issue 14's target
    EXPECT_LT(median(aniso), 0.6 * median(metaball));
}

TEST(Surface, AnisotropicKeepsASparseSheetWholeWhereTheMetaballBeadsIt) {
    // A splash's sheet, one particle thick and stretched: 40 x 40 particles
    // 2.25 spacings apart, each up to a quarter spacing off the plane. The
    // metaball splits it into hundreds of pieces (measured: 332); the
    // anisotropic disc kernels keep it in one piece but for particles with
    // at most N_eps = 6 neighbours within 2R (the four corners: beads).
    const float s = 0.01f, gap = 2.25f * s;
    ParticleFrame p;
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(-0.25f * s, 0.25f * s);
    for (int a = 0; a < 40; ++a)
        for (int c = 0; c < 40; ++c) {
            const std::size_t q = p.append(1, false, 0, false);
            p.px[q] = a * gap, p.py[q] = u(rng), p.pz[q] = c * gap;
            p.vx[q] = p.vy[q] = p.vz[q] = 0, p.density[q] = 1000, p.id[q] = uint32_t(q);
        }
    SurfaceParams sp;
    sp.kernelRadius = 2 * s;
    sp.particleSpacing = s;
    sp.voxelSize = 0.5f * s;
    auto largestShare = [](const TriangleMesh& m, std::size_t& pieces) {
        Built b = toSurfaceMesh(m);
        auto fcc = b.sm.add_property_map<SM::Face_index, std::size_t>("f:cc").first;
        pieces = PMP::connected_components(b.sm, fcc);
        std::map<std::size_t, std::size_t> faces;
        for (auto f : b.sm.faces()) ++faces[fcc[f]];
        std::size_t most = 0;
        for (const auto& [id, count] : faces) most = std::max(most, count);
        return double(most) / double(b.sm.number_of_faces());
    };
    std::size_t metaPieces = 0, anisoPieces = 0;
    const double meta = largestShare(surfaceParticles(p, sp).mesh, metaPieces);
    sp.method = SurfaceParams::Method::Anisotropic;
    const double aniso = largestShare(surfaceParticles(p, sp).mesh, anisoPieces);
    std::printf("sparse sheet: metaball %zu pieces (largest %.1f %% of the faces), anisotropic %zu (%.1f %%)\n",
                metaPieces, 100 * meta, anisoPieces, 100 * aniso);
    EXPECT_GE(metaPieces, 100u);
    EXPECT_LE(anisoPieces, 5u);
    EXPECT_GE(aniso, 0.99);
}
