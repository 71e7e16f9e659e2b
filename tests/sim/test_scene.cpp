// Colliders, emitters, open faces and force fields in the WCSPH step loop,
// with analytic shapes (the OpenVDB mesh level set is tested in
// tests/surface/test_mesh_field.cpp).
#include "box_field.h"
#include "mesh_field.h"
#include "reference_scenes.h"
#include "scene.h"
#include "solver.h"
#include "sources.h"

#include "sim_test_util.h"

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <map>
#include <set>
#include <tuple>
#include <numbers>

using namespace sphfx;
using test::box;
using test::expectBitwiseEqual;
using test::initial;

namespace {
using test::BoxField;

SimParams water(const Box3& domain, float spacing, float stiffness = 400.f) {
    SimParams p;
    p.domain = domain;
    p.particleSpacing = spacing;
    FluidParams f;
    f.restDensity = 1000.f;
    f.viscosity = 0.001f;
    f.stiffness = stiffness;
    p.fluids.push_back(f);
    return p;
}

float minDistance(const ParticleFrame& p, const ColliderParams& c, double t) {
    const Pose pose = c.motion.at(t);
    auto q = c.shape->query();
    float m = 1e30f;
    for (std::size_t i = 0; i < p.size(); ++i) {
        const float x[3] = {p.px[i], p.py[i], p.pz[i]};
        float l[3];
        pose.toLocal(x, l);
        m = std::min(m, q->distance(l));
    }
    return m;
}
} // namespace

TEST(Pose, RotatesAboutPivotAndInverts) {
    RigidMotion m;
    m.pivot = {1, 0, 0};
    m.rotateDegrees = Track<3>::constant({0, 90, 0});
    m.translate = Track<3>::constant({0, 2, 0});
    const Pose p = m.at(0);
    const float l[3] = {2, 0, 0};
    float w[3], back[3];
    p.toWorld(l, w);
    // (1,0,0) from the pivot turned 90 degrees about +y is (0,0,-1)
    EXPECT_NEAR(w[0], 1.f, 1e-6);
    EXPECT_NEAR(w[1], 2.f, 1e-6);
    EXPECT_NEAR(w[2], -1.f, 1e-6);
    p.toLocal(w, back);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(back[a], l[a], 1e-6);
}

TEST(Track, InterpolatesLinearlyAndHoldsOutside) {
    Track<1> t{{1.0, 3.0}, {{2.f}, {6.f}}};
    EXPECT_FLOAT_EQ(t.at(0)[0], 2.f);
    EXPECT_FLOAT_EQ(t.at(2)[0], 4.f);
    EXPECT_FLOAT_EQ(t.at(5)[0], 6.f);
}

// A paddle spinning in a tank for a few hundred substeps: no particle gets
// closer than -0.1 spacing to it (inside), none is lost after the start,
// and the fluid is dragged round in the paddle's sense.
namespace {
void spinningPaddle(const std::string& method) {
    const float s = 0.005f;
    SimParams p = water(box(0, 0, 0, 0.16f, 0.12f, 0.16f), s);
    if (method == "dfsph") {
        p.solver.method = "dfsph";
        p.solver.cfl = 0.2;
    }
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.16f, 0.07f, 0.16f));
    ColliderParams c;
    c.shape = std::make_shared<BoxField>(std::array<float, 3>{0.08f, 0.05f, 0.08f},
                                         std::array<float, 3>{0.05f, 0.04f, 0.006f});
    c.motion.pivot = {0.08f, 0.05f, 0.08f};
    c.motion.rotateDegrees = Track<3>{{0.0, 1.0}, {{0, 0, 0}, {0, 720, 0}}};  // 2 turns per second about +y
    c.friction = 0.2f;
    p.scene.colliders.push_back(c);
    auto solver = makeSolver(p, initial(p));
    const std::size_t n0 = solver->particles().size();
    float worst = 1e30f;
    int substeps = 0;
    uint64_t hits = 0, removedAtStart = 0;
    for (int k = 1; k <= 150; ++k) {
        const FrameStats st = solver->advanceTo(k * 1e-3, k);
        substeps += st.substeps;
        hits += st.scene.collisions;
        if (k == 1) removedAtStart = st.scene.removedInCollider;
        worst = std::min(worst, minDistance(solver->particles(), c, k * 1e-3));
    }
    const ParticleFrame& f = solver->particles();
    std::printf("%s paddle: %zu particles (%llu removed inside at t=0), %d substeps, %llu collisions, min distance %.3f s\n",
                method.c_str(), f.size(), (unsigned long long)removedAtStart, substeps, (unsigned long long)hits, worst / s);
    EXPECT_GT(removedAtStart, 0u);  // the fill box overlapped the paddle
    EXPECT_EQ(f.size(), n0);
    if (method == "wcsph") {  // (dfsph: one step per 1 ms frame is all it needs)
        EXPECT_GE(substeps, 300);
    }
    EXPECT_GT(hits, 1000u);
    EXPECT_GE(worst, -0.1f * s);
    // angular momentum about the axis: the paddle turns +y (x -> -z)
    double L = 0;
    for (std::size_t i = 0; i < f.size(); ++i) {
        const double rx = f.px[i] - 0.08, rz = f.pz[i] - 0.08;
        L += rz * f.vx[i] - rx * f.vz[i];
    }
    EXPECT_GT(L, 0.0);
}
} // namespace

