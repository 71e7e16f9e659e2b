// What scene features cost, and which collider distance wins.
//
//   bench_scene [--spacing S] [--frames N] [--reps R]
//
// Runs configs/torus_box.yaml (coarsened to S, first N frames) in one
// process, each variant R times interleaved, and prints wall seconds as a
// ratio to the scene without any collider, emitter or force (the minimum
// over repetitions: the machines are shared). Variants:
//   none          no collider, no forces (the baseline)
//   levelset      the torus as an OpenVDB narrow-band level set (what sphfx uses)
//   cgal_aabb     the torus as exact distances: CGAL AABB tree + Side_of_triangle_mesh
//   far_collider  the level-set torus moved out of the fluid's reach
//   zero_forces   a zero-strength wind and vortex (dropped before the run)
//   vortex        a vortex field over the whole tank
//   wind_turb     wind with turbulence over the whole tank
//   emitter       a disc emitter (1000 particles/s)
//   inviscid      viscosity 0 (the viscosity term is compiled out)
// and the cache write with and without the optional `fluid` attribute.
// Also the accuracy of the level set against the exact distance at the
// particles near the torus at the end of the run.
#include "mesh_import.h"
#include "particle_cache.h"
#include "shot.h"
#include "solver.h"
#include "sources.h"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Side_of_triangle_mesh.h>
#include <CGAL/Surface_mesh.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>

using namespace sphfx;

namespace {
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Mesh = CGAL::Surface_mesh<K::Point_3>;
using Primitive = CGAL::AABB_face_graph_triangle_primitive<Mesh>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;
using Inside = CGAL::Side_of_triangle_mesh<Mesh, K>;

/// Exact signed distance to a closed mesh with CGAL.
class CgalField final : public ShapeField {
public:
    explicit CgalField(const TriangleMesh& m) {
        std::vector<Mesh::Vertex_index> v;
        for (const auto& p : m.vertices) v.push_back(mesh_.add_vertex(K::Point_3(p[0], p[1], p[2])));
        for (const auto& t : m.triangles) mesh_.add_face(v[t[0]], v[t[1]], v[t[2]]);
        tree_ = std::make_unique<Tree>(faces(mesh_).first, faces(mesh_).second, mesh_);
        tree_->accelerate_distance_queries();
        inside_ = std::make_unique<Inside>(*tree_);
        (*inside_)(K::Point_3(0, 0, 0));  // build lazily-made state before threads share it
        b_ = boundsOf(m);
    }
    struct Q final : ShapeQuery {
        const CgalField* f;
        float distance(const float p[3]) override {
            const K::Point_3 q(p[0], p[1], p[2]);
            const double d = std::sqrt(CGAL::to_double(f->tree_->squared_distance(q)));
            return float((*f->inside_)(q) == CGAL::ON_BOUNDED_SIDE ? -d : d);
        }
        void normal(const float p[3], float n[3]) override {
            const K::Point_3 q(p[0], p[1], p[2]);
            const K::Point_3 c = f->tree_->closest_point(q);
            double d[3] = {p[0] - c.x(), p[1] - c.y(), p[2] - c.z()};
            double l = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            const double sgn = (*f->inside_)(q) == CGAL::ON_BOUNDED_SIDE ? -1 : 1;
            for (int a = 0; a < 3; ++a) n[a] = l > 0 ? float(sgn * d[a] / l) : 0.f;
        }
    };
    std::unique_ptr<ShapeQuery> query() const override {
        auto q = std::make_unique<Q>();
        q->f = this;
        return q;
    }
    Box3 bounds() const override { return b_; }
    float band() const override { return 1e30f; }

private:
    Mesh mesh_;
    std::unique_ptr<Tree> tree_;
    std::unique_ptr<Inside> inside_;
    Box3 b_;
};

double seconds(const SimParams& p, int frames, double fps, ParticleFrame* out = nullptr, uint64_t* hits = nullptr) {
    uint32_t id = 0;
    auto solver = makeSolver(p, buildInitialParticles(p, id));
    const auto t0 = std::chrono::steady_clock::now();
    uint64_t h = 0;
    for (int f = 1; f <= frames; ++f) h += solver->advanceTo(f / fps, f).scene.collisions;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (out) *out = solver->particles();
    if (hits) *hits = h;
    return s;
}
} // namespace

