// Uniform-grid neighbour search against brute force.
#include "neighbor_grid.h"
#include "sim_test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>
#include <set>
#include <utility>

#include <tbb/task_arena.h>

using namespace sphfx;

namespace {
struct Points {
    std::vector<float> x, y, z;
};

// For every particle, the set of ids within r < h found through the grid.
void checkAgainstBruteForce(Points p, const Box3& dom, float h) {
    SCOPED_TRACE(::testing::Message() << p.x.size() << " points, h = " << h);
    const std::size_t n = p.x.size();
    std::vector<uint32_t> id(n);
    for (std::size_t i = 0; i < n; ++i) id[i] = uint32_t(i);
    const Points orig = p;
    NeighborGrid g(dom, h);
    g.build(p.x.data(), p.y.data(), p.z.data(), n);
    std::vector<float> sf;
    std::vector<uint32_t> su;
    applyPermutation(p.x, g.perm(), sf);
    applyPermutation(p.y, g.perm(), sf);
    applyPermutation(p.z, g.perm(), sf);
    applyPermutation(id, g.perm(), su);
    // sorted by cell key, stable
    for (std::size_t i = 1; i < n; ++i) {
        const NeighborGrid::Key a = g.keyOf(p.x[i - 1], p.y[i - 1], p.z[i - 1]), b = g.keyOf(p.x[i], p.y[i], p.z[i]);
        ASSERT_LE(a, b);
        if (a == b) {
            ASSERT_LT(id[i - 1], id[i]);
        }
    }
    // The occupied cells: ascending keys, each a non-empty run of its points.
    ASSERT_EQ(g.cellStart().size(), g.occupiedCells() + 1);
    ASSERT_EQ(g.cellStart().back(), n);
    for (std::size_t c = 0; c < g.occupiedCells(); ++c) {
        ASSERT_LT(g.cellStart()[c], g.cellStart()[c + 1]);
        if (c) {
            ASSERT_LT(g.cellKeys()[c - 1], g.cellKeys()[c]);
        }
        for (uint32_t i = g.cellStart()[c]; i < g.cellStart()[c + 1]; ++i)
            ASSERT_EQ(g.keyOf(p.x[i], p.y[i], p.z[i]), g.cellKeys()[c]);
    }
    const float h2 = h * h;
    for (std::size_t i = 0; i < n; ++i) {
        std::set<uint32_t> viaGrid, brute;
        g.forEachNeighborRange(g.keyOf(p.x[i], p.y[i], p.z[i]), [&](uint32_t b, uint32_t e) {
            for (uint32_t j = b; j < e; ++j) {
                const float dx = p.x[i] - p.x[j], dy = p.y[i] - p.y[j], dz = p.z[i] - p.z[j];
                if (dx * dx + dy * dy + dz * dz < h2) viaGrid.insert(id[j]);
            }
        });
        const uint32_t me = id[i];
        for (std::size_t j = 0; j < n; ++j) {
            const float dx = orig.x[me] - orig.x[j], dy = orig.y[me] - orig.y[j], dz = orig.z[me] - orig.z[j];
            if (dx * dx + dy * dy + dz * dz < h2) brute.insert(uint32_t(j));
        }
        ASSERT_EQ(viaGrid, brute) << "particle " << me;
    }
}

Box3 unitBox() {
    Box3 b;
    for (int a = 0; a < 3; ++a) {
        b.min[a] = 0.f;
        b.max[a] = 1.f;
    }
    return b;
}
// n rows with every optional array in use (pressure, fluid, death and
// `states` solver-state arrays): floats uniform in [-1, 1), ids 7 i + 3,
// fluid i % 3.
ParticleFrame frameWithEveryArray(std::size_t n, std::size_t states, unsigned seed) {
    ParticleFrame f;
    f.state.resize(states);
    f.append(n, true, 1, true);
    f.pressure.assign(n, 0.f);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1.f, 1.f);
    std::vector<std::vector<float>*> floats = {&f.px, &f.py, &f.pz, &f.vx,      &f.vy,
                                               &f.vz, &f.density, &f.pressure, &f.death};
    for (auto& a : f.state) floats.push_back(&a);
    for (std::size_t i = 0; i < n; ++i) {
        for (auto* a : floats) (*a)[i] = u(rng);
        f.id[i] = uint32_t(7 * i + 3);
        f.fluid[i] = uint8_t(i % 3);
    }
    return f;
}
} // namespace