TEST(Collider, SpinningPaddleNeverPenetratedAndVolumeKept) { spinningPaddle("wcsph"); }

// The moving-collider row of the extremes for DFSPH: its step follows the
// flow speed, not the sound speed, so the paddle moves farther per substep.
TEST(Collider, DfsphSpinningPaddleNeverPenetratedAndVolumeKept) { spinningPaddle("dfsph"); }

namespace {
/// Fast water onto a slanted plate thinner than the distance a particle
/// covers in one substep; returns how many particles were ever found under it.
int thinPlateLeaks(std::shared_ptr<const ShapeField> plate, std::array<float, 3> half, float s, const char* what,
                   bool swept = true) {
    SimParams p = water(box(-0.1f, -0.1f, -0.05f, 0.1f, 0.1f, 0.05f), s, 100.f);
    p.solver.cfl = 1.0;
    p.scene.openFaces = 0x3f;  // everything that misses the plate leaves
    ColliderParams c;
    c.shape = std::move(plate);
    c.sweptPath = swept;
    c.motion.rotateDegrees = Track<3>::constant({0, 0, 30});
    p.scene.colliders.push_back(c);
    EmitterParams e;
    e.shape = EmitterParams::Shape::Disc;
    e.center = {0.f, 0.06f, 0.f};
    e.normal = {0, -1, 0};
    e.radius = 0.015f;
    e.rate = 20000;
    const float speed = 20.f;  // ~ 1.3 spacings per substep at cfl 1
    e.velocity = {0, -speed, 0};
    e.endSeconds = 0.02;
    p.scene.emitters.push_back(e);
    auto solver = makeSolver(p, ParticleFrame{});
    const Pose pose = c.motion.at(0);
    std::set<uint32_t> below;
    int checks = 0;
    double maxStep = 0;
    uint64_t emitted = 0, hits = 0;
    for (int k = 1; k <= 20; ++k) {
        const FrameStats st = solver->advanceTo(k * 2e-3, k);
        emitted += st.scene.emitted;
        hits += st.scene.collisions;
        // the distance an arriving particle covers across the plate in one substep
        maxStep = std::max(maxStep, st.maxDtSeconds * speed * std::cos(30 * std::numbers::pi / 180));
        const ParticleFrame& f = solver->particles();
        for (std::size_t i = 0; i < f.size(); ++i) {
            const float x[3] = {f.px[i], f.py[i], f.pz[i]};
            float l[3];
            pose.toLocal(x, l);
            ++checks;
            if (std::fabs(l[0]) < half[0] - s && std::fabs(l[2]) < half[2] - s && l[1] < 0.f) below.insert(f.id[i]);
        }
    }
    std::printf("thin plate (%s): %llu emitted, %llu collisions, normal step up to %.2f s (plate %.2f s thick), %d checks\n",
                what, (unsigned long long)emitted, (unsigned long long)hits, maxStep / s, 2 * half[1] / s, checks);
    EXPECT_EQ(emitted, 400u);
    EXPECT_GT(hits, 100u);
    // the test does exercise steps longer than the plate and the margin (s/4) on both sides
    EXPECT_GT(maxStep, 2 * half[1] + 2 * 0.25 * s);
    return int(below.size());
}
} // namespace

TEST(Collider, TankHoldsAColumnLikeTheDomainBox) {
    // The study's hydrostatic column (runHydrostatic: 0.06 x 0.12 x 0.024 m
    // at 4 mm, settled 0.5 s, averaged over 1.2 s), once on the floor of the
    // domain box and once in a collider tank of the same inner size (12 mm
    // walls, the domain 32 mm larger all round), both held to the bounds
    // Solver.HydrostaticColumnSettles sets the box: every lower-half layer's
    // mean pressure within 5 % of rho0 g d, mean |rho/rho0 - 1| <= 1 %.
    // The boundary samples must carry the fluid's pressure gradient along a
    // wall: with the mirror rule p_b = p_i (before Adami's interpolation)
    // they carried none, the particles next to the side walls slid down,
    // and the tank's worst layer was 7.8 % off (box 3.8 %), its largest
    // speed at the end 67 mm/s (box 32 mm/s); with the interpolation 4.2 %
    // and 17 mm/s.
    HydrostaticSetup inBox;
    inBox.base = water(box(0, 0, 0, 1, 1, 1), 0.004f, 400.f);
    HydrostaticSetup inTank = inBox;
    inTank.tank = [](const Box3& cavity) { return std::make_shared<test::TankField>(cavity, 0.012f); };
    const HydrostaticResult a = runHydrostatic(inBox), b = runHydrostatic(inTank);
    for (const auto* r : {&a, &b}) {
        const char* where = r == &a ? "box" : "tank";
        std::printf("%s: worst lower-half layer pressure %.2f%% (RMS %.2f%%, %d layers), mean |rho/rho0 - 1| %.3f%%, "
                    "largest speed at the end %.1f mm/s, collider contacts %.1f per substep\n",
                    where, 100 * r->pressureMaxError, 100 * r->pressureRmsError, r->pressureLayers,
                    100 * r->meanDensityError, 1000 * r->finalMaxSpeed, r->collisionsPerSubstep);
        EXPECT_LE(r->pressureMaxError, 0.05) << where;
        EXPECT_LE(r->meanDensityError, 0.01) << where;
        EXPECT_GE(r->pressureLayers, 12) << where;
    }
    EXPECT_EQ(a.collisionsPerSubstep, 0.0);
    EXPECT_GT(b.collisionsPerSubstep, 0.0);  // the tank is a collider, and the projection its hard limit
}

