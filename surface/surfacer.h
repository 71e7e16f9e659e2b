/// @file surfacer.h
/// @brief Particles -> metaball density field (sparse OpenVDB FloatGrid) ->
/// narrow-band level set and closed triangle mesh.
///
/// Field (documented in README): with f(r) = (1 - r^2/R^2)^3 for r < R,
///   phi(x) = sum_j f(|x - x_j|) / rho_j,   rho_j = sum_k f(|x_j - x_k|),
/// i.e. each particle carries one unit of "colour" spread over its own
/// neighbourhood (the SPH colour field with volumes from the same kernel).
/// Inside a packed block phi = 1; a lone particle has phi(r) = f(r). The
/// surface is phi = iso. Surface particles have fewer neighbours, so their
/// colour is concentrated and phi on a block's face is above 1/2; the
/// default iso is therefore the value of phi on the face of a half-space of
/// particles on a lattice of the shot's spacing (faceIsoValue, a lattice sum
/// like the simulator's mass), which puts a packed block's surface on its
/// faces (half a spacing beyond the outer centres). A lone particle is then
/// a sphere of radius R sqrt(1 - iso^(1/3)).
///
/// Sparse and deterministic: only leaves within R of a particle exist; each
/// leaf is filled by one task from the particles near it, in input order, so
/// the grid and mesh are bitwise the same whatever the thread count.
#pragma once

#include "mesh.h"
#include "surface_params.h"
#include "particles.h"

#include <openvdb/openvdb.h>

namespace sphfx {

struct SurfaceTimings {
    double field = 0, levelSet = 0, mesh = 0;
};

struct SurfaceResult {
    openvdb::FloatGrid::Ptr density;   ///< fog volume `density` (phi), background 0
    openvdb::FloatGrid::Ptr levelSet;  ///< `surface`: signed distance [m], negative inside
    openvdb::Vec3SGrid::Ptr velocity;  ///< `vel` (only if requested), weighted mean velocity
    TriangleMesh mesh;
    SurfaceTimings timings;
};

/// Surface one frame. Throws std::invalid_argument for bad parameters.
SurfaceResult surfaceParticles(const ParticleFrame& p, const SurfaceParams& params);

} // namespace sphfx