TEST(NeighborGrid, RandomPointsMatchBruteForce) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    Points p;
    for (int i = 0; i < 3000; ++i) {
        p.x.push_back(u(rng));
        p.y.push_back(u(rng));
        p.z.push_back(u(rng));
    }
    checkAgainstBruteForce(p, unitBox(), 0.07f);
}

TEST(NeighborGrid, ClusteredPointsMatchBruteForce) {
    std::mt19937 rng(11);
    std::normal_distribution<float> nd(0.f, 0.02f);
    Points p;
    for (int c = 0; c < 5; ++c)
        for (int i = 0; i < 600; ++i) {
            p.x.push_back(0.2f + 0.15f * c + nd(rng));
            p.y.push_back(0.5f + nd(rng));
            p.z.push_back(0.5f + nd(rng));
        }
    checkAgainstBruteForce(p, unitBox(), 0.05f);
}

TEST(NeighborGrid, PointsOnCellBordersMatchBruteForce) {
    // A lattice at exactly the cell size: every point on a cell border, and
    // pairs at exactly r = h (excluded: r < h).
    const float h = 0.125f;
    Points p;
    for (int i = 0; i <= 8; ++i)
        for (int j = 0; j <= 8; ++j)
            for (int k = 0; k <= 8; ++k) {
                p.x.push_back(i * h);
                p.y.push_back(j * h);
                p.z.push_back(k * h);
                p.x.push_back(i * h + 0.5f * h);  // and half-way points
                p.y.push_back(j * h);
                p.z.push_back(k * h + 0.999f * h);
            }
    checkAgainstBruteForce(p, unitBox(), h);
}

TEST(NeighborGrid, PointsOutsideTheDomainMatchBruteForce) {
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-0.5f, 1.5f);
    Points p;
    for (int i = 0; i < 2000; ++i) {
        p.x.push_back(u(rng));
        p.y.push_back(u(rng));
        p.z.push_back(u(rng));
    }
    checkAgainstBruteForce(p, unitBox(), 0.1f);
}

TEST(NeighborGrid, EmptyAndSingle) {
    Points p;
    checkAgainstBruteForce(p, unitBox(), 0.1f);
    p.x = {0.5f};
    p.y = {0.5f};
    p.z = {0.5f};
    checkAgainstBruteForce(p, unitBox(), 0.1f);
}

TEST(NeighborGrid, RejectsBadCellSize) {
    EXPECT_THROW(NeighborGrid(unitBox(), 0.f), std::invalid_argument);
    EXPECT_THROW(NeighborGrid(unitBox(), -1.f), std::invalid_argument);
    EXPECT_THROW(NeighborGrid(unitBox(), 1e-7f), std::invalid_argument);  // 10^7 cells per axis > 2^21
    EXPECT_NO_THROW(NeighborGrid(unitBox(), 1e-4f));  // 10^12 cells: fine, only occupied ones are stored
}

TEST(NeighborGrid, SparseInAHugeDomain) {
    // A 10 km box at h = 1 cm (10^18 cells if stored densely) with two
    // clusters 9 km apart: same neighbours as brute force, memory per point.
    Box3 dom;
    for (int a = 0; a < 3; ++a) dom.min[a] = 0.f, dom.max[a] = 10000.f;
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(0.f, 0.1f);
    Points p;
    for (int i = 0; i < 4000; ++i) {
        const float o = i % 2 ? 9000.f : 5.f;
        p.x.push_back(o + u(rng));
        p.y.push_back(o + u(rng));
        p.z.push_back(o + u(rng));
    }
    checkAgainstBruteForce(p, dom, 0.01f);
    NeighborGrid g(dom, 0.01f);
    g.build(p.x.data(), p.y.data(), p.z.data(), p.x.size());
    EXPECT_LE(g.occupiedCells(), 2u * 11 * 11 * 11);
    EXPECT_LT(g.bytesHeld(), 200u * p.x.size());
}