TEST(Collider, ThinSlantedPlateHitByFastWaterDoesNotLeak) {
    const float s = 0.004f;
    const std::array<float, 3> half{0.06f, 0.125f * s, 0.04f};  // a quarter-spacing thick
    const auto plate = std::make_shared<BoxField>(std::array<float, 3>{0, 0, 0}, half);
    EXPECT_EQ(thinPlateLeaks(plate, half, s, "exact"), 0);
    // The test can fail: testing only each substep's end point lets water through.
    const int leaked = thinPlateLeaks(plate, half, s, "exact, end points only", false);
    std::printf("  end points only: %d of 400 particles got under the plate\n", leaked);
    EXPECT_GT(leaked, 0);
}

// The same with the plate as a mesh level set one voxel (s/2) thick.
TEST(Collider, OneVoxelLevelSetPlateDoesNotLeak) {
    const float s = 0.004f, voxel = 0.5f * s;
    const std::array<float, 3> half{0.06f, 0.5f * voxel, 0.04f};
    TriangleMesh m;
    for (int c = 0; c < 8; ++c)
        m.vertices.push_back({c & 1 ? half[0] : -half[0], c & 2 ? half[1] : -half[1], c & 4 ? half[2] : -half[2]});
    m.triangles = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                   {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
    auto plate = makeMeshLevelSet(m, voxel, 0.5f * s + 2 * s + voxel);
    EXPECT_EQ(thinPlateLeaks(plate, half, s, "level set"), 0);
}

TEST(Emitter, EmitsAndFillsIntoItsOwnFluid) {
    SimParams p = water(box(0, 0, 0, 0.1f, 0.1f, 0.1f), 0.005f);
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.1f, 0.02f, 0.1f));
    FluidParams oil = p.fluids[0];
    oil.restDensity = 800;
    oil.boxSources.clear();
    oil.fills.push_back(FillSource{std::make_shared<SphereField>(std::array<float, 3>{0.05f, 0.04f, 0.05f}, 0.01f)});
    p.fluids.push_back(oil);
    const ParticleFrame start = initial(p);
    std::size_t filled = 0;
    for (uint8_t k : start.fluid) filled += k == 1;
    EXPECT_GT(filled, 20u);  // the sphere's lattice points, all oil
    EXPECT_EQ(filled, start.size() - 20 * 4 * 20);
    EmitterParams e;
    e.shape = EmitterParams::Shape::Box;
    e.box = box(0.02f, 0.06f, 0.02f, 0.08f, 0.08f, 0.08f);
    e.rate = 2000;
    e.fluid = 1;
    p.scene.emitters.push_back(e);
    auto solver = makeSolver(p, initial(p));
    const std::size_t n0 = solver->particles().size();
    solver->advanceTo(0.05, 1);
    const ParticleFrame& f = solver->particles();
    ASSERT_EQ(f.fluid.size(), f.size());
    std::size_t oilCount = 0;
    for (uint8_t k : f.fluid) oilCount += k == 1;
    EXPECT_EQ(oilCount, f.size() - n0 + filled);
    EXPECT_NEAR(double(oilCount - filled), 100.0, 1.0);
}

TEST(Emitter, CountEqualsRateTimesTimeAndSameSeedSameParticles) {
    SimParams p = water(box(0, 0, 0, 0.2f, 0.2f, 0.2f), 0.005f);
    EmitterParams e;
    e.shape = EmitterParams::Shape::Box;
    e.box = box(0.05f, 0.1f, 0.05f, 0.15f, 0.15f, 0.15f);
    e.rate = 3000;
    e.startSeconds = 0.01;
    e.jitter = 0.1f;
    e.seed = 7;
    p.scene.emitters.push_back(e);
    auto run = [&](uint64_t seed) {
        SimParams q = p;
        q.scene.emitters[0].seed = seed;
        auto solver = makeSolver(q, ParticleFrame{});
        uint64_t emitted = 0;
        for (int k = 1; k <= 5; ++k) emitted += solver->advanceTo(k * 0.01, k).scene.emitted;
        EXPECT_EQ(emitted, solver->particles().size());
        return solver->particles();
    };
    const ParticleFrame a = run(7), b = run(7), c = run(8);
    // 3000/s over 0.04 s
    EXPECT_NEAR(double(a.size()), 120.0, 1.0);
    EXPECT_EQ(a.px, b.px);
    EXPECT_EQ(a.vy, b.vy);
    EXPECT_EQ(a.id, b.id);
    EXPECT_NE(a.px, c.px);
}

