/// @file surface_params.h
/// @brief Surfacing parameters and the closed forms users check them by
/// (no OpenVDB here: cheap to include). The field is described in surfacer.h.
#pragma once

namespace sphfx {

struct SurfaceParams {
    float voxelSize = 0.01f;     ///< [m]
    float kernelRadius = 0.02f;  ///< metaball radius R [m]
    float iso = 0.f;             ///< iso value of phi; <= 0: faceIsoValue(particleSpacing, R)
    float particleSpacing = 0.01f;  ///< lattice spacing of the particles [m] (for the default iso)
    int smoothingIterations = 0; ///< Gaussian passes on the level set (0 = none)
    /// After smoothing, move the surface along its normal until it encloses
    /// the volume it had before (the passes alone shrink it).
    bool preserveVolume = true;
    float offset = 0.f;          ///< [m] then grow (> 0) or shrink (< 0) the surface by this distance
    /// [m^3] then drop every closed piece of surface enclosing less (stray
    /// drops); 0 keeps everything.
    double minComponentVolume = 0;
    bool velocity = false;       ///< also splat a `vel` vector grid
};

/// phi on the face plane of a half-space lattice (spacing s, layers s/2,
/// 3s/2, ... behind the face), averaged over the face.
double faceIsoValue(double spacing, double kernelRadius);
/// The iso value `surfaceParticles` uses for these parameters.
double resolvedIso(const SurfaceParams& params);
/// Radius of the sphere a lone particle produces.
double loneParticleRadius(const SurfaceParams& params);

} // namespace sphfx