TEST(NeighborGrid, SameOrderForAnyThreadCount) {
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    Points p;
    for (int i = 0; i < 50000; ++i) {
        p.x.push_back(u(rng));
        p.y.push_back(u(rng) * 0.3f);
        p.z.push_back(u(rng));
    }
    auto run = [&](int threads) {
        tbb::task_arena arena(threads);
        NeighborGrid g(unitBox(), 0.02f);
        arena.execute([&] { g.build(p.x.data(), p.y.data(), p.z.data(), p.x.size()); });
        return std::make_pair(g.perm(), g.cellStart());
    };
    const auto one = run(1), two = run(2);
    EXPECT_EQ(one, two);
}

TEST(NeighborGrid, KeyTableFilledByRegionsFindsEveryCell) {
    // A key table of 2^20 slots or more is filled by one task per region of
    // it, a key whose probe would leave its region (or the table's end)
    // inserted afterwards. Point sets that make such a table, eight
    // regions: the permutation and cells must be those of a one-thread
    // build (one thread fills the table), every point sorted into its cell,
    // and the put-aside path must have run (else this would not test it).
    std::mt19937 rng(21);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    std::size_t aside = 0;
    for (int set = 0; set < 8; ++set) {
        SCOPED_TRACE(::testing::Message() << "set " << set);
        // 510,000 sparse points in 10^9 cells: as many occupied cells, keys
        // scattered over the key space (a dense block's consecutive keys
        // spread evenly and hardly collide), the table (2^20 slots) near its
        // fullest, where probes are longest.
        Points p;
        for (int i = 0; i < 510000; ++i) {
            p.x.push_back(u(rng));
            p.y.push_back(u(rng));
            p.z.push_back(u(rng));
        }
        auto run = [&](int threads) {
            tbb::task_arena arena(threads);
            NeighborGrid g(unitBox(), 0.001f);
            arena.execute([&] { g.build(p.x.data(), p.y.data(), p.z.data(), p.x.size()); });
            return g;
        };
        const NeighborGrid one = run(1), eight = run(8);
        EXPECT_EQ(one.tableOverflows(), 0u);
        aside += eight.tableOverflows();
        ASSERT_EQ(one.perm(), eight.perm());
        ASSERT_EQ(one.cellStart(), eight.cellStart());
        ASSERT_EQ(one.cellKeys(), eight.cellKeys());
        for (std::size_t c = 0; c < eight.occupiedCells(); ++c)
            for (uint32_t i = eight.cellStart()[c]; i < eight.cellStart()[c + 1]; ++i) {
                const uint32_t q = eight.perm()[i];
                ASSERT_EQ(eight.keyOf(p.x[q], p.y[q], p.z[q]), eight.cellKeys()[c]);
            }
    }
    std::printf("keys put aside over 8 builds of ~510k cells by eight regions: %zu\n", aside);
    EXPECT_GT(aside, 0u);
}

TEST(NeighborGrid, WithIdsAnySubsetSortsIntoTheWholesOrder) {
    // Cell, then id: a rank's particles (any subset, in any input order)
    // come out in the order they have within the whole set.
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    const std::size_t n = 5000;
    Points p;
    std::vector<uint32_t> ids(n);
    for (std::size_t i = 0; i < n; ++i) {
        p.x.push_back(u(rng)), p.y.push_back(u(rng)), p.z.push_back(u(rng));
        ids[i] = uint32_t(i * 7919 % 100003);  // distinct, not in input order
    }
    const Box3 dom{{0, 0, 0}, {1, 1, 1}};
    NeighborGrid whole(dom, 0.1f);
    whole.build(p.x.data(), p.y.data(), p.z.data(), n, ids.data());
    std::vector<uint32_t> wholeOrder;
    for (uint32_t i : whole.perm()) wholeOrder.push_back(ids[i]);
    for (std::size_t i = 1; i < n; ++i) {
        const uint32_t a = whole.perm()[i - 1], b = whole.perm()[i];
        const auto ka = whole.keyOf(p.x[a], p.y[a], p.z[a]), kb = whole.keyOf(p.x[b], p.y[b], p.z[b]);
        ASSERT_TRUE(ka < kb || (ka == kb && ids[a] < ids[b])) << i;
    }
    // every third point, shuffled
    std::vector<std::size_t> pick;
    for (std::size_t i = 0; i < n; i += 3) pick.push_back(i);
    std::shuffle(pick.begin(), pick.end(), rng);
    Points q;
    std::vector<uint32_t> qids;
    for (std::size_t i : pick) q.x.push_back(p.x[i]), q.y.push_back(p.y[i]), q.z.push_back(p.z[i]), qids.push_back(ids[i]);
    NeighborGrid part(dom, 0.1f);
    part.build(q.x.data(), q.y.data(), q.z.data(), q.x.size(), qids.data());
    std::vector<uint32_t> partOrder;
    for (uint32_t i : part.perm()) partOrder.push_back(qids[i]);
    const std::set<uint32_t> chosen(qids.begin(), qids.end());
    std::vector<uint32_t> expected;
    for (uint32_t id : wholeOrder)
        if (chosen.count(id)) expected.push_back(id);
    EXPECT_EQ(partOrder, expected);
}