// A disc emitter's stream leaves it on a lattice of the spacing: no two
// particles closer than half a spacing, and the stream falls as a stream.
// With random points on the disc (before 0.3.3) pairs started at any
// distance down to zero and the stream blew apart: here the closest pairs
// of the first frame were 0.17 / 0.21 spacings apart and the fastest
// particle 3.8 / 1.4x free fall within five frames (WCSPH / DFSPH); the
// same stream as a shot (`sphfx sim`) reached 8.5 / 34 m/s within 0.13 s,
// where free fall from 1 m/s gives 2.2 m/s.
TEST(Emitter, DiscStreamStartsOnTheSpacingAndFallsFreely) {
    for (const char* method : {"wcsph", "dfsph"}) {
        SimParams p = water(box(0, 0, 0, 1, 1, 1), 0.02f, 1000.f);
        p.solver.method = method;
        if (p.solver.method == "dfsph") p.fluids[0].stiffness = 0;
        EmitterParams e;
        e.shape = EmitterParams::Shape::Disc;
        e.center = {0.5f, 0.9f, 0.5f};
        e.normal = {0, -1, 0};
        e.radius = 0.08f;
        e.rate = 2500;  // what the disc holds at 1 m/s: pi 0.08^2 1 / 0.02^3 = 2513/s
        e.velocity = {0, -1, 0};
        p.scene.emitters.push_back(e);
        auto solver = makeSolver(p, ParticleFrame{});
        double worst = 0;
        float closest = 1e30f;
        for (int k = 1; k <= 5; ++k) {
            const double t = k / 24.0;
            const FrameStats st = solver->advanceTo(t, k);
            worst = std::max(worst, st.maxSpeed / (1.0 + 9.81 * t));  // over free fall from 1 m/s
            if (k == 1) {  // the first frame's 104 particles: none has moved far from its birth
                const ParticleFrame& f = solver->particles();
                for (std::size_t i = 0; i < f.size(); ++i)
                    for (std::size_t j = i + 1; j < f.size(); ++j) {
                        const float dx = f.px[i] - f.px[j], dy = f.py[i] - f.py[j], dz = f.pz[i] - f.pz[j];
                        closest = std::min(closest, std::sqrt(dx * dx + dy * dy + dz * dz));
                    }
            }
        }
        std::printf("%s: closest pair of the first frame %.2f spacings, fastest particle %.3f x free fall\n", method,
                    closest / p.particleSpacing, worst);
        // each lattice point's particles 0.98 spacings apart (49 points at
        // 2,500/s and 1 m/s), the points a spacing apart: with a phase per
        // particle (0.3.3-0.3.4) consecutive ones came as close as half that
        EXPECT_GE(closest, 0.9f * p.particleSpacing) << method;
        EXPECT_LE(worst, 1.05) << method;
    }
}

// A fast horizontal jet at the rate its disc holds does not stretch as a
// falling stream does, so pairs that start close stay close. With a random
// phase per particle (0.3.3-0.3.4) one point's consecutive particles started
// as close as half a spacing: DFSPH flung them apart at 120 m/s within a
// frame (478 substeps where 47 do), WCSPH at 12 m/s with 14 % compression.
TEST(Emitter, FastHorizontalJetAtTheDiscsRateStaysAJet) {
    for (const char* method : {"wcsph", "dfsph"}) {
        SimParams p = water(box(0, 0, 0, 1.2f, 1, 0.4f), 0.02f, 1000.f);
        p.solver.method = method;
        if (p.solver.method == "dfsph") p.fluids[0].stiffness = 0;
        p.scene.openFaces = 1 << 1;  // x+
        EmitterParams e;
        e.shape = EmitterParams::Shape::Disc;
        e.center = {0.1f, 0.8f, 0.2f};
        e.normal = {1, 0, 0};
        e.radius = 0.1f;
        e.rate = 20000;  // 81 points: 81 x 5 / 0.02 = 20,250/s at 5 m/s
        e.velocity = {5, 0, 0};
        p.scene.emitters.push_back(e);
        auto solver = makeSolver(p, ParticleFrame{});
        double worst = 0, largest = 0;
        int substeps = 0;
        for (int k = 1; k <= 3; ++k) {
            const double t = k / 24.0;
            const FrameStats st = solver->advanceTo(t, k);
            worst = std::max(worst, st.maxSpeed / std::hypot(5.0, 9.81 * t));  // over the ballistic speed
            largest = std::max(largest, st.maxDensityError);
            substeps += st.substeps;
        }
        std::printf("%s jet: fastest particle %.3f x ballistic, largest compression %.3f %%, %d substeps, %zu particles\n",
                    method, worst, 100 * largest, substeps, solver->particles().size());
        EXPECT_LE(worst, 1.05) << method;
        EXPECT_LE(largest, 0.01) << method;
    }
}