int main(int argc, char** argv) {
    std::string spacing = "0.02";
    int frames = 12, reps = 2;
    for (int i = 1; i + 1 < argc; i += 2) {
        if (!std::strcmp(argv[i], "--spacing")) spacing = argv[i + 1];
        else if (!std::strcmp(argv[i], "--frames")) frames = std::atoi(argv[i + 1]);
        else if (!std::strcmp(argv[i], "--reps")) reps = std::atoi(argv[i + 1]);
    }
    const Shot shot = loadShot(std::string(SPHFX_CONFIGS_DIR) + "/torus_box.yaml", {"particle_spacing=" + spacing});
    const SimParams base = shot.sim;
    const double fps = base.fps;
    SimParams none = base;
    none.scene = {};
    const ImportedMesh torus = [&] {
        MeshTransform tf;
        tf.rotateDegrees = {15, 0, 0};
        tf.translate = {0.5f, 0.3f, 0.5f};
        return importMesh(std::string(SPHFX_CONFIGS_DIR) + "/geometry/torus.obj", tf);
    }();
    SimParams cgal = base;
    cgal.scene.colliders[0].shape = std::make_shared<CgalField>(torus.mesh);
    SimParams far = base;
    far.scene.colliders[0].motion.translate = Track<3>::constant({0, -5, 0});
    SimParams zero = none;
    {
        ForceParams w;
        w.kind = ForceParams::Kind::Wind;
        w.vector = Track<3>::constant({3, 0, 0});
        w.strength = Track<1>::constant({0});
        ForceParams v;
        v.kind = ForceParams::Kind::Vortex;
        v.center = {0.5f, 0, 0.5f};
        v.strength = Track<1>::constant({0});
        zero.scene.forces = {w, v};
    }
    SimParams vortex = none;
    vortex.scene.forces = {zero.scene.forces[1]};
    vortex.scene.forces[0].strength = Track<1>::constant({2});
    vortex.scene.forces[0].radius = 1;
    SimParams wind = none;
    wind.scene.forces = {zero.scene.forces[0]};
    wind.scene.forces[0].strength = Track<1>::constant({0.5});
    wind.scene.forces[0].turbulence = 0.5f;
    wind.scene.forces[0].turbulenceScale = 0.3f;
    SimParams emitter = none;
    {
        EmitterParams e;
        e.center = {0.5f, 0.95f, 0.5f};
        e.normal = {0, -1, 0};
        e.radius = 0.05f;
        e.rate = 1000;
        e.velocity = {0, -1, 0};
        emitter.scene.emitters = {e};
    }
    SimParams inviscid = none;
    inviscid.fluids[0].viscosity = 0;

    const std::vector<std::pair<std::string, const SimParams*>> variants = {
        {"none", &none},         {"levelset", &base},   {"cgal_aabb", &cgal}, {"far_collider", &far},
        {"zero_forces", &zero},  {"vortex", &vortex},   {"wind_turb", &wind}, {"emitter", &emitter},
        {"inviscid", &inviscid}};
    std::map<std::string, double> best;
    std::map<std::string, uint64_t> hits;
    ParticleFrame lsEnd;
    for (int r = 0; r < reps; ++r)
        for (const auto& [name, p] : variants) {
            uint64_t h = 0;
            const double s = seconds(*p, frames, fps, name == "levelset" ? &lsEnd : nullptr, &h);
            best[name] = best.count(name) ? std::min(best[name], s) : s;
            hits[name] = h;
        }
    uint32_t id = 0;
    const std::size_t n = buildInitialParticles(none, id).size();
    std::printf("torus_box, spacing %s m, %zu particles, %d frames, best of %d, %s\n", spacing.c_str(), n, frames, reps,
                "ratios to 'none' measured in this process");
    std::printf("%-14s %10s %10s %12s\n", "variant", "seconds", "ratio", "collisions");
    for (const auto& [name, p] : variants)
        std::printf("%-14s %10.3f %10.3f %12llu\n", name.c_str(), best[name], best[name] / best["none"],
                    (unsigned long long)hits[name]);
    // Level set accuracy against CGAL at the particles near the torus.
    auto ls = base.scene.colliders[0].shape->query();
    auto ex = cgal.scene.colliders[0].shape->query();
    double worst = 0, sum = 0;
    std::size_t near = 0;
    const float s = base.particleSpacing;
    for (std::size_t i = 0; i < lsEnd.size(); ++i) {
        const float x[3] = {lsEnd.px[i], lsEnd.py[i], lsEnd.pz[i]};
        const float e = ex->distance(x);
        if (std::fabs(e) > 2 * s) continue;
        const double d = std::fabs(ls->distance(x) - e);
        worst = std::max(worst, d);
        sum += d;
        ++near;
    }
    std::printf("level set vs exact at %zu particles within 2 spacings: mean |error| %.4f s, max %.4f s "
                "(voxel %.2f s)\n",
                near, near ? sum / near / s : 0.0, worst / s, 0.5);
    // Optional cache attributes: the `fluid` index is written only with
    // several fluids. Same particles, best of 5 writes each.
    {
        ParticleFrame f = lsEnd;
        f.pressure.assign(f.size(), 0.f);
        ParticleFrame g = f;
        g.fluid.assign(g.size(), 0);
        const std::filesystem::path tmp = std::filesystem::temp_directory_path() / "sphfx_bench_cache.vdb";
        auto best = [&](const ParticleFrame& q) {
            double b = 1e30;
            for (int k = 0; k < 5; ++k) {
                const auto t0 = std::chrono::steady_clock::now();
                writeParticleCache(tmp, q, base.kernelRadius(), CacheMetadata{});
                b = std::min(b, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
            }
            return b;
        };
        const double plain = best(f), withFluid = best(g);
        const double a = double(std::filesystem::file_size(tmp));
        best(f);
        const double b = double(std::filesystem::file_size(tmp));
        std::printf("cache write, %zu particles: %.4f s without `fluid`, %.4f s with it (ratio %.3f); %.0f vs %.0f bytes\n",
                    f.size(), plain, withFluid, withFluid / plain, b, a);
        std::filesystem::remove(tmp);
    }
    return 0;
}