// A sweep in key order with a cursor (forEachCell's) gives every cell the
// same ranges as fresh look-ups: over all keys of the domain (occupied or
// not, rows with gaps, cells on the domain's faces) and over the occupied
// cells alone (the sweep skips the empty ones between them).
TEST(NeighborGrid, CursorSweepGivesTheLookUpsRanges) {
    Box3 d;
    for (int a = 0; a < 3; ++a) d.min[a] = 0.f;
    d.max[0] = 1.2f;
    d.max[1] = 0.7f;
    d.max[2] = 0.5f;
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> ux(0.f, 1.2f), uy(0.f, 0.7f), uz(0.f, 0.5f);
    std::vector<float> x, y, z;
    for (int i = 0; i < 150; ++i) {  // sparse: many rows with gaps and empty rows
        x.push_back(ux(rng));
        y.push_back(uy(rng));
        z.push_back(uz(rng));
    }
    NeighborGrid g(d, 0.1f);
    g.build(x.data(), y.data(), z.data(), x.size());
    using Ranges = std::vector<std::pair<uint32_t, uint32_t>>;
    auto fresh = [&](NeighborGrid::Key k) {
        Ranges r;
        g.forEachNeighborRange(k, [&](uint32_t b, uint32_t e) { r.emplace_back(b, e); });
        return r;
    };
    const NeighborGrid::Key all = NeighborGrid::Key(g.dim(0)) * g.dim(1) * g.dim(2);
    NeighborGrid::Cursor cur;
    std::size_t nonEmpty = 0;
    for (NeighborGrid::Key k = 0; k < all; ++k) {
        Ranges r;
        g.forEachNeighborRange(k, cur, [&](uint32_t b, uint32_t e) { r.emplace_back(b, e); });
        ASSERT_EQ(r, fresh(k)) << "key " << k;
        nonEmpty += !r.empty();
    }
    EXPECT_GT(nonEmpty, std::size_t(100));
    NeighborGrid::Cursor occ;
    for (NeighborGrid::Key k : g.cellKeys()) {
        Ranges r;
        g.forEachNeighborRange(k, occ, [&](uint32_t b, uint32_t e) { r.emplace_back(b, e); });
        ASSERT_EQ(r, fresh(k)) << "key " << k;
    }
}