// An emitter does not add particles where fluid already fills their
// place (SphCore::dropNewbornsInFluid): one inside a pool emits nothing and
// the pool stays calm, one above it emits every particle. Added on top of
// the pool (as until 0.3.7), such particles started at up to twice the
// density and were flung apart: a 1 m/s jet in a pool reached 11 m/s
// under WCSPH and 38 m/s under DFSPH (README, Emitters), and a 20 m/s jet
// whose splash filled the space round its disc 91 m/s under DFSPH.
TEST(Emitter, NothingIsEmittedWhereFluidAlreadyIs) {
    for (const char* method : {"wcsph", "dfsph"}) {
        for (bool submerged : {true, false}) {
            SCOPED_TRACE(::testing::Message() << method << (submerged ? ", in the pool" : ", above it"));
            SimParams p = water(box(0, 0, 0, 0.2f, 0.2f, 0.1f), 0.005f, 1000.f);
            p.solver.method = method;
            if (p.solver.method == "dfsph") p.fluids[0].stiffness = 0;
            p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.2f, 0.06f, 0.1f));
            EmitterParams e;
            e.shape = EmitterParams::Shape::Disc;
            e.radius = 0.015f;
            e.rate = 5800;  // what the disc holds: 29 points x 1 m/s / 5 mm
            if (submerged) {
                e.center = {0.1f, 0.03f, 0.05f};  // along +x, in the middle of the pool
                e.normal = {1, 0, 0};
                e.velocity = {1, 0, 0};
            } else {
                e.center = {0.1f, 0.15f, 0.05f};  // down onto it
                e.normal = {0, -1, 0};
                e.velocity = {0, -1, 0};
            }
            const int frames = 4;
            double alone = 0;  // the pool's fastest particle with no emitter
            {
                auto s = makeSolver(p, initial(p));
                for (int k = 1; k <= frames; ++k) alone = std::max(alone, s->advanceTo(k / 24.0, k).maxSpeed);
            }
            p.scene.emitters.push_back(e);
            auto solver = makeSolver(p, initial(p));
            const std::size_t pool = solver->particles().size();
            uint64_t emitted = 0, blocked = 0;
            double fastest = 0;
            for (int k = 1; k <= frames; ++k) {
                const FrameStats st = solver->advanceTo(k / 24.0, k);
                emitted += st.scene.emitted;
                blocked += st.scene.blockedInFluid;
                const auto& b = st.scene.blockedByEmitter;
                EXPECT_EQ(st.scene.blockedInFluid, b.empty() ? 0 : b[0]);
                fastest = std::max(fastest, st.maxSpeed);
            }
            const uint64_t released = p.scene.emitters[0].emittedBy(frames / 24.0);
            std::printf("%s, %s: released %llu, blocked %llu, emitted %llu; fastest %.3f m/s (the pool alone %.3f)\n",
                        method, submerged ? "in the pool" : "above it", (unsigned long long)released,
                        (unsigned long long)blocked, (unsigned long long)emitted, fastest, alone);
            EXPECT_EQ(blocked + emitted, released);
            EXPECT_EQ(solver->particles().size(), pool + emitted);
            EXPECT_EQ(solver->nextId(), uint32_t(pool + emitted));  // ids stay consecutive
            if (submerged) {
                // next to none added (one landing in a gap of the settling
                // lattice would have room), and the pool moves as it does
                // alone, to a tenth of the emitter's speed: added on top,
                // they made it 2-4 m/s within these frames (`sphfx sim` of
                // this pool, both solvers, at up to 10 % compression; here
                // 3.96 / 2.11 m/s, WCSPH / DFSPH)
                EXPECT_LE(double(emitted), 0.01 * double(released));
                EXPECT_LE(fastest, alone + 0.1);
            } else {
                EXPECT_EQ(blocked, 0u);
                EXPECT_LE(fastest, 2.0);  // free fall from 1 m/s over the 9 cm to the pool: 1.7 m/s
            }
        }
    }
}

// A 20 m/s jet into a shallow pool whose splash comes back round the disc
// (DFSPH, 2 cm): the room test also refuses a newborn that would lift a
// particle there more than 0.1 % over its rest density. Asserted: at every
// frame's end at most 0.1 % of the particles faster than 1.2x the jet's
// ballistic speed (20.3 m/s after its 0.7 m fall): a stray fast particle
// is a realisation (the fastest read 25.6 m/s in Release, 31.1 m/s at
// -O1), a spray of them is the artefact. Frames 3-6 had 0 / 0 / 0 / 1 such
// particles; with the newborn's own density alone 27 / 153 / 198 / 143
// (0.2-1.4 %, fastest 42 m/s), with neither rule (before 0.3.8)
// 107 / 330 / 273 / 321 (fastest 62 m/s).
TEST(Emitter, AJetIntoItsOwnSplashStaysAsFastAsTheJet) {
    SimParams p = water(box(0, 0, 0, 0.8f, 1.f, 0.8f), 0.02f, 0.f);
    p.solver.method = "dfsph";
    p.solver.cfl = 0.1;  // a shot's DFSPH default
    p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.8f, 0.1f, 0.8f));
    EmitterParams e;
    e.shape = EmitterParams::Shape::Disc;
    e.center = {0.4f, 0.8f, 0.4f};
    e.normal = {0, -1, 0};
    e.radius = 0.06f;
    e.rate = 29000;  // what the disc holds: 29 points x 20 m/s / 2 cm
    e.velocity = {0, -20, 0};
    p.scene.emitters.push_back(e);
    auto solver = makeSolver(p, initial(p));
    const double ballistic = std::sqrt(20.0 * 20.0 + 2 * 9.81 * 0.7);
    uint64_t emitted = 0;
    for (int k = 1; k <= 6; ++k) {
        const FrameStats st = solver->advanceTo(k / 24.0, k);
        emitted += st.scene.emitted;
        const ParticleFrame& f = solver->particles();
        std::size_t fast = 0;
        for (std::size_t i = 0; i < f.size(); ++i)
            fast += double(f.vx[i]) * f.vx[i] + double(f.vy[i]) * f.vy[i] + double(f.vz[i]) * f.vz[i] >
                    1.44 * ballistic * ballistic;
        std::printf("frame %d: fastest %.2f m/s = %.2f x ballistic; %zu of %zu particles over 1.2x; %llu not emitted\n",
                    k, st.maxSpeed, st.maxSpeed / ballistic, fast, f.size(),
                    (unsigned long long)st.scene.blockedInFluid);
        EXPECT_LE(double(fast), 0.001 * double(f.size())) << "frame " << k;
    }
    EXPECT_GT(emitted, 6000u);  // the jet ran: 29,000/s over 0.25 s released 7,250
}

