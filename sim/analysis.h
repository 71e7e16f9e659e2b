/// @file analysis.h
/// @brief Measurements on a particle frame used by tests, studies and logs:
/// dam-break surge front, momentum, kinetic energy.
#pragma once

#include "particles.h"

#include <array>

namespace sphfx {

/// Surge front along +x, measured robustly: particles are binned in slabs of
/// width `spacing` along x; the front is the far edge (max x + spacing/2) of
/// the last slab, walking out from `xStart`, such that it and every slab
/// before it hold at least `minCount` particles. Spray that has detached
/// from the body (beyond a slab below the count) does not move the front.
double surgeFrontX(const ParticleFrame& p, float spacing, double xStart, int minCount);

/// sum m_i v_i for particles of equal mass m [kg m/s].
std::array<double, 3> totalMomentum(const ParticleFrame& p, double mass);
/// sum 1/2 m |v|^2 [J].
double kineticEnergy(const ParticleFrame& p, double mass);
/// sum m |v| (scale for momentum round-off).
double momentumMagnitudeSum(const ParticleFrame& p, double mass);

} // namespace sphfx