TEST(CompactParticles, KeepsTheChosenRowsInOrderWithEveryArrayWhateverTheThreads) {
    // Over several blocks of 4096 and a ragged last one; every optional array
    // in use. Against a one-by-one copy of the kept rows.
    const std::size_t n = 3 * 4096 + 517;
    const ParticleFrame f = frameWithEveryArray(n, 2, 5);
    std::mt19937 rng(6);
    std::uniform_real_distribution<float> u(-1.f, 1.f);
    std::vector<uint8_t> keep(n);
    for (std::size_t i = 0; i < n; ++i) keep[i] = u(rng) > 0.2f;  // ~60 % go, in no pattern
    std::fill(keep.begin() + 4096, keep.begin() + 2 * 4096, uint8_t(0));  // a whole block goes
    auto pick = [&](const auto& v) {
        std::decay_t<decltype(v)> r;
        for (std::size_t i = 0; i < n; ++i)
            if (keep[i]) r.push_back(v[i]);
        return r;
    };
    ParticleFrame want = f;
    for (auto* a : {&want.px, &want.py, &want.pz, &want.vx, &want.vy, &want.vz, &want.density, &want.pressure,
                    &want.death, &want.state[0], &want.state[1]})
        *a = pick(*a);
    want.id = pick(f.id);
    want.fluid = pick(f.fluid);
    ASSERT_LT(want.size(), n - 4096);
    for (int threads : {1, 2, 4}) {
        SCOPED_TRACE(threads);
        ParticleFrame g = f;
        tbb::task_arena arena(threads);
        arena.execute([&] { compactParticles(g, [&](std::size_t i) { return keep[i] != 0; }); });
        test::expectBitwiseEqual(g, want);  // every array, optional ones and state too
    }
    ParticleFrame all = f;  // nothing goes: untouched
    compactParticles(all, [](std::size_t) { return true; });
    EXPECT_EQ(all.px, f.px);
    EXPECT_EQ(all.id, f.id);
    ParticleFrame none = f;  // everything goes
    compactParticles(none, [](std::size_t) { return false; });
    EXPECT_EQ(none.size(), 0u);
    EXPECT_EQ(none.id.size(), 0u);
    EXPECT_EQ(none.state[1].size(), 0u);
}

TEST(CompactParticles, KeepingATailInPlaceIsKeepRowsOfTheSameRows) {
    // The emitters' room test drops newborns from the frame's tail: the rows
    // before `first` stay, the tail's kept rows move up in place. Every
    // optional array in use; against keepRows of the same rows.
    const std::size_t n = 4096 + 300, first = 4096 + 17;
    const ParticleFrame f = frameWithEveryArray(n, 2, 9);
    std::vector<uint32_t> spread{uint32_t(first)};  // the first newborn, then every 7th
    for (uint32_t r = uint32_t(first) + 5; r < n; r += 7) spread.push_back(r);
    for (const std::vector<uint32_t>& tail : {std::vector<uint32_t>{}, spread, std::vector<uint32_t>{uint32_t(n - 1)}}) {
        SCOPED_TRACE(tail.size());
        std::vector<uint32_t> rows(first);
        std::iota(rows.begin(), rows.end(), 0u);
        rows.insert(rows.end(), tail.begin(), tail.end());
        ParticleFrame want = f, got = f;
        keepRows(want, rows);
        keepTailRows(got, first, tail);
        ASSERT_EQ(got.size(), first + tail.size());
        test::expectBitwiseEqual(got, want);
    }
    ParticleFrame bad = f;  // a row of the kept head, or out of order: refused
    EXPECT_THROW(keepTailRows(bad, first, {uint32_t(first - 1)}), std::invalid_argument);
    EXPECT_THROW(keepTailRows(bad, first, {uint32_t(first + 3), uint32_t(first + 2)}), std::invalid_argument);
    EXPECT_THROW(keepTailRows(bad, first, {uint32_t(n)}), std::invalid_argument);
    EXPECT_EQ(bad.size(), n);
}