TEST(Emitter, LifetimeKillsOnSchedule) {
    SimParams p = water(box(0, 0, 0, 0.2f, 0.2f, 0.2f), 0.005f);
    p.gravity[1] = 0;
    EmitterParams e;
    e.shape = EmitterParams::Shape::Disc;
    e.center = {0.1f, 0.1f, 0.1f};
    e.radius = 0.05f;
    e.rate = 1000;
    e.lifetime = 0.02;
    p.scene.emitters.push_back(e);
    auto solver = makeSolver(p, ParticleFrame{});
    uint64_t expired = 0, emitted = 0;
    for (int k = 1; k <= 10; ++k) {
        const FrameStats st = solver->advanceTo(k * 0.005, k);
        expired += st.scene.removedExpired;
        emitted += st.scene.emitted;
        const double t = k * 0.005;
        // alive: born in (t - 0.02, t]
        EXPECT_NEAR(double(solver->particles().size()), std::min(t, 0.02) * 1000.0, 1.0) << "t = " << t;
        for (float d : solver->particles().death) EXPECT_GT(d, float(t));
    }
    EXPECT_EQ(emitted, 50u);
    EXPECT_NEAR(double(expired), 30.0, 1.0);
}

TEST(OpenFaces, ParticlesLeavingAreRemovedAndCounted) {
    SimParams p = water(box(0, 0, 0, 0.05f, 0.05f, 0.05f), 0.005f);
    p.fluids[0].boxSources.push_back(box(0, 0.02f, 0, 0.05f, 0.05f, 0.05f));
    p.scene.openFaces = 1 << 2;  // the floor
    auto solver = makeSolver(p, initial(p));
    const std::size_t n0 = solver->particles().size();
    uint64_t out = 0;
    for (int k = 1; k <= 12; ++k) out += solver->advanceTo(k / 48.0, k).scene.removedOutside;
    const ParticleFrame& f = solver->particles();
    EXPECT_EQ(out + f.size(), n0);
    EXPECT_GT(out, n0 / 2);  // 0.25 s: a 3 cm block falls 30 cm
    for (float y : f.py) EXPECT_TRUE(std::isfinite(y) && y >= 0.f);
}

TEST(Forces, KeyframedAccelerationIntegratesExactly) {
    SimParams p = water(box(-0.3f, -0.3f, -0.3f, 0.3f, 0.3f, 0.3f), 0.01f);
    p.gravity[1] = 0;
    ForceParams f;
    f.kind = ForceParams::Kind::Acceleration;
    f.vector = Track<3>{{0.0, 1.0}, {{0, 0, 0}, {2, 0, 0}}};  // a = 2t
    p.scene.forces.push_back(f);
    ParticleFrame one;
    one.resize(1);
    one.px[0] = one.py[0] = one.pz[0] = 0;
    one.vx[0] = one.vy[0] = one.vz[0] = 0;
    one.id[0] = 0;
    auto solver = makeSolver(p, one);
    solver->advanceTo(0.5, 1);
    // v = t^2 = 0.25 (symplectic Euler with the force taken at the substep start: first order)
    EXPECT_NEAR(solver->particles().vx[0], 0.25, 0.01);
    EXPECT_EQ(solver->particles().vy[0], 0.f);
}

