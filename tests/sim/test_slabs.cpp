// The split of a domain over ranks (slabs.h): bounds and particle rows.
#include "slabs.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>

using namespace sphfx;

TEST(Slabs, BoundsBalanceTheParticlesAndKeepThreeLayersEach) {
    // 40 layers; particles only in layers 5-24, 100 each
    std::vector<int64_t> layers(40, 0);
    for (int l = 5; l < 25; ++l) layers[std::size_t(l)] = 100;
    const SlabPartition s = partitionSlabs(0, layers, 4, "test");
    ASSERT_EQ(s.bounds.size(), 5u);
    EXPECT_EQ(s.bounds.front(), 0);
    EXPECT_EQ(s.bounds.back(), 40);
    std::vector<int64_t> per(4, 0);
    for (int l = 0; l < 40; ++l) per[std::size_t(s.owner(l))] += layers[std::size_t(l)];
    for (int r = 0; r < 4; ++r) {
        EXPECT_GE(s.bounds[std::size_t(r) + 1] - s.bounds[std::size_t(r)], kMinSlabLayers) << r;
        EXPECT_EQ(per[std::size_t(r)], 500) << r;  // 2000 particles, 4 ranks, whole layers of 100
    }
    EXPECT_DOUBLE_EQ(slabImbalance(per), 1.0);
    // where three layers each hold more than a share, the minimum wins:
    // layers 5-14 (1000 particles) over 4 ranks cannot do better than 300
    std::fill(layers.begin() + 15, layers.end(), 0);
    const SlabPartition t = partitionSlabs(0, layers, 4, "test");
    std::vector<int64_t> most(4, 0);
    for (int l = 0; l < 40; ++l) most[std::size_t(t.owner(l))] += layers[std::size_t(l)];
    EXPECT_EQ(*std::max_element(most.begin(), most.end()), 300);
    // owner() agrees with the bounds
    for (int l = 0; l < 40; ++l) {
        const int r = s.owner(l);
        EXPECT_TRUE(s.bounds[std::size_t(r)] <= l && l < s.bounds[std::size_t(r) + 1]) << l;
    }
}

TEST(Slabs, AllParticlesInOneLayerLeaveTheOtherSlabsEmptyButValid) {
    std::vector<int64_t> layers(12, 0);
    layers[0] = 1000;
    const SlabPartition s = partitionSlabs(2, layers, 4, "test");
    EXPECT_EQ(s.bounds, (std::vector<int>{0, 3, 6, 9, 12}));
    EXPECT_EQ(s.owner(0), 0);
    EXPECT_EQ(s.owner(11), 3);
}

TEST(Slabs, TooFewLayersForTheRanksIsRefusedNamingThem) {
    std::vector<int64_t> layers(8, 1);
    try {
        partitionSlabs(1, layers, 3, "shot.yaml");
        FAIL() << "accepted 8 layers for 3 ranks";
    } catch (const std::invalid_argument& e) {
        const std::string m = e.what();
        EXPECT_NE(m.find("shot.yaml"), std::string::npos) << m;
        EXPECT_NE(m.find("8 cells"), std::string::npos) << m;
        EXPECT_NE(m.find("3 ranks"), std::string::npos) << m;
    }
}

TEST(Slabs, RowsRoundTripWithEveryArrayAndIntoAnEmptyFrame) {
    ParticleFrame p;
    p.pressure.assign(1, 0.f);
    p.fluid.assign(1, 0);
    p.death.assign(1, 0.f);
    p.state.assign(2, {});
    p.resize(5);
    for (std::size_t i = 0; i < 5; ++i) {
        const float f = float(i);
        p.px[i] = f, p.py[i] = f + 0.1f, p.pz[i] = f + 0.2f;
        p.vx[i] = -f, p.vy[i] = -f - 0.1f, p.vz[i] = -f - 0.2f;
        p.density[i] = 1000 + f, p.pressure[i] = 10 * f, p.id[i] = uint32_t(100 + i);
        p.fluid[i] = uint8_t(i % 2), p.death[i] = 5 + f, p.state[0][i] = 7 * f, p.state[1][i] = 9 * f;
    }
    const std::vector<uint32_t> rows = {4, 1, 3};
    ParticleFrame q;  // empty: takes the sender's arrays
    EXPECT_EQ(unpackRows(q, packRows(p, rows)), 3u);
    ASSERT_EQ(q.size(), 3u);
    ASSERT_EQ(q.pressure.size(), 3u);
    ASSERT_EQ(q.fluid.size(), 3u);
    ASSERT_EQ(q.death.size(), 3u);
    ASSERT_EQ(q.state.size(), 2u);
    for (std::size_t k = 0; k < 3; ++k) {
        const std::size_t i = rows[k];
        EXPECT_EQ(q.px[k], p.px[i]);
        EXPECT_EQ(q.vz[k], p.vz[i]);
        EXPECT_EQ(q.density[k], p.density[i]);
        EXPECT_EQ(q.pressure[k], p.pressure[i]);
        EXPECT_EQ(q.id[k], p.id[i]);
        EXPECT_EQ(q.fluid[k], p.fluid[i]);
        EXPECT_EQ(q.death[k], p.death[i]);
        EXPECT_EQ(q.state[1][k], p.state[1][i]);
    }
    // appending to a frame with other arrays in use is an error, not a silent mix
    ParticleFrame plain;
    plain.resize(2);
    EXPECT_THROW(unpackRows(plain, packRows(p, rows)), std::logic_error);
    // values of named arrays only (the halo update)
    std::vector<float> a(5, 0.f);
    unpackValues({&a}, {0, 2}, packValues({&p.density}, {1, 3}));
    EXPECT_EQ(a[0], p.density[1]);
    EXPECT_EQ(a[2], p.density[3]);
    EXPECT_THROW(unpackValues({&a}, {0}, packValues({&p.density}, {1, 3})), std::logic_error);
}