TEST(ApplyPermutation, AFrameInFewPassesIsTheOneByOneGatherWhateverTheScratchCount) {
    // Every optional array in use, a shuffled order over several blocks;
    // 1 to 4 scratch vectors (1: the id's two passes alone, then a float per
    // pass), with and without density and pressure, 1 and 2 threads.
    const std::size_t n = 2 * 4096 + 999;
    ParticleFrame f = frameWithEveryArray(n, 3, 11);
    std::mt19937 rng(12);
    auto floats = [](ParticleFrame& q) {
        return std::vector<std::vector<float>*>{&q.px, &q.py, &q.pz, &q.vx, &q.vy, &q.vz, &q.death,
                                                &q.state[0], &q.state[1], &q.state[2], &q.density, &q.pressure};
    };
    std::vector<uint32_t> perm(n);
    std::iota(perm.begin(), perm.end(), 0u);
    std::shuffle(perm.begin(), perm.end(), rng);
    for (bool withDensity : {false, true}) {
        ParticleFrame want = f;
        auto wa = floats(want);
        const auto fa = floats(f);
        for (std::size_t k = 0; k < wa.size(); ++k) {
            if (!withDensity && k >= wa.size() - 2) continue;  // density, pressure: left as they were
            for (std::size_t i = 0; i < n; ++i) (*wa[k])[i] = (*fa[k])[perm[i]];
        }
        for (std::size_t i = 0; i < n; ++i) want.id[i] = f.id[perm[i]], want.fluid[i] = f.fluid[perm[i]];
        for (std::size_t scratchCount : {1u, 2u, 3u, 4u})
            for (int threads : {1, 2}) {
                SCOPED_TRACE(testing::Message() << "density " << withDensity << ", scratch " << scratchCount
                                                << ", threads " << threads);
                ParticleFrame g = f;
                std::vector<std::vector<float>> s(scratchCount);
                std::vector<std::vector<float>*> sp;
                for (auto& v : s) sp.push_back(&v);
                std::vector<uint8_t> bytes;
                tbb::task_arena arena(threads);
                arena.execute([&] { applyPermutation(g, perm, withDensity, sp, bytes); });
                const auto ga = floats(g);
                for (std::size_t k = 0; k < ga.size(); ++k) EXPECT_EQ(*ga[k], *wa[k]) << "float array " << k;
                EXPECT_EQ(g.id, want.id);
                EXPECT_EQ(g.fluid, want.fluid);
                for (const auto& v : s) EXPECT_EQ(v.size(), n);
            }
    }
    // A scratch vector that is one of the arrays permuted is refused.
    ParticleFrame g = f;
    std::vector<float> other;
    std::vector<float>* bad[2] = {&other, &g.py};
    std::vector<uint8_t> bytes;
    EXPECT_THROW(applyPermutation(g, perm, false, bad, bytes), std::invalid_argument);
    std::vector<float>* dens[1] = {&g.density};  // not permuted without density: a scratch
    EXPECT_NO_THROW(applyPermutation(g, perm, false, dens, bytes));
    std::vector<float>* none[1] = {};
    EXPECT_THROW(applyPermutation(g, perm, false, std::span<std::vector<float>* const>(none, 0), bytes),
                 std::invalid_argument);
}

TEST(NeighborGrid, BuildIsAStableSortByCellOnEitherPathWithOrWithoutARankScratch) {
    // Up to 64 blocks of 4,096 points the cell list is merged by one thread,
    // beyond it sorted in parallel; with a rank scratch the scatter reads the
    // count pass's ranks instead of recomputing them. Every combination
    // against a plain stable sort of the indices by (cell key[, id]), on
    // points in a loose cell order (as a substep leaves them) with ids in no
    // order, 1 and 2 threads.
    std::mt19937 rng(17);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    for (std::size_t n : {std::size_t(4 * 4096 + 1), std::size_t(61000), std::size_t(64 * 4096), std::size_t(64 * 4096 + 1)}) {
        Points p;
        for (std::size_t i = 0; i < n; ++i) {
            p.x.push_back(u(rng));
            p.y.push_back(u(rng) * 0.3f);
            p.z.push_back(u(rng));
        }
        NeighborGrid ref(unitBox(), 0.03f);
        {  // sorted by cell, then a few percent moved a little: runs with strays
            std::vector<uint32_t> order(n);
            std::iota(order.begin(), order.end(), 0u);
            std::stable_sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) {
                return ref.keyOf(p.x[a], p.y[a], p.z[a]) < ref.keyOf(p.x[b], p.y[b], p.z[b]);
            });
            Points q;
            for (uint32_t i : order) q.x.push_back(p.x[i]), q.y.push_back(p.y[i]), q.z.push_back(p.z[i]);
            for (std::size_t i = 0; i < n; i += 23) q.x[i] = std::clamp(q.x[i] + 0.02f * (u(rng) - 0.5f), 0.f, 1.f);
            for (std::size_t i = 0; i < n; i += 997) q.z[i] = u(rng);  // and a few far: blocks' keys interleave
            // and points outside the domain, on its faces, not finite (cell 0 for NaN: keyOf's clamping)
            const float odd[] = {-1e30f, -0.5f, -0.f, 0.f, 1.f, 1.5f, 3e38f, std::numeric_limits<float>::infinity(),
                                 -std::numeric_limits<float>::infinity(), std::numeric_limits<float>::quiet_NaN()};
            for (std::size_t k = 0; k < std::size(odd); ++k) q.y[100 + 7 * k] = odd[k], q.x[9000 + 5 * k] = odd[k];
            p = q;
        }
        std::vector<uint32_t> ids(n);
        std::iota(ids.begin(), ids.end(), 0u);
        std::shuffle(ids.begin(), ids.end(), rng);
        for (bool withIds : {false, true}) {
            std::vector<uint32_t> want(n);
            std::iota(want.begin(), want.end(), 0u);
            std::stable_sort(want.begin(), want.end(), [&](uint32_t a, uint32_t b) {
                const auto ka = ref.keyOf(p.x[a], p.y[a], p.z[a]), kb = ref.keyOf(p.x[b], p.y[b], p.z[b]);
                return ka != kb ? ka < kb : withIds && ids[a] < ids[b];
            });
            std::vector<NeighborGrid::Key> keys;
            std::vector<uint32_t> starts;
            for (std::size_t i = 0; i < n; ++i) {
                const auto k = ref.keyOf(p.x[want[i]], p.y[want[i]], p.z[want[i]]);
                if (keys.empty() || keys.back() != k) keys.push_back(k), starts.push_back(uint32_t(i));
            }
            starts.push_back(uint32_t(n));
            for (bool scratch : {false, true})
                for (int threads : {1, 2}) {
                    SCOPED_TRACE(testing::Message() << n << " points, ids " << withIds << ", rank scratch " << scratch
                                                    << ", threads " << threads);
                    NeighborGrid g(unitBox(), 0.03f);
                    std::vector<float> ranks(scratch ? n : 0);
                    tbb::task_arena arena(threads);
                    arena.execute([&] {
                        g.build(p.x.data(), p.y.data(), p.z.data(), n, withIds ? ids.data() : nullptr,
                                scratch ? ranks.data() : nullptr);
                    });
                    EXPECT_EQ(g.perm(), want);
                    EXPECT_EQ(g.cellKeys(), keys);
                    EXPECT_EQ(g.cellStart(), starts);
                }
        }
    }
}