TEST(Forces, VortexTurnsTheFluidAndWindDragsIt) {
    SimParams p = water(box(-0.05f, 0, -0.05f, 0.05f, 0.05f, 0.05f), 0.005f);
    p.fluids[0].boxSources.push_back(box(-0.05f, 0, -0.05f, 0.05f, 0.03f, 0.05f));
    ForceParams v;
    v.kind = ForceParams::Kind::Vortex;
    v.strength = Track<1>::constant({3.f});
    v.radius = 0.04f;
    p.scene.forces.push_back(v);
    ForceParams zero;  // strength 0: dropped
    zero.kind = ForceParams::Kind::Wind;
    zero.strength = Track<1>::constant({0.f});
    zero.vector = Track<3>::constant({100, 0, 0});
    p.scene.forces.push_back(zero);
    EXPECT_TRUE(SceneDynamics(p).hasFieldForces());
    auto solver = makeSolver(p, initial(p));
    solver->advanceTo(0.1, 1);
    const ParticleFrame& f = solver->particles();
    double L = 0, px = 0;
    for (std::size_t i = 0; i < f.size(); ++i) {
        L += f.pz[i] * f.vx[i] - f.px[i] * f.vz[i];  // about +y
        px += f.vx[i];
    }
    // axis +y, tangent = y x r: at +x it points to -z, so L_y > 0
    EXPECT_GT(L / f.size(), 1e-4);
    EXPECT_NEAR(px / f.size(), 0.0, 0.01);  // the zero-strength wind did nothing
    SimParams w = p;
    w.scene.forces = {zero};
    EXPECT_FALSE(SceneDynamics(w).hasFieldForces());
    w.scene.forces[0].strength = Track<1>::constant({5.f});
    w.scene.forces[0].vector = Track<3>::constant({0.5f, 0, 0});
    auto ws = makeSolver(w, initial(w));
    ws->advanceTo(0.1, 1);
    double mean = 0;
    for (float x : ws->particles().vx) mean += x;
    mean /= double(ws->particles().size());
    // dv/dt = 5 (0.5 - v): v(0.1) = 0.5 (1 - e^-0.5) = 0.197 for free particles; walls hold some back
    EXPECT_GT(mean, 0.05);
    EXPECT_LT(mean, 0.2);
}

TEST(Fill, SphereFillHoldsItsVolume) {
    const float s = 0.004f;
    SimParams p = water(box(0, 0, 0, 0.2f, 0.2f, 0.2f), s);
    FillSource f;
    f.shape = std::make_shared<SphereField>(std::array<float, 3>{0.1f, 0.1f, 0.1f}, 0.05f);
    p.fluids[0].fills.push_back(f);
    f.levelY = 0.1f;  // half full
    SimParams half = p;
    half.fluids[0].fills = {f};
    const double V = 4.0 / 3.0 * std::numbers::pi * 0.05 * 0.05 * 0.05;
    const double full = double(initial(p).size()) * s * s * s, h = double(initial(half).size()) * s * s * s;
    EXPECT_NEAR(full / V, 1.0, 0.02);
    EXPECT_NEAR(h / (0.5 * V), 1.0, 0.03);
}

// A mesh emitter releases particles on the mesh's surface, area-weighted:
// on a 2 x 1 x 1 box the two 2 x 1 faces get twice the share of a 1 x 1 face.
TEST(Emitter, MeshSurfaceEmitterIsAreaWeighted) {
    SimParams p = water(box(-2, -2, -2, 2, 2, 2), 0.05f);
    p.gravity[1] = 0;
    auto mesh = std::make_shared<TriangleMesh>();
    for (int c = 0; c < 8; ++c) mesh->vertices.push_back({c & 1 ? 1.f : -1.f, c & 2 ? 0.5f : -0.5f, c & 4 ? 0.5f : -0.5f});
    mesh->triangles = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                       {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
    EmitterParams e;
    e.shape = EmitterParams::Shape::Mesh;
    e.mesh = mesh;
    e.rate = 1e5;
    e.endSeconds = 0.1;  // 10,000 particles, at rest where they are born
    p.scene.emitters.push_back(e);
    SceneDynamics scene(p);
    ParticleFrame f;
    uint32_t id = 0;
    EXPECT_EQ(scene.emit(f, 0.0, 0.1, id), 10000u);
    int onX = 0, onYZ = 0;
    for (std::size_t i = 0; i < f.size(); ++i) {
        const float dx = std::fabs(std::fabs(f.px[i]) - 1.f), dy = std::fabs(std::fabs(f.py[i]) - 0.5f),
                    dz = std::fabs(std::fabs(f.pz[i]) - 0.5f);
        ASSERT_LT(std::min({dx, dy, dz}), 1e-5f) << "not on the surface";
        onX += dx < 1e-5f;
        onYZ += dy < 1e-5f || dz < 1e-5f;
    }
    // areas: x faces 2 x 1 = 2, y and z faces 4 x 2 = 8 of 10
    EXPECT_NEAR(onX / 10000.0, 0.2, 0.015);
    EXPECT_NEAR(onYZ / 10000.0, 0.8, 0.015);
}

// Colliders, emitters, forces and open faces keep the solver's promise:
// bitwise the same result whatever the thread count.
TEST(Scene, BitwiseIdenticalForOneAndTwoThreads) {
    auto run = [](int threads) {
        SimParams p = water(box(0, 0, 0, 0.08f, 0.08f, 0.04f), 0.004f);
        p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.08f, 0.03f, 0.04f));
        p.scene.openFaces = 1 << 1;  // x+
        ColliderParams c;
        c.shape = std::make_shared<BoxField>(std::array<float, 3>{0.04f, 0.03f, 0.02f},
                                             std::array<float, 3>{0.02f, 0.01f, 0.004f});
        c.motion.rotateDegrees = Track<3>{{0.0, 1.0}, {{0, 0, 0}, {0, 360, 0}}};
        c.motion.pivot = {0.04f, 0.03f, 0.02f};
        c.friction = 0.3f;
        p.scene.colliders.push_back(c);
        EmitterParams e;
        e.center = {0.02f, 0.07f, 0.02f};
        e.normal = {0, -1, 0};
        e.radius = 0.01f;
        e.rate = 2000;
        e.velocity = {0.5f, -0.5f, 0};
        e.jitter = 0.1f;
        e.lifetime = 0.05;
        p.scene.emitters.push_back(e);
        ForceParams v;
        v.kind = ForceParams::Kind::Vortex;
        v.center = {0.04f, 0, 0.02f};
        v.strength = Track<1>::constant({2});
        v.radius = 0.03f;
        p.scene.forces.push_back(v);
        ParticleFrame out;
        tbb::task_arena arena(threads);
        arena.execute([&] {
            auto s = makeSolver(p, initial(p));
            s->advanceTo(0.06, 1);
            out = s->particles();
        });
        return out;
    };
    const ParticleFrame a = run(2), b = run(1);
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(a.px, b.px);
    EXPECT_EQ(a.vy, b.vy);
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(a.death, b.death);
}

