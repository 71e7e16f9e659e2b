// Small helpers the solver and scene tests share: boxes, the initial
// particles of a SimParams, bitwise comparison of two particle states.
#pragma once

#include "particles.h"
#include "sim_params.h"
#include "sources.h"

#include <gtest/gtest.h>

namespace sphfx::test {

inline Box3 box(float x0, float y0, float z0, float x1, float y1, float z1) {
    Box3 b;
    b.min[0] = x0, b.min[1] = y0, b.min[2] = z0;
    b.max[0] = x1, b.max[1] = y1, b.max[2] = z1;
    return b;
}

inline ParticleFrame initial(const SimParams& p) {
    uint32_t id = 0;
    return buildInitialParticles(p, id);
}

/// Same particles in the same order, bit for bit (solver state included).
inline void expectBitwiseEqual(const ParticleFrame& a, const ParticleFrame& b) {
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(a.px, b.px);
    EXPECT_EQ(a.py, b.py);
    EXPECT_EQ(a.pz, b.pz);
    EXPECT_EQ(a.vx, b.vx);
    EXPECT_EQ(a.vy, b.vy);
    EXPECT_EQ(a.vz, b.vz);
    EXPECT_EQ(a.density, b.density);
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(a.state, b.state);
    // and the arrays a cache carries besides (DFSPH's pressure on several
    // ranks was another particle's where the positions matched bit for bit)
    EXPECT_EQ(a.pressure, b.pressure);
    EXPECT_EQ(a.fluid, b.fluid);
    EXPECT_EQ(a.death, b.death);
}

} // namespace sphfx::test