TEST(NeighborGrid, CellCoordinatesWithoutTheFloorAreTheFloorsClamped) {
    // clampedCell (keyOf's and the vectorised keys' arithmetic) against
    // floor((v - o) / cell) clamped to [0, hi] with NaN to 0, the form it
    // replaced: random values over many magnitudes, values a few ulps either
    // side of every cell border up to 40 cells, and the special values.
    auto byFloor = [](float v, float o, float s, float hi) {
        float f = std::floor((v - o) * s);
        if (!(f > 0.f)) f = 0.f;
        if (f > hi) f = hi;
        return int(f);
    };
    std::mt19937 rng(23);
    std::uniform_real_distribution<float> mant(-1.f, 1.f);
    std::uniform_int_distribution<int> expo(-30, 30);
    std::size_t checked = 0;
    for (const float o : {0.f, -0.37f, 2.5f, -1000.f})
        for (const float s : {1.f / 0.03f, 1.f / 0.0233f, 7.f, 0.001f})
            for (const float hi : {0.f, 1.f, 39.f, 2097151.f}) {
                for (int k = 0; k < 2000; ++k) {
                    const float v = std::ldexp(mant(rng), expo(rng));
                    ASSERT_EQ(NeighborGrid::clampedCell(v, o, s, hi), byFloor(v, o, s, hi)) << v << " " << o << " " << s;
                    ++checked;
                }
                for (int c = -2; c <= 40; ++c) {
                    float v = o + float(c) / s;
                    for (int u = 0; u < 8; ++u) v = std::nextafter(v, -INFINITY);
                    for (int u = 0; u < 16; ++u, v = std::nextafter(v, INFINITY)) {
                        ASSERT_EQ(NeighborGrid::clampedCell(v, o, s, hi), byFloor(v, o, s, hi)) << v;
                        ++checked;
                    }
                }
                for (const float v : {0.f, -0.f, 1e-45f, -1e-45f, 3.4e38f, -3.4e38f, INFINITY, -INFINITY, NAN}) {
                    ASSERT_EQ(NeighborGrid::clampedCell(v, o, s, hi), byFloor(v, o, s, hi)) << v;
                    ++checked;
                }
            }
    EXPECT_GT(checked, 100000u);
}