TEST(Collider, SolidSkinCompletesTheDensityAtItsWall) {
    // Fluid on the lattice against a collider face (a box on the lattice's
    // cell faces) and against the domain floor: with the collider's
    // boundary samples the particles next to its face sum to rho0 like
    // those next to the domain wall (images); without them they are
    // deficient, which is why a collider alone could not hold fluid.
    const float s = 0.01f;
    auto densities = [&](bool boundary, float placedBy = 0) {
        SimParams p = water(box(0, 0, 0, 0.2f, 0.1f, 0.1f), s);
        p.solver.colliderBoundary = boundary;
        p.gravity[1] = 0;
        p.fluids[0].boxSources.push_back(box(0, 0, 0, 0.1f, 0.1f, 0.1f));
        ColliderParams c;
        // placedBy: the shape sits that far along +x in its rest frame and a
        // constant motion brings it back (a pose that never changes)
        c.shape = BoxField::fromBounds(box(0.1f + placedBy, -0.05f, -0.05f, 0.3f + placedBy, 0.15f, 0.15f));
        c.motion.translate = Track<3>::constant({-placedBy, 0, 0});
        p.scene.colliders.push_back(c);
        auto solver = makeSolver(p, initial(p));
        solver->advanceTo(0.0, 1);  // no step: density at the initial lattice
        const ParticleFrame& f = solver->particles();
        double nearCollider = 0, nearFloor = 0;
        int nc = 0, nf = 0;
        for (std::size_t i = 0; i < f.size(); ++i) {
            const bool interiorYZ = f.py[i] > 0.03f && f.py[i] < 0.07f && f.pz[i] > 0.03f && f.pz[i] < 0.07f;
            if (interiorYZ && f.px[i] > 0.09f) nearCollider += f.density[i], ++nc;  // first layer at the collider
            if (f.py[i] < 0.01f && f.px[i] > 0.03f && f.px[i] < 0.07f && f.pz[i] > 0.03f && f.pz[i] < 0.07f)
                nearFloor += f.density[i], ++nf;
        }
        return std::pair{nearCollider / nc, nearFloor / nf};
    };
    const auto [withSkin, floor] = densities(true);
    const auto [without, floor2] = densities(false);
    std::printf("first layer at the collider: %.2f kg/m^3 with its solid skin, %.2f without; at the floor %.2f\n",
                withSkin, without, floor);
    EXPECT_NEAR(withSkin, 1000.0, 0.01);
    EXPECT_NEAR(floor, 1000.0, 0.01);
    EXPECT_LT(without, 900.0);
    EXPECT_EQ(floor, floor2);
    // The same wall placed by a constant motion from 1 m away: its samples
    // are where the pose puts them (this found them being culled at their
    // rest position).
    const auto [placed, floor3] = densities(true, 1.0f);
    EXPECT_NEAR(placed, 1000.0, 0.01);
    EXPECT_EQ(floor3, floor);
}

// Death times (and the point clouds' life_left column, whose size `check`
// states from this rule) only when an emitter that emits has a lifetime: an
// emitter at rate 0 is dropped by the scene and gives its particles none.
TEST(Emitter, DeathTimesOnlyForAnEmittingEmitterWithALifetime) {
    SimParams p = water(box(0, 0, 0, 1, 1, 1), 0.05f);
    EmitterParams e;
    e.shape = EmitterParams::Shape::Box;
    e.box = box(0.4f, 0.8f, 0.4f, 0.6f, 0.9f, 0.6f);
    for (const auto& [rate, lifetime, expected] :
         {std::tuple{100.0, 1.0, true}, std::tuple{0.0, 1.0, false}, std::tuple{100.0, 0.0, false}}) {
        e.rate = rate;
        e.lifetime = lifetime;
        p.scene.emitters = {e};
        EXPECT_EQ(carriesDeathTimes(p.scene), expected) << rate << " " << lifetime;
        EXPECT_EQ(SceneDynamics(p).needsDeathTimes(), expected) << rate << " " << lifetime;
    }
}
